"""The scalar code of a fused step: C++ values (:class:`Sym`: a scalar, or a lane of systems, see
:mod:`~neurobody.fused.lanes`), the elementwise aten operations as C++ expressions, and the
emitter that collects one straight-line program."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

__all__ = [
    "COMPARISONS",
    "CTYPES",
    "ELEMENTWISE",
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
    """A value of the generated code: a C++ expression (a variable name) and its scalar type (in a
    program over lanes of systems, the value of each lane has that type)."""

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
    """``x`` converted to ``dtype``: a constant as a C++ cast, a value lane by lane (``nb_cvt``)."""
    if isinstance(x, Sym):
        return f"nb_cvt<{CTYPES[dtype]}>({x.code})"
    return f"({CTYPES[dtype]})({literal(x, dtype_of(x))})"


#: elementwise aten operations: a function of the operands' C++ code (and the output dtype). The
#: code holds for a scalar and for a lane of systems alike (:data:`PREAMBLE`'s ``nb_`` functions
#: are overloaded for both); operators act on GCC/Clang vector types lane by lane
ELEMENTWISE: dict = {
    aten.add.Tensor: lambda a, b, alpha=1: f"({a} + {b})" if alpha == 1 else f"({a} + {alpha} * {b})",
    aten.sub.Tensor: lambda a, b, alpha=1: f"({a} - {b})" if alpha == 1 else f"({a} - {alpha} * {b})",
    aten.rsub.Scalar: lambda a, b, alpha=1: f"({b} - {a})" if alpha == 1 else f"({b} - {alpha} * {a})",
    aten.mul.Tensor: lambda a, b: f"({a} * {b})",
    aten.div.Tensor: lambda a, b: f"({a} / {b})",
    aten.neg.default: lambda a: f"(-{a})",
    aten.abs.default: lambda a: f"nb_abs({a})",
    aten.exp.default: lambda a: f"nb_exp({a})",
    aten.expm1.default: lambda a: f"nb_expm1({a})",
    aten.log.default: lambda a: f"nb_log({a})",
    aten.log1p.default: lambda a: f"nb_log1p({a})",
    aten.sqrt.default: lambda a: f"nb_sqrt({a})",
    aten.rsqrt.default: lambda a: f"(1 / nb_sqrt({a}))",
    aten.reciprocal.default: lambda a: f"(1 / {a})",
    aten.sin.default: lambda a: f"nb_sin({a})",
    aten.cos.default: lambda a: f"nb_cos({a})",
    aten.tan.default: lambda a: f"nb_tan({a})",
    aten.tanh.default: lambda a: f"nb_tanh({a})",
    aten.sinh.default: lambda a: f"nb_sinh({a})",
    aten.cosh.default: lambda a: f"nb_cosh({a})",
    aten.atan.default: lambda a: f"nb_atan({a})",
    aten.atan2.default: lambda a, b: f"nb_atan2({a}, {b})",
    aten.hypot.default: lambda a, b: f"nb_hypot({a}, {b})",
    aten.asin.default: lambda a: f"nb_asin({a})",
    aten.acos.default: lambda a: f"nb_acos({a})",
    aten.erf.default: lambda a: f"nb_erf({a})",
    aten.log2.default: lambda a: f"nb_log2({a})",
    aten.log10.default: lambda a: f"nb_log10({a})",
    aten.exp2.default: lambda a: f"nb_exp2({a})",
    aten.floor.default: lambda a: f"nb_floor({a})",
    aten.ceil.default: lambda a: f"nb_ceil({a})",
    aten.trunc.default: lambda a: f"nb_trunc({a})",
    aten.round.default: lambda a: f"nb_nearbyint({a})",  # half to even, as torch.round
    aten.relu.default: lambda a: f"nb_max({a}, 0)",
    aten.sigmoid.default: lambda a: f"nb_sigmoid({a})",
    aten.pow.Tensor_Scalar: lambda a, b: f"nb_pow_scalar({a}, {b})",
    aten.pow.Tensor_Tensor: lambda a, b: f"nb_pow({a}, {b})",
    aten.minimum.default: lambda a, b: f"nb_min({a}, {b})",
    aten.maximum.default: lambda a, b: f"nb_max({a}, {b})",
    aten.clamp_min.default: lambda a, b: f"nb_max({a}, {b})",
    aten.clamp_max.default: lambda a, b: f"nb_min({a}, {b})",
    aten.sign.default: lambda a: f"nb_sign({a})",
    aten.remainder.Scalar: lambda a, b: f"nb_remainder({a}, {b})",
    aten.remainder.Tensor: lambda a, b: f"nb_remainder({a}, {b})",
    aten.fmod.Scalar: lambda a, b: f"nb_fmod({a}, {b})",
    aten.fmod.Tensor: lambda a, b: f"nb_fmod({a}, {b})",
    aten.where.self: lambda c, a, b: f"nb_where({c}, {a}, {b})",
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
    aten.logical_and.default: lambda a, b: f"nb_and({a}, {b})",
    aten.logical_or.default: lambda a, b: f"nb_or({a}, {b})",
    aten.logical_not.default: lambda a: f"nb_lnot({a})",
}

#: comparisons: their operands are compared in their common dtype, as torch compares them
COMPARISONS = frozenset(
    op for op in ELEMENTWISE if op._schema.name.split("::")[-1] in ("gt", "lt", "ge", "le", "eq", "ne")
)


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
            # its type is the code's: a scalar, or a lane where an operand is one
            statement = f"const auto {name} = {code};"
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
        common = _operand_dtype(op, args, dtype)
        code = ELEMENTWISE[op](
            *(
                cast(a, common)
                if common is not None and dtype_of(a) != common and not (i == 0 and op is WHERE)
                else code_of(a)
                for i, a in enumerate(args)
            ),
            **{k: (cast(v, dtype) if k == "alpha" and v != 1 else v) for k, v in kwargs.items()},
        )
        return self.var(dtype, cast(Sym(code, dtype), dtype), args)


WHERE = aten.where.self


def _operand_dtype(op, args: tuple, dtype: torch.dtype) -> torch.dtype | None:
    """The dtype the operands of ``op`` are converted to (``None``: as they are), as torch
    promotes: a floating or integer result is computed in its dtype (an integer division too), a
    comparison in its operands' common dtype (a float32 value against the constant 0.1 compares
    with 0.1 rounded to float32); a where's condition stays as it is."""
    if op in COMPARISONS:
        values = [a.dtype for a in args if isinstance(a, Sym)]
        common = values[0]
        for other in values[1:]:
            common = torch.promote_types(common, other)
        if not common.is_floating_point and any(isinstance(a, float) for a in args):
            common = torch.float64
        return common
    return None if dtype == torch.bool else dtype
