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


#: the elementwise aten operations that are a call of one of :mod:`~neurobody.fused.lanes`' ``nb_``
#: functions (overloaded for a scalar and a lane; libm's functions, selects, masks): the function
_CALLS: dict = {
    aten.abs.default: "nb_abs",
    aten.exp.default: "nb_exp",
    aten.expm1.default: "nb_expm1",
    aten.log.default: "nb_log",
    aten.log1p.default: "nb_log1p",
    aten.sqrt.default: "nb_sqrt",
    aten.sin.default: "nb_sin",
    aten.cos.default: "nb_cos",
    aten.tan.default: "nb_tan",
    aten.tanh.default: "nb_tanh",
    aten.sinh.default: "nb_sinh",
    aten.cosh.default: "nb_cosh",
    aten.atan.default: "nb_atan",
    aten.atan2.default: "nb_atan2",
    aten.hypot.default: "nb_hypot",
    aten.asin.default: "nb_asin",
    aten.acos.default: "nb_acos",
    aten.erf.default: "nb_erf",
    aten.log2.default: "nb_log2",
    aten.log10.default: "nb_log10",
    aten.exp2.default: "nb_exp2",
    aten.floor.default: "nb_floor",
    aten.ceil.default: "nb_ceil",
    aten.trunc.default: "nb_trunc",
    aten.round.default: "nb_nearbyint",  # half to even, as torch.round
    aten.sigmoid.default: "nb_sigmoid",
    aten.pow.Tensor_Scalar: "nb_pow_scalar",
    aten.pow.Tensor_Tensor: "nb_pow",
    aten.minimum.default: "nb_min",
    aten.clamp_max.default: "nb_min",
    aten.maximum.default: "nb_max",
    aten.clamp_min.default: "nb_max",
    aten.sign.default: "nb_sign",
    aten.remainder.Scalar: "nb_remainder",
    aten.remainder.Tensor: "nb_remainder",
    aten.fmod.Scalar: "nb_fmod",
    aten.fmod.Tensor: "nb_fmod",
    aten.bitwise_not.default: "nb_not",
    aten.logical_and.default: "nb_and",
    aten.logical_or.default: "nb_or",
    aten.logical_not.default: "nb_lnot",
}

#: elementwise aten operations: a function of the operands' C++ code (and the output dtype). The
#: code holds for a scalar and for a lane of systems alike: the ``nb_`` functions are overloaded for
#: both, and C++'s operators act on GCC/Clang vector types lane by lane
ELEMENTWISE: dict = {
    **{op: (lambda *x, f=f: f"{f}({', '.join(x)})") for op, f in _CALLS.items()},
    aten.add.Tensor: lambda a, b, alpha=1: f"({a} + {b})" if alpha == 1 else f"({a} + {alpha} * {b})",
    aten.sub.Tensor: lambda a, b, alpha=1: f"({a} - {b})" if alpha == 1 else f"({a} - {alpha} * {b})",
    aten.rsub.Scalar: lambda a, b, alpha=1: f"({b} - {a})" if alpha == 1 else f"({b} - {alpha} * {a})",
    aten.mul.Tensor: lambda a, b: f"({a} * {b})",
    aten.div.Tensor: lambda a, b: f"({a} / {b})",
    aten.neg.default: lambda a: f"(-{a})",
    aten.rsqrt.default: lambda a: f"(1 / nb_sqrt({a}))",
    aten.reciprocal.default: lambda a: f"(1 / {a})",
    aten.relu.default: lambda a: f"nb_max({a}, 0)",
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
