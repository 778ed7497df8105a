"""The scalar code of a fused step: C++ scalars (:class:`Sym`), the elementwise aten operations
as C++ expressions, and the emitter that collects one straight-line program."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

__all__ = [
    "CTYPES",
    "ELEMENTWISE",
    "PREAMBLE",
    "Emitter",
    "FusionError",
    "Sym",
    "cast",
    "code_of",
    "dtype_of",
    "literal",
]

aten = torch.ops.aten

CTYPES = {
    torch.float64: "double",
    torch.float32: "float",
    torch.int64: "int64_t",
    torch.int32: "int32_t",
    torch.bool: "bool",
}


class FusionError(RuntimeError):
    """The step cannot be fused (an unsupported operation, or no C++ compiler)."""


class Sym:
    """A scalar of the generated code: a C++ expression (a variable name) and its type."""

    __slots__ = ("code", "dtype")

    def __init__(self, code: str, dtype: torch.dtype) -> None:
        self.code, self.dtype = code, dtype


def dtype_of(x) -> torch.dtype:
    if isinstance(x, Sym):
        return x.dtype
    if isinstance(x, bool):
        return torch.bool
    if isinstance(x, int):
        return torch.int64
    return torch.float64


def literal(value, dtype: torch.dtype) -> str:
    if dtype == torch.bool:
        return "true" if value else "false"
    if not dtype.is_floating_point:
        return f"INT64_C({int(value)})"
    v = float(value)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return repr(v)


def code_of(x) -> str:
    return x.code if isinstance(x, Sym) else literal(x, dtype_of(x))


def cast(x, dtype: torch.dtype) -> str:
    return f"({CTYPES[dtype]})({code_of(x)})"


#: elementwise aten operations: a function of the operands' C++ code (and the output dtype)
ELEMENTWISE: dict = {
    aten.add.Tensor: lambda a, b, alpha=1: f"({a} + {b})" if alpha == 1 else f"({a} + {alpha!r} * {b})",
    aten.sub.Tensor: lambda a, b, alpha=1: f"({a} - {b})" if alpha == 1 else f"({a} - {alpha!r} * {b})",
    aten.rsub.Scalar: lambda a, b, alpha=1: f"({b} - {a})" if alpha == 1 else f"({b} - {alpha!r} * {a})",
    aten.mul.Tensor: lambda a, b: f"({a} * {b})",
    aten.div.Tensor: lambda a, b: f"({a} / {b})",
    aten.neg.default: lambda a: f"(-{a})",
    aten.abs.default: lambda a: f"std::abs({a})",
    aten.exp.default: lambda a: f"std::exp({a})",
    aten.expm1.default: lambda a: f"std::expm1({a})",
    aten.log.default: lambda a: f"std::log({a})",
    aten.log1p.default: lambda a: f"std::log1p({a})",
    aten.sqrt.default: lambda a: f"std::sqrt({a})",
    aten.rsqrt.default: lambda a: f"(1 / std::sqrt({a}))",
    aten.reciprocal.default: lambda a: f"(1 / {a})",
    aten.sin.default: lambda a: f"std::sin({a})",
    aten.cos.default: lambda a: f"std::cos({a})",
    aten.tan.default: lambda a: f"std::tan({a})",
    aten.tanh.default: lambda a: f"std::tanh({a})",
    aten.sinh.default: lambda a: f"std::sinh({a})",
    aten.cosh.default: lambda a: f"std::cosh({a})",
    aten.atan.default: lambda a: f"std::atan({a})",
    aten.atan2.default: lambda a, b: f"std::atan2({a}, {b})",
    aten.hypot.default: lambda a, b: f"std::hypot({a}, {b})",
    aten.asin.default: lambda a: f"std::asin({a})",
    aten.acos.default: lambda a: f"std::acos({a})",
    aten.erf.default: lambda a: f"std::erf({a})",
    aten.log2.default: lambda a: f"std::log2({a})",
    aten.log10.default: lambda a: f"std::log10({a})",
    aten.exp2.default: lambda a: f"std::exp2({a})",
    aten.floor.default: lambda a: f"std::floor({a})",
    aten.ceil.default: lambda a: f"std::ceil({a})",
    aten.trunc.default: lambda a: f"std::trunc({a})",
    aten.round.default: lambda a: f"std::nearbyint({a})",  # half to even, as torch.round
    aten.relu.default: lambda a: f"nb_max({a}, 0)",
    aten.sigmoid.default: lambda a: f"nb_sigmoid({a})",
    aten.pow.Tensor_Scalar: lambda a, b: f"({a} * {a})" if b == "2.0" or b == "INT64_C(2)" else f"std::pow({a}, {b})",
    aten.pow.Tensor_Tensor: lambda a, b: f"std::pow({a}, {b})",
    aten.minimum.default: lambda a, b: f"nb_min({a}, {b})",
    aten.maximum.default: lambda a, b: f"nb_max({a}, {b})",
    aten.clamp_min.default: lambda a, b: f"nb_max({a}, {b})",
    aten.clamp_max.default: lambda a, b: f"nb_min({a}, {b})",
    aten.sign.default: lambda a: f"nb_sign({a})",
    aten.remainder.Scalar: lambda a, b: f"nb_remainder({a}, {b})",
    aten.remainder.Tensor: lambda a, b: f"nb_remainder({a}, {b})",
    aten.fmod.Scalar: lambda a, b: f"std::fmod({a}, {b})",
    aten.fmod.Tensor: lambda a, b: f"std::fmod({a}, {b})",
    aten.where.self: lambda c, a, b: f"({c} ? {a} : {b})",
    aten.gt.Scalar: lambda a, b: f"({a} > {b})",
    aten.gt.Tensor: lambda a, b: f"({a} > {b})",
    aten.lt.Scalar: lambda a, b: f"({a} < {b})",
    aten.lt.Tensor: lambda a, b: f"({a} < {b})",
    aten.ge.Scalar: lambda a, b: f"({a} >= {b})",
    aten.ge.Tensor: lambda a, b: f"({a} >= {b})",
    aten.le.Scalar: lambda a, b: f"({a} <= {b})",
    aten.le.Tensor: lambda a, b: f"({a} <= {b})",
    aten.eq.Scalar: lambda a, b: f"({a} == {b})",
    aten.eq.Tensor: lambda a, b: f"({a} == {b})",
    aten.ne.Scalar: lambda a, b: f"({a} != {b})",
    aten.ne.Tensor: lambda a, b: f"({a} != {b})",
    aten.bitwise_and.Tensor: lambda a, b: f"({a} & {b})",
    aten.bitwise_or.Tensor: lambda a, b: f"({a} | {b})",
    aten.bitwise_xor.Tensor: lambda a, b: f"({a} ^ {b})",
    aten.bitwise_and.Scalar: lambda a, b: f"({a} & {b})",
    aten.bitwise_or.Scalar: lambda a, b: f"({a} | {b})",
    aten.bitwise_xor.Scalar: lambda a, b: f"({a} ^ {b})",
    # arithmetic on negative values, as torch's (and gcc's); no left shift: it can overflow
    aten.__rshift__.Scalar: lambda a, b: f"({a} >> {b})",
    aten.__rshift__.Tensor: lambda a, b: f"({a} >> {b})",
    aten.bitwise_right_shift.Tensor_Scalar: lambda a, b: f"({a} >> {b})",
    aten.bitwise_right_shift.Tensor: lambda a, b: f"({a} >> {b})",
    aten.bitwise_not.default: lambda a: f"nb_not({a})",
    aten.logical_and.default: lambda a, b: f"((bool)({a}) && (bool)({b}))",
    aten.logical_or.default: lambda a, b: f"((bool)({a}) || (bool)({b}))",
    aten.logical_not.default: lambda a: f"(!(bool)({a}))",
}

PREAMBLE = r"""
#include <cmath>
#include <cstdint>
#include <thread>
#include <vector>
// NaN-propagating, as torch.minimum / maximum / clamp
template <class T, class U> static inline auto nb_min(T a, U b) { return (a < b || a != a) ? a : (decltype(a + b))b; }
template <class T, class U> static inline auto nb_max(T a, U b) { return (a > b || a != a) ? a : (decltype(a + b))b; }
static inline bool nb_not(bool a) { return !a; }
template <class T> static inline T nb_not(T a) { return ~a; }
template <class T> static inline T nb_sigmoid(T a) { return 1 / (1 + std::exp(-a)); }
template <class T> static inline T nb_sign(T a) { return (T)((T(0) < a) - (a < T(0))); }
// Python's modulo, as torch.remainder: the result has the divisor's sign
template <class T, class U> static inline auto nb_remainder(T a, U b) {
    auto m = std::fmod(a, b);
    if (m != 0 && ((b < 0) != (m < 0))) m += b;
    return m;
}
"""


class Emitter:
    """Collects the statements of one straight-line scalar program. An expression computed
    before is reused (the operations are pure), and :meth:`live` keeps only the statements the
    results need (evaluating every output of every block computes some that nothing reads)."""

    def __init__(self, prefix: str) -> None:
        self.lines: list[tuple[str, str, list[str]]] = []  # name, statement, the names it reads
        self.known: dict[tuple[torch.dtype, str], Sym] = {}
        self.prefix = prefix

    def var(self, dtype: torch.dtype, code: str, reads: Sequence) -> Sym:
        """A new variable ``= code`` (or the one already holding it)."""
        if (dtype, code) not in self.known:
            name = f"{self.prefix}{len(self.lines)}"
            statement = f"const {CTYPES[dtype]} {name} = {code};"
            self.lines.append((name, statement, [x.code for x in reads if isinstance(x, Sym)]))
            self.known[dtype, code] = Sym(name, dtype)
        return self.known[dtype, code]

    def live(self, results) -> list[str]:
        """The statements that ``results`` (scalars) depend on, in order."""
        needed = {x.code for x in results if isinstance(x, Sym)}
        kept = []
        for name, statement, reads in reversed(self.lines):
            if name in needed:
                kept.append(statement)
                needed.update(reads)
        return kept[::-1]

    def elem(self, op, args: tuple, dtype: torch.dtype, kwargs: dict | None = None):
        """One elementwise operation on scalars: folded when every operand is a constant."""
        kwargs = kwargs or {}
        if not any(isinstance(a, Sym) for a in args):
            schema = op._schema.arguments
            t = [
                torch.tensor(a, dtype=dtype_of(a)) if isinstance(schema[i].type, torch.TensorType) else a
                for i, a in enumerate(args)
            ]
            return op(*t, **kwargs).to(dtype).item()
        if op is aten.where.self and not isinstance(args[0], Sym):
            return args[1] if args[0] else args[2]
        if dtype not in CTYPES:
            raise FusionError(f"dtype {dtype} of {op} is not supported by the fused step")
        # a floating result is computed in its dtype, as torch promotes (an integer division too)
        promote = dtype.is_floating_point
        code = ELEMENTWISE[op](
            *(cast(a, dtype) if promote and dtype_of(a) != dtype else code_of(a) for a in args), **kwargs
        )
        return self.var(dtype, f"({CTYPES[dtype]})({code})", args)
