"""The fused stepper: a circuit's step lowered to one C++ loop over systems and steps.

Inductor compiles a step well, but its wrapper allocates every intermediate buffer of the step
anew each iteration of a ``while_loop``; on the paper's circuit at batch 8 that overhead was 87%
of a step (the profile in ``docs/reproduction.md``). Here the step is traced once (``make_fx``,
one system, every buffer of the circuit an input) into aten operations, and each tensor of the
trace is expanded into its elements: the per-unit sizes are tiny (3 muscles, 6 afferents), so a
step becomes straight-line scalar code, and a sum over units an unrolled sum. That code is emitted as the body of

    for each system b:  load its state into locals
        for each step i:  the step (the integrator's stages, the discrete updates, the events)
        store its state; evaluate the recorded ports

compiled with the system's C++ compiler and called through ``ctypes``: nothing is allocated per
step and the state stays in local variables. The systems of a call may be split over threads
(``threads``), each system's arithmetic unchanged. Any circuit of blocks takes this path, a user's own blocks
included, as long as its step uses the aten operations in :data:`ELEMENTWISE` and the shape
operations below (an unsupported one raises :class:`FusionError`, naming it); nothing in it knows
the paper's circuit. Requirements that tracing imposes: blocks never mix systems (the trace is of
one), a step's Python control flow does not depend on tensor values, and what a block holds per
system is declared (:meth:`~neurobody.block.Block.register_per_system`): every other tensor it
holds (a buffer, an ``nn.Parameter``, a plain attribute) is shared by the systems. Integers
shared by the systems (an index permutation) are compiled in, so that they can index. A tensor
that requires a gradient is refused: autograd follows eager stepping only.

Events are kept as :meth:`~neurobody.simulator.Simulator.advance_loop` keeps them: the first
``slots`` of each kind per system and chunk, with their step index, and the count.

A co-simulation with an external body that has C entry points (a
:class:`~neurobody.body.CompiledBody`, e.g. a MuJoCo body) runs inside the same loop
(:class:`Coupling`): before each control step the body's outputs are written into the held body's
state, after it the command goes to the body, which advances its physics there, so that a call
covers many control steps with no Python between them.

The compiled libraries are kept by the hash of their source in ``$NEUROBODY_CACHE/fused`` (by
default in the temporary folder), so a circuit compiles once per machine; ``$CXX`` and
``$NEUROBODY_CXXFLAGS`` choose the compiler and its options.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import operator
import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.fx.traceback as fx_traceback
from torch import Tensor
from torch.fx.experimental.proxy_tensor import make_fx

from .body import CompiledBody
from .circuit import Circuit

__all__ = ["Coupling", "FusionError", "FusedStepper", "build_library", "compiler"]

aten = torch.ops.aten

_CTYPES = {
    torch.float64: "double",
    torch.float32: "float",
    torch.int64: "int64_t",
    torch.int32: "int32_t",
    torch.bool: "bool",
}


#: statements (about a nanosecond each) a thread of a call must get before the call starts it
MIN_WORK_PER_THREAD = 500_000


class FusionError(RuntimeError):
    """The step cannot be fused (an unsupported operation, or no C++ compiler)."""


@dataclass(frozen=True)
class Coupling:
    """An external body inside the fused loop: before every ``control_steps``-th step the body's
    outputs (:attr:`CompiledBody.observe`) are written into the discrete state rows ``rows`` (one
    per output, as :meth:`~neurobody.circuit.Circuit.assign` writes them); after it the held
    body's command ``command(yc, yd) -> [B, n]`` goes to :attr:`CompiledBody.act`."""

    rows: tuple[int, ...]
    command: Callable
    control_steps: int


class Sym:
    """A scalar of the generated code: a C++ expression (a variable name) and its type."""

    __slots__ = ("code", "dtype")

    def __init__(self, code: str, dtype: torch.dtype) -> None:
        self.code, self.dtype = code, dtype


def _dtype_of(x) -> torch.dtype:
    if isinstance(x, Sym):
        return x.dtype
    if isinstance(x, bool):
        return torch.bool
    if isinstance(x, int):
        return torch.int64
    return torch.float64


def _promote(a, b) -> torch.dtype:
    return torch.promote_types(_dtype_of(a), _dtype_of(b))


def _literal(value, dtype: torch.dtype) -> str:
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


def _c(x) -> str:
    return x.code if isinstance(x, Sym) else _literal(x, _dtype_of(x))


def _cast(x, dtype: torch.dtype) -> str:
    return f"({_CTYPES[dtype]})({_c(x)})"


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
    aten.bitwise_not.default: lambda a: f"nb_not({a})",
    aten.logical_and.default: lambda a, b: f"((bool)({a}) && (bool)({b}))",
    aten.logical_or.default: lambda a, b: f"((bool)({a}) || (bool)({b}))",
    aten.logical_not.default: lambda a: f"(!(bool)({a}))",
}

#: clamp takes optional bounds (numbers or tensors)
_CLAMP = (aten.clamp.default, aten.clamp.Tensor)

_PREAMBLE = r"""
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


class _Emitter:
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
            statement = f"const {_CTYPES[dtype]} {name} = {code};"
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
                torch.tensor(a, dtype=_dtype_of(a)) if isinstance(schema[i].type, torch.TensorType) else a
                for i, a in enumerate(args)
            ]
            return op(*t, **kwargs).to(dtype).item()
        if op is aten.where.self and not isinstance(args[0], Sym):
            return args[1] if args[0] else args[2]
        if dtype not in _CTYPES:
            raise FusionError(f"dtype {dtype} of {op} is not supported by the fused step")
        # a floating result is computed in its dtype, as torch promotes (an integer division too)
        promote = dtype.is_floating_point
        code = ELEMENTWISE[op](
            *(_cast(a, dtype) if promote and _dtype_of(a) != dtype else _c(a) for a in args), **kwargs
        )
        return self.var(dtype, f"({_CTYPES[dtype]})({code})", args)


def _array(x) -> np.ndarray:
    return x if isinstance(x, np.ndarray) else np.asarray(x, dtype=object)


def _constant_array(t: Tensor) -> np.ndarray:
    return np.asarray(t.detach().cpu().tolist(), dtype=object).reshape(tuple(t.shape))


def _reduce(a: np.ndarray, dims, keepdim: bool, fold: Callable) -> np.ndarray:
    """Reduce ``a`` over ``dims`` (all when empty) with ``fold(values) -> value``."""
    nd = a.ndim
    dims = sorted({d % nd for d in (range(nd) if not dims else dims)}) if nd else []
    keep = [d for d in range(nd) if d not in dims]
    moved = np.transpose(a, keep + dims)
    kept_shape = [a.shape[d] for d in keep]
    rows = moved.reshape(int(np.prod(kept_shape, dtype=np.int64)), -1)
    out = np.empty(rows.shape[0], dtype=object)
    for r in range(rows.shape[0]):
        out[r] = fold(list(rows[r]))
    out = out.reshape(kept_shape)
    if keepdim:
        out = out.reshape([1 if d in dims else a.shape[d] for d in range(nd)])
    return out


class _Lowering:
    """Runs an aten graph on object arrays of scalars (:class:`Sym` or Python numbers)."""

    def __init__(self, gm: torch.fx.GraphModule, em: _Emitter) -> None:
        self.gm, self.em = gm, em

    def run(self, inputs: Sequence) -> list:
        env: dict = {}
        placeholders = iter(inputs)
        outputs = None
        for node in self.gm.graph.nodes:
            if node.op == "placeholder":
                env[node] = next(placeholders)
            elif node.op == "get_attr":
                env[node] = _constant_array(getattr(self.gm, node.target))
            elif node.op == "call_function":
                args = torch.fx.node.map_arg(node.args, lambda n: env[n])
                kwargs = torch.fx.node.map_arg(node.kwargs, lambda n: env[n])
                try:
                    env[node] = self.call(node, args, kwargs)
                except FusionError as error:
                    block = node.meta.get("custom", {}).get("block")
                    if block is None:
                        raise
                    raise FusionError(f"block {block!r}: {error}") from None
            elif node.op == "output":
                outputs = torch.fx.node.map_arg(node.args[0], lambda n: env[n])
        return list(outputs)

    def _elementwise(self, op, node, args, kwargs) -> np.ndarray:
        dtype = node.meta["val"].dtype
        arrays = [a for a in args if isinstance(a, np.ndarray)]
        shape = np.broadcast_shapes(*(a.shape for a in arrays)) if arrays else ()
        cols = [np.broadcast_to(a, shape).reshape(-1) if isinstance(a, np.ndarray) else None for a in args]
        out = np.empty(int(np.prod(shape, dtype=np.int64)), dtype=object)
        for i in range(out.size):
            operands = tuple(c[i] if c is not None else a for c, a in zip(cols, args, strict=True))
            out[i] = self.em.elem(op, operands, dtype, kwargs)
        return out.reshape(shape)

    def convert(self, x, dtype: torch.dtype):
        """A scalar in another dtype."""
        if isinstance(x, Sym):
            return x if x.dtype == dtype else self.em.var(dtype, _cast(x, dtype), (x,))
        return torch.tensor(x, dtype=_dtype_of(x)).to(dtype).item()

    def matmul(self, a: np.ndarray, b: np.ndarray, dtype: torch.dtype) -> np.ndarray:
        """``a @ b`` of ``[..., n, k]`` and ``[..., k, m]`` (batch dimensions alike), sums unrolled."""
        lead = a.shape[:-2]
        a, b = a.reshape((-1,) + a.shape[-2:]), b.reshape((-1,) + b.shape[-2:])
        out = np.empty((a.shape[0], a.shape[1], b.shape[2]), dtype=object)
        for q, i, j in np.ndindex(*out.shape):
            s = self.em.elem(aten.mul.Tensor, (a[q, i, 0], b[q, 0, j]), dtype)
            for k in range(1, a.shape[2]):
                s = self.em.elem(
                    aten.add.Tensor, (s, self.em.elem(aten.mul.Tensor, (a[q, i, k], b[q, k, j]), dtype)), dtype
                )
            out[q, i, j] = s
        return out.reshape(lead + out.shape[1:])

    def _softplus(self, node, x: np.ndarray, beta=1, threshold=20) -> np.ndarray:
        """torch's softplus: ``x`` where ``beta x > threshold``, else ``log1p(exp(beta x)) / beta``."""
        dtype, em = node.meta["val"].dtype, self.em
        out = np.empty(x.size, dtype=object)
        for i, v in enumerate(x.reshape(-1)):
            bx = em.elem(aten.mul.Tensor, (v, beta), dtype)
            soft = em.elem(aten.log1p.default, (em.elem(aten.exp.default, (bx,), dtype),), dtype)
            soft = em.elem(aten.div.Tensor, (soft, beta), dtype)
            out[i] = em.elem(aten.where.self, (em.elem(aten.gt.Scalar, (bx, threshold), torch.bool), v, soft), dtype)
        return out.reshape(x.shape)

    def call(self, node, args, kwargs):
        op = node.target
        em = self.em
        val = node.meta.get("val")
        shape = tuple(val.shape) if isinstance(val, Tensor) else None
        if op is operator.getitem:
            return args[0][args[1]]
        if op in ELEMENTWISE:
            return self._elementwise(op, node, args, kwargs)
        if op in _CLAMP:
            x, lo, hi = (list(args) + [None, None])[:3]
            lo, hi = kwargs.get("min", lo), kwargs.get("max", hi)
            if lo is not None:
                x = self._elementwise(aten.clamp_min.default, node, (x, lo), {})
            if hi is not None:
                x = self._elementwise(aten.clamp_max.default, node, (x, hi), {})
            return x
        if op is aten.softplus.default:
            return self._softplus(node, _array(args[0]), *args[1:])
        if op is aten.gather.default:
            a, dim, index = _array(args[0]), args[1], _constant_index(args[2], node)
            return np.take_along_axis(a, index, axis=dim % a.ndim)
        if op is aten.cumsum.default:
            a = _array(args[0])
            dim = args[1] % a.ndim
            out = np.moveaxis(a, dim, -1).copy()
            for i in np.ndindex(*out.shape[:-1]):
                for j in range(out.shape[-1]):
                    x = self.convert(out[i + (j,)], val.dtype)
                    out[i + (j,)] = x if j == 0 else em.elem(aten.add.Tensor, (out[i + (j - 1,)], x), val.dtype)
            return np.moveaxis(out, -1, dim)
        if op in (aten._to_copy.default, aten.to.dtype, aten.to.dtype_layout):
            a = _array(args[0])
            return np.array([self.convert(x, val.dtype) for x in a.reshape(-1)] or [], dtype=object).reshape(a.shape)
        if op in (aten.view.default, aten._unsafe_view.default, aten.reshape.default, aten.squeeze.dim):
            return _array(args[0]).reshape(shape)
        if op in (aten.squeeze.default, aten.squeeze.dims, aten.unsqueeze.default, aten.view_as.default):
            return _array(args[0]).reshape(shape)
        if op in (aten.clone.default, aten.alias.default, aten.lift_fresh_copy.default, aten.detach.default):
            return _array(args[0])
        if op is aten.t.default:
            return _array(args[0]).T
        if op is aten.transpose.int:
            return np.swapaxes(_array(args[0]), args[1], args[2])
        if op is aten.permute.default:
            return np.transpose(_array(args[0]), [d % len(args[1]) for d in args[1]])
        if op is aten.expand.default:
            return np.broadcast_to(_array(args[0]), shape)
        if op in (aten.split_with_sizes.default, aten.split.Tensor):
            a, sizes = _array(args[0]), args[1]
            dim = (args[2] if len(args) > 2 else kwargs.get("dim", 0)) % a.ndim
            if isinstance(sizes, int):
                sizes = [min(sizes, a.shape[dim] - s) for s in range(0, a.shape[dim], sizes)]
            return np.split(a, np.cumsum(sizes)[:-1], axis=dim)
        if op is aten.unbind.int:
            a = _array(args[0])
            dim = (args[1] if len(args) > 1 else 0) % a.ndim
            return [np.take(a, i, axis=dim) for i in range(a.shape[dim])]
        if op is aten.stack.default:
            dim = args[1] if len(args) > 1 else 0
            return np.stack([_array(x) for x in args[0]], axis=dim % (len(shape)))
        if op is aten.cat.default:
            dim = args[1] if len(args) > 1 else 0
            parts = [_array(x) for x in args[0] if _array(x).size or _array(x).ndim > 1]
            return np.concatenate(parts, axis=dim % len(shape)).reshape(shape)
        if op is aten.slice.Tensor:
            a = _array(args[0])
            dim, start, end, step = (list(args[1:]) + [0, None, None, 1][len(args) - 1 :])[:4]
            index = [slice(None)] * a.ndim
            index[dim % a.ndim] = slice(start, end, step)
            return a[tuple(index)]
        if op is aten.index.Tensor:
            a = _array(args[0])
            index = tuple(slice(None) if i is None else _constant_index(i, node) for i in args[1])
            return a[index].reshape(shape)
        if op is aten.index_select.default:
            return np.take(_array(args[0]), _constant_index(args[2], node), axis=args[1]).reshape(shape)
        if op is aten.flip.default:
            return np.flip(_array(args[0]), axis=tuple(args[1]))
        if op is aten.select.int:
            a = _array(args[0])
            return np.take(a, args[2], axis=args[1] % a.ndim)
        if op in (aten.sum.dim_IntList, aten.sum.default, aten.mean.dim, aten.mean.default):
            a = _array(args[0])
            dims = args[1] if len(args) > 1 else None
            keepdim = args[2] if len(args) > 2 else kwargs.get("keepdim", False)
            mean = op in (aten.mean.dim, aten.mean.default)
            dtype = val.dtype

            def total(xs, dtype=dtype, mean=mean):
                s = self.convert(xs[0], dtype)
                for x in xs[1:]:
                    s = em.elem(aten.add.Tensor, (s, x), dtype)
                return em.elem(aten.div.Tensor, (s, float(len(xs))), dtype) if mean else s

            return _reduce(a, dims, keepdim, total).reshape(shape)
        if op in (aten.amax.default, aten.amin.default, aten.any.dim, aten.all.dim, aten.any.default, aten.all.default):
            a = _array(args[0])
            dims = args[1] if len(args) > 1 else None
            dims = [dims] if isinstance(dims, int) else dims
            keepdim = args[2] if len(args) > 2 else kwargs.get("keepdim", False)
            combine = {
                aten.amax.default: aten.maximum.default,
                aten.amin.default: aten.minimum.default,
                aten.any.dim: aten.logical_or.default,
                aten.any.default: aten.logical_or.default,
                aten.all.dim: aten.logical_and.default,
                aten.all.default: aten.logical_and.default,
            }[op]
            dtype = val.dtype

            def fold(xs, combine=combine, dtype=dtype):
                s = self.convert(xs[0], dtype)
                for x in xs[1:]:
                    s = em.elem(combine, (s, x), dtype)
                return s

            return _reduce(a, dims, keepdim, fold).reshape(shape)
        if op is aten.linalg_vector_norm.default:
            a = _array(args[0])
            order = args[1] if len(args) > 1 else kwargs.get("ord", 2)
            if order != 2:
                raise FusionError(f"linalg_vector_norm of order {order} is not supported by the fused step")
            dims = args[2] if len(args) > 2 else kwargs.get("dim")
            keepdim = args[3] if len(args) > 3 else kwargs.get("keepdim", False)
            dtype = val.dtype

            def norm(xs, dtype=dtype):
                s = em.elem(aten.mul.Tensor, (xs[0], xs[0]), dtype)
                for x in xs[1:]:
                    s = em.elem(aten.add.Tensor, (s, em.elem(aten.mul.Tensor, (x, x), dtype)), dtype)
                return em.elem(aten.sqrt.default, (s,), dtype)

            return _reduce(a, dims, keepdim, norm).reshape(shape)
        if op in (aten.bmm.default, aten.mm.default, aten.mv.default, aten.dot.default):
            a, b = _array(args[0]), _array(args[1])
            a = a if a.ndim > 1 else a[None, :]
            b = b if b.ndim > 1 else b[:, None]
            return self.matmul(a, b, val.dtype).reshape(shape)
        if op is aten.addmm.default:
            bias, a, b = (_array(x) for x in args[:3])
            beta, alpha = kwargs.get("beta", 1), kwargs.get("alpha", 1)
            if beta != 1 or alpha != 1:
                raise FusionError(f"addmm with beta={beta}, alpha={alpha} is not supported by the fused step")
            product = self.matmul(a, b, val.dtype)
            return self._elementwise(aten.add.Tensor, node, (np.broadcast_to(bias, product.shape), product), {})
        if op in (
            aten.zeros_like.default,
            aten.ones_like.default,
            aten.full_like.default,
            aten.new_zeros.default,
            aten.new_ones.default,
            aten.new_full.default,
            aten.zeros.default,
            aten.ones.default,
            aten.full.default,
            aten.scalar_tensor.default,
            aten.arange.start_step,
            aten.arange.default,
            aten.arange.start,
        ):
            return _constant_array(op(*_like(node, args), **kwargs))
        raise FusionError(f"the fused step does not support the operation {op} (node {node.name})")


def _constant_index(index: np.ndarray, node) -> np.ndarray:
    """An index array whose entries are all known (indexing by a state value is not lowered)."""
    flat = _array(index).reshape(-1)
    if any(isinstance(i, Sym) for i in flat):
        raise FusionError(f"the fused step cannot index by a value computed in the step (node {node.name})")
    return np.asarray(flat.tolist(), dtype=np.int64).reshape(_array(index).shape)


def _like(node, args) -> list:
    """Arguments for a creation operation run for real: arrays become zeros of their shape and dtype."""
    return [
        torch.zeros(a.shape, dtype=node.args[i].meta["val"].dtype) if isinstance(a, np.ndarray) else a
        for i, a in enumerate(args)
    ]


#: the compiler's options ($NEUROBODY_CXXFLAGS replaces them): IEEE arithmetic, with no
#: floating-point traps to preserve (which frees if-conversion). Nothing the compiler may choose
#: by the code around a step: no contraction into fused multiply-adds and no divisions done as
#: products with a shared reciprocal, so that a run's numbers do not depend on what it records or
#: on how its steps are split into calls (a replay recording other ports differed from its
#: exploration by 1e-17 with the first, the co-simulation in one call from a control step per
#: call by 2e-16 with the second). The reciprocals had made the step 8% faster at batch 8
CXXFLAGS = ["-O2", "-march=native", "-fno-math-errno", "-fno-trapping-math", "-ffp-contract=off"]
#: added for a step of more statements than LARGE_STEP: cheaper register allocation and no
#: partial-redundancy elimination, which at -O2 take most of the compile (a quadruped's step of
#: 27,000 statements: 36 s of CPU at -O2, 21 s with these)
LARGE_STEP, LARGE_STEP_FLAGS = 10_000, ["-fno-tree-pre", "-fira-region=one", "-fira-algorithm=priority"]


def compiler() -> str | None:
    """The C++ compiler the fused step uses (``$CXX``, else the first of c++, g++, clang++ found)."""
    return os.environ.get("CXX") or next((c for c in (shutil.which(n) for n in ("c++", "g++", "clang++")) if c), None)


def _cache_dir() -> Path:
    return Path(os.environ.get("NEUROBODY_CACHE", Path(tempfile.gettempdir()) / f"neurobody_{os.getuid()}")) / "fused"


def build_library(source: str, extra_flags: Sequence[str] = ()) -> ctypes.CDLL:
    """Compile C++ ``source`` into a shared library, kept by the hash of the source and flags in
    ``$NEUROBODY_CACHE/fused``; ``extra_flags`` (include and library paths) follow the usual ones.

    Raises:
        FusionError: no C++ compiler, or the source did not compile (with the compiler's message).
    """
    cxx = compiler()
    if cxx is None:
        raise FusionError("the fused step needs a C++ compiler (set $CXX): none of c++, g++, clang++ was found")
    flags = CXXFLAGS + (LARGE_STEP_FLAGS if source.count(";") > LARGE_STEP else [])
    flags = os.environ.get("NEUROBODY_CXXFLAGS", " ".join(flags)).split() + [
        "-std=c++17",
        "-shared",
        "-fPIC",
        "-pthread",
    ]
    extra = list(extra_flags)
    # -march=native: the library is this machine's
    key = hashlib.sha256((platform.node() + cxx + " ".join(flags + extra) + source).encode()).hexdigest()[:24]
    folder = _cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"step_{key}.so"
    if not lib.exists():
        # names of this process's own: another may be compiling the same step
        src = folder / f"step_{key}.{os.getpid()}.cpp"
        src.write_text(source)
        tmp = src.with_suffix(".so")
        # the extra flags (libraries) after the source, where the linker looks for what it needs
        done = subprocess.run([cxx, *flags, str(src), "-o", str(tmp), *extra], capture_output=True, text=True)
        if done.returncode:
            raise FusionError(f"compiling the fused step failed ({cxx}):\n{done.stderr[-4000:]}")
        os.replace(tmp, lib)
        src.unlink()
    return ctypes.CDLL(str(lib))


class FusedStepper:
    """``n`` steps of every system in one call of a compiled C++ loop.

    Args:
        step: ``(yc, yd, t) -> (yc, yd, events)``, the simulator's pure step.
        read: ``(yc, yd) -> tuple of [B, *shape]``, the recorded ports.
        circuit: the circuit whose buffers (parameters, constants) the two functions read; they
            are inputs of the compiled code, so changed values are used at the next call.
        yc, yd: an example state ``[D, B]`` (its dtype is the compiled one).
        event_names: the events the step returns, in this order.
        slots: events of each kind kept per system and chunk.
        dt: the step (for the step times ``t0 + (offset + i) * dt``, ``i`` the step of a call).
        samples: samples recorded per call. 1: the recorded ports at the end of the chunk
            (``[B, *shape]`` each). More: the ports after every ``every``-th step of the
            chunk, counted from ``skip`` steps before its start (``[samples, B, *shape]``
            each, the first ``(skip + n) // every`` of them written), so that one call covers
            many samples and the Python between calls is paid once for all of them.
        every: steps between samples (with ``samples`` > 1).
        threads: threads the systems are split over in each call (``None``: torch's intra-op
            threads, :func:`torch.get_num_threads`, at the call; with a body, the body's); the
            numbers do not depend on it.
        coupling: run an external body inside the loop (:class:`Coupling`); each call then takes
            its :class:`~neurobody.body.CompiledBody` and ``n`` must be a whole number of
            control steps.

    Raises:
        FusionError: the step uses an operation the fusion does not support, or no C++ compiler.
    """

    def __init__(
        self,
        step: Callable,
        read: Callable,
        circuit: Circuit,
        yc: Tensor,
        yd: Tensor,
        event_names: Sequence[str],
        slots: int,
        dt: float,
        samples: int = 1,
        every: int = 1,
        threads: int | None = None,
        coupling: Coupling | None = None,
    ) -> None:
        if int(samples) < 1 or int(every) < 1:
            raise ValueError(f"samples and every must be >= 1, got samples={samples}, every={every}")
        if threads is not None and int(threads) < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.samples, self.every = int(samples), int(every)
        self.coupling = coupling
        self.threads = None if threads is None else int(threads)
        self.circuit = circuit
        self.names = list(event_names)
        self.slots = int(slots)
        self.dtype = yc.dtype
        if self.dtype not in (torch.float64, torch.float32):
            raise FusionError(f"the fused step supports float64 and float32 states, not {self.dtype}")
        batch = yc.shape[-1]
        named = _named_tensors(circuit)
        grad = [name for name, b in named if b.requires_grad]
        if grad:
            raise FusionError(
                f"{', '.join(grad)} require(s) a gradient, and the fused step does not differentiate:"
                " step eagerly (compile=False)"
            )
        per_system = circuit.per_system_buffers(batch)
        self.batched = [name in per_system for name, _ in named]
        # where each tensor lives: read anew at each call (circuit.to(dtype) replaces them)
        self.buffer_slots = _tensor_slots(circuit)
        self.buffer_specs = [(b.shape, b.dtype) for _, b in named]
        #: the shared integer tensors, compiled in as constants
        self.literals = {
            k: b.clone() for k, (_, b) in enumerate(named) if not self.batched[k] and not b.dtype.is_floating_point
        }
        self._results: list | None = None
        self.shapes = (tuple(yc.shape), tuple(yd.shape))
        self._buffers: list[Tensor] = []
        self._pointers: list[int] = []
        self.batch = batch
        one = [b[:1] if batched else b for (_, b), batched in zip(named, self.batched, strict=True)]
        yc1, yd1 = yc[:, :1].clone(), yd[:, :1].clone()
        t = torch.zeros((), dtype=torch.float64)

        def traced_step(yc, yd, t, *buffers):
            with _buffers(circuit, buffers):
                yc, yd, events = step(yc, yd, t)
            flat = [yc, yd]
            for name in self.names:
                e = events[name]
                flat += [e.mask, e.time, e.values]
            return tuple(flat)

        def traced_read(yc, yd, *buffers):
            with _buffers(circuit, buffers):
                return tuple(read(yc, yd))

        def traced_command(yc, yd, *buffers):
            with _buffers(circuit, buffers):
                return (coupling.command(yc, yd),)

        # a tensor a block holds as a plain attribute is read as a constant of the trace; the
        # node metadata kept names the block of an operation that cannot be lowered
        trace = {"tracing_mode": "fake", "_allow_non_fake_inputs": True}
        try:
            with fx_traceback.preserve_node_meta():
                g_step = make_fx(traced_step, **trace)(yc1, yd1, t, *one)
                g_read = make_fx(traced_read, **trace)(yc1, yd1, *one)
                g_command = make_fx(traced_command, **trace)(yc1, yd1, *one) if coupling else None
        except Exception as error:  # a data-dependent branch, an op fake tensors cannot run
            where = "".join(f" {note}" for note in getattr(error, "__notes__", ()) if note.startswith("in block"))
            raise FusionError(
                f"the step could not be traced for fusion{where}: {type(error).__name__}: {error}"
            ) from error
        outs = _outputs(g_step)
        if tuple(outs[0].meta["val"].shape) != tuple(yc1.shape) or tuple(outs[1].meta["val"].shape) != tuple(yd1.shape):
            raise FusionError(
                "the step of one system returned a state of another shape: a block mixes systems, or holds"
                " per-system values the circuit does not know of (see Circuit.per_system_buffers)"
            )
        self.read_shapes = [tuple(n.meta["val"].shape[1:]) for n in _outputs(g_read)]
        self.event_specs = []
        for k in range(len(self.names)):
            _, time, values = outs[2 + 3 * k : 5 + 3 * k]
            self.event_specs.append((time.meta["val"].dtype, values.meta["val"].dtype, values.meta["val"].shape[-1]))
        # per system: the event times and values of every kind, then the samples
        self.real_sizes: dict[torch.dtype, int] = {}
        for t_type, v_type, width in self.event_specs:
            self.real_sizes[t_type] = self.real_sizes.get(t_type, 0) + self.slots
            self.real_sizes[v_type] = self.real_sizes.get(v_type, 0) + self.slots * width
        per_sample = sum(math.prod(s) for s in self.read_shapes)
        self.real_sizes[self.dtype] = self.real_sizes.get(self.dtype, 0) + self.samples * per_sample
        source = self._source(g_step, g_read, g_command, yc1, yd1, one, dt)
        self.source = source
        #: statements per step of one system (the work a call's threads share)
        self.statements = max(1, source.count(";"))
        self.lib = build_library(source)
        self.fn = self.lib.nb_chunk
        self.fn.restype = None
        self.fn.argtypes = [
            ctypes.c_int64,
            ctypes.c_int64,
            ctypes.c_int64,
            ctypes.c_double,
            ctypes.c_int64,
            ctypes.c_int64,
            ctypes.POINTER(ctypes.c_void_p),
        ]
        self.refresh()

    def _source(self, g_step, g_read, g_command, yc1, yd1, buffers, dt: float) -> str:
        T = _CTYPES[self.dtype]
        em = _Emitter("v")
        prologue, per_system = [], []
        inputs = []
        for k, (buf, batched) in enumerate(zip(buffers, self.batched, strict=True)):
            ctype = _CTYPES.get(buf.dtype)
            if ctype is None:
                raise FusionError(f"a circuit buffer has dtype {buf.dtype}, which the fused step does not support")
            if not batched and not buf.dtype.is_floating_point:
                # integers shared by the systems (an index permutation) are known when compiling,
                # so that they can index; :meth:`fits` sees when they change
                inputs.append(_constant_array(buf))
                continue
            prologue.append(f"const {ctype}* P{k} = (const {ctype}*)args[{2 + k}];")
            arr = np.empty(buf.numel(), dtype=object)
            for j in range(buf.numel()):
                # a per-system buffer is [B, ...]: system b's values start at b * (its size per system)
                where = f"P{k}[b * {buf.numel()} + {j}]" if batched else f"P{k}[{j}]"
                (per_system if batched else prologue).append(f"const {ctype} p{k}_{j} = {where};")
                arr[j] = Sym(f"p{k}_{j}", buf.dtype)
            inputs.append(arr.reshape(tuple(buf.shape)))
        first_event = 2 + len(buffers)
        dc, dd = yc1.shape[0], yd1.shape[0]
        yc_syms = np.array([Sym(f"yc{k}", self.dtype) for k in range(dc)], dtype=object).reshape(dc, 1)
        yd_syms = np.array([Sym(f"yd{k}", self.dtype) for k in range(dd)], dtype=object).reshape(dd, 1)
        t_sym = np.array(Sym("t", torch.float64), dtype=object)
        outs = _Lowering(g_step, em).run([yc_syms, yd_syms, t_sym, *inputs])
        body = em.live([x for out in outs for x in np.asarray(out, dtype=object).reshape(-1)])
        new_c, new_d = outs[0].reshape(-1), outs[1].reshape(-1)
        assign = [f"const {T} n_yc{k} = {_c(v)};" for k, v in enumerate(new_c)]
        assign += [f"const {T} n_yd{k} = {_c(v)};" for k, v in enumerate(new_d)]
        assign += [f"yc{k} = n_yc{k};" for k in range(dc)] + [f"yd{k} = n_yd{k};" for k in range(dd)]
        events, ev_decl, ev_store = [], [], []
        slot = 4  # pointers per kind of event: count, step, time, values
        for k in range(len(self.names)):
            mask, time, values = outs[2 + 3 * k : 5 + 3 * k]
            t_type, v_type, width = self.event_specs[k]
            p = f"e{k}"
            ev_decl += [
                f"int64_t* {p}_count = (int64_t*)ev[{slot * k}];",
                f"int64_t* {p}_step = (int64_t*)ev[{slot * k + 1}];",
                f"{_CTYPES[t_type]}* {p}_time = ({_CTYPES[t_type]}*)ev[{slot * k + 2}];",
                f"{_CTYPES[v_type]}* {p}_values = ({_CTYPES[v_type]}*)ev[{slot * k + 3}];",
            ]
            vals = values.reshape(-1)
            events += [
                f"if ({_c(mask.reshape(-1)[0])}) {{",
                f"  if ({p}_n < {self.slots}) {{",
                f"    {p}_step[{p}_n * B + b] = i;",
                f"    {p}_time[{p}_n * B + b] = {_c(time.reshape(-1)[0])};",
                *(f"    {p}_values[({p}_n * B + b) * {width} + {j}] = {_c(v)};" for j, v in enumerate(vals)),
                "  }",
                f"  ++{p}_n;",
                "}",
            ]
            ev_store.append(f"{p}_count[b] = {p}_n;")
        em_read = _Emitter("r")
        yc_r = np.array([Sym(f"yc{k}", self.dtype) for k in range(dc)], dtype=object).reshape(dc, 1)
        yd_r = np.array([Sym(f"yd{k}", self.dtype) for k in range(dd)], dtype=object).reshape(dd, 1)
        read_outs = _Lowering(g_read, em_read).run([yc_r, yd_r, *inputs])
        samples = []
        # sample s of system b: [S, B, *shape] (S = 1: [B, *shape], s = 0)
        for k, out in enumerate(read_outs):
            flat = out.reshape(-1)
            samples += [f"out[{k}][(s * B + b) * {flat.size} + {j}] = {_c(v)};" for j, v in enumerate(flat)]
        read = em_read.live([x for o in read_outs for x in o.reshape(-1)]) + samples
        observe, act, body_decl, body_store = self._coupling_code(
            g_command, inputs, dc, dd, first_event, n_reads=len(read_outs)
        )
        if self.samples > 1 or self.coupling is not None:
            # inside the step loop, after the state is updated: step skip + i + 1 is due
            in_loop = [
                f"if ((skip + i + 1) % {self.every} == 0) {{",
                f"  const int64_t s = (skip + i + 1) / {self.every} - 1;",
                *("  " + x for x in read),
                "}",
            ]
            at_end = []
        else:
            in_loop, at_end = [], ["{", "  const int64_t s = 0;", *("  " + x for x in read), "}"]
        n_ev = len(self.names)
        lines = [
            _PREAMBLE,
            # args: the state (yc then yd, [D, B] each), the finite flag, the buffers, the events, the samples
            # systems b_lo..b_hi-1; each writes only its own state, events and samples
            "static void nb_range(int64_t B, int64_t b_lo, int64_t b_hi, int64_t n, int64_t skip, double t0,",
            "                     int64_t offset, void** args, bool* finite_out) {",
            f"  {T}* yc = ({T}*)args[0];",
            f"  {T}* yd = yc + {dc} * B;",
            f"  void** ev = args + {first_event};",
            f"  {T}** out = ({T}**)(args + {first_event + slot * n_ev});",
            "  bool all_finite = true;",
            *("  " + x for x in prologue + ev_decl + body_decl),
            "  for (int64_t b = b_lo; b < b_hi; ++b) {",
            *("    " + x for x in per_system),
            *(f"    {T} yc{k} = yc[{k} * B + b];" for k in range(dc)),
            *(f"    {T} yd{k} = yd[{k} * B + b];" for k in range(dd)),
            *(f"    int64_t e{k}_n = 0;" for k in range(n_ev)),
            *(["    int64_t failed_at = 0;"] if self.coupling is not None else []),
            "    for (int64_t i = 0; i < n; ++i) {",
            *("      " + x for x in observe),
            # the time of the run's step offset + i from its start t0 (an int to double, then one
            # product), whatever the calls the run is split into
            f"      const double t = t0 + (double)(offset + i) * {dt!r};",
            *("      " + x for x in body + events + assign + in_loop + act),
            "    }",
            *("    " + x for x in ev_store + body_store),
            *(f"    yc[{k} * B + b] = yc{k};" for k in range(dc)),
            *(f"    yd[{k} * B + b] = yd{k};" for k in range(dd)),
            *(
                f"    all_finite = all_finite && std::isfinite(y{k});"
                for k in [f"c{j}" for j in range(dc)] + [f"d{j}" for j in range(dd)]
            ),
            *("    " + x for x in at_end),
            "  }",
            "  *finite_out = all_finite;",
            "}",
            # the systems split over `threads` threads (this one among them), joined before return
            'extern "C" void nb_chunk(int64_t B, int64_t n, int64_t skip, double t0, int64_t offset,'
            " int64_t threads, void** args) {",
            "  const int64_t k = threads < 1 ? 1 : (threads > B ? B : threads);",
            "  std::vector<char> ok(k, 1);",
            "  std::vector<std::thread> pool;",
            "  for (int64_t j = 1; j < k; ++j)",
            "    pool.emplace_back([=, &ok] {",
            "      bool f;",
            "      nb_range(B, j * B / k, (j + 1) * B / k, n, skip, t0, offset, args, &f);",
            "      ok[j] = f;",
            "    });",
            "  bool f0;",
            "  nb_range(B, 0, B / k, n, skip, t0, offset, args, &f0);",
            "  ok[0] = f0;",
            "  for (auto& th : pool) th.join();",
            "  bool all = true;",
            "  for (char c : ok) all = all && c;",
            "  ((int64_t*)args[1])[0] = all;",
            "}",
        ]
        return "\n".join(lines) + "\n"

    def _coupling_code(self, g_command, inputs, dc: int, dd: int, first_event: int, n_reads: int) -> tuple:
        """The co-simulation's code (:class:`Coupling`): the body's outputs into the held rows at
        the start of each control step, the command to the body at its end (a system whose body
        fails stops, ``failed_at`` its step + 1), their declarations and the failure's store."""
        if self.coupling is None:
            return [], [], [], []
        T, c = _CTYPES[self.dtype], self.coupling
        em = _Emitter("k")
        yc_k = np.array([Sym(f"yc{k}", self.dtype) for k in range(dc)], dtype=object).reshape(dc, 1)
        yd_k = np.array([Sym(f"yd{k}", self.dtype) for k in range(dd)], dtype=object).reshape(dd, 1)
        command = _Lowering(g_command, em).run([yc_k, yd_k, *inputs])[0].reshape(-1)
        # the body's pointers follow the samples: observe, act, its context, the failures [B]
        base = first_event + 4 * len(self.names) + n_reads
        decl = [
            f"auto body_observe = (void (*)(void**, int64_t, double*))args[{base}];",
            f"auto body_act = (int64_t (*)(void**, int64_t, const double*))args[{base + 1}];",
            f"void** body = (void**)args[{base + 2}];",
            f"int64_t* failed = (int64_t*)args[{base + 3}];",
        ]
        observe = [
            f"if (i % {c.control_steps} == 0) {{",
            f"  double obs[{len(c.rows)}];",
            "  body_observe(body, b, obs);",
            *(f"  yd{r} = ({T})obs[{j}];" for j, r in enumerate(c.rows)),
            "}",
        ]
        act = [
            f"if ((i + 1) % {c.control_steps} == 0) {{",
            *("  " + x for x in em.live(list(command))),
            f"  const double cmd[{command.size}] = {{{', '.join(f'(double){_c(v)}' for v in command)}}};",
            "  if (body_act(body, b, cmd)) { failed_at = i + 1; break; }",
            "}",
        ]
        return observe, act, decl, ["failed[b] = failed_at;"]

    def fits(self, yc: Tensor, yd: Tensor) -> bool:
        """Whether this compiled step runs the state ``(yc, yd)`` with the circuit's tensors as
        they are: the state's dtype and batch size (which decides the tensors held per system),
        the tensors' shapes and dtypes, and the values of the integers compiled in."""
        if yc.dtype != self.dtype or yc.shape[-1] != self.batch:
            return False
        current = [getattr(owner, table)[leaf] for owner, table, leaf in self.buffer_slots]
        if [(b.shape, b.dtype) for b in current] != self.buffer_specs:
            return False
        return all(torch.equal(current[k], v) for k, v in self.literals.items())

    def refresh(self) -> None:
        """Read the buffers' addresses again (the simulator does at the start of every run:
        ``circuit.to(dtype)`` may have replaced them; values changed in place need nothing)."""
        current = [getattr(owner, table)[leaf] for owner, table, leaf in self.buffer_slots]
        for buf, (shape, dtype), (_, _, leaf) in zip(current, self.buffer_specs, self.buffer_slots, strict=True):
            if buf.shape != shape or buf.dtype != dtype or not buf.is_contiguous():
                raise FusionError(
                    f"buffer {leaf} is now {tuple(buf.shape)} {buf.dtype}, fused as {tuple(shape)} {dtype}"
                )
        # the tensors are kept, so that the addresses stay theirs
        self._buffers, self._pointers = current, [b.data_ptr() for b in current]

    def _outputs(self, batch: int) -> tuple:
        """Buffers for one call's results: the state (yc then yd), one tensor of integers (the
        finite flag, event counts and steps) and one per dtype of the event times, values and
        samples, with the views the call returns into them."""
        dc, dd, slots = self.shapes[0][0], self.shapes[1][0], self.slots
        state = torch.zeros((dc + dd) * batch, dtype=self.dtype)
        ints = torch.zeros(1 + len(self.names) * (1 + slots) * batch, dtype=torch.int64)
        reals = {dt: torch.zeros(size * batch, dtype=dt) for dt, size in self.real_sizes.items()}
        offsets = dict.fromkeys(reals, 0)

        def take(dtype: torch.dtype, shape: tuple[int, ...]) -> Tensor:
            size = math.prod(shape)
            view = reals[dtype][offsets[dtype] : offsets[dtype] + size].view(shape)
            offsets[dtype] += size
            return view

        events = {}
        for k, (name, (t_type, v_type, width)) in enumerate(zip(self.names, self.event_specs, strict=True)):
            start = 1 + k * (1 + slots) * batch
            count = ints[start : start + batch]
            steps = ints[start + batch : start + (1 + slots) * batch].view(slots, batch)
            events[name] = (count, steps, take(t_type, (slots, batch)), take(v_type, (slots, batch, width)))
        lead = (self.samples, batch) if self.samples > 1 or self.coupling is not None else (batch,)
        samples = tuple(take(self.dtype, (*lead, *s)) for s in self.read_shapes)
        pointers = [ints.data_ptr()] + [x.data_ptr() for e in events.values() for x in e]
        pointers += [x.data_ptr() for x in samples]
        views = (state[: dc * batch].view(dc, batch), state[dc * batch :].view(dd, batch))
        failed = torch.zeros(batch, dtype=torch.int64)
        return state, views, events, samples, ints[0], pointers, failed

    def __call__(
        self,
        yc: Tensor,
        yd: Tensor,
        t0: Tensor,
        n: Tensor,
        skip: int = 0,
        body: CompiledBody | None = None,
        offset: int = 0,
    ) -> tuple:
        """The signature and results of :meth:`~neurobody.simulator.Simulator.advance_loop`, in
        buffers kept between calls: two sets, used in turn, so that the results of a call (the
        state it started from, too) stay valid until the next but one. ``skip``: the steps
        since the last sample before the chunk (``samples`` > 1). ``offset``: the steps from
        ``t0`` to the chunk's first (a run passes its start and its steps so far, so that its
        step times do not depend on how it is split into calls). With a :class:`Coupling`,
        ``body`` is the body to run, and a sixth result ``failed [B]`` is nonzero (the step + 1)
        where the body failed."""
        if (self.coupling is None) != (body is None):
            raise ValueError("a body is passed exactly when the stepper was built with a coupling")
        if self.samples > 1 and (int(skip) + int(n)) // self.every > self.samples:
            raise ValueError(f"{n} steps after {skip} hold more than the {self.samples} samples of a call")
        if yc.dtype != self.dtype or yd.dtype != self.dtype:
            raise FusionError(f"the fused step was compiled for {self.dtype}, the state is {yc.dtype}")
        batch = yc.shape[-1]
        if self._results is None:
            self._results = [self._outputs(batch), self._outputs(batch)]
        # write into the buffer the input does not live in
        side = 1 if yc.data_ptr() == self._results[0][0].data_ptr() else 0
        state, (yc_out, yd_out), events, samples, finite, pointers, failed = self._results[side]
        torch.cat([yc.reshape(-1), yd.reshape(-1)], out=state)
        args = [state.data_ptr(), *pointers[:1], *self._pointers, *pointers[1:]]
        threads = self.threads
        if body is not None:
            if int(n) % self.coupling.control_steps:
                raise ValueError(f"{n} steps are not whole control steps of {self.coupling.control_steps}")
            args += [body.observe, body.act, body.context, failed.data_ptr()]
            # the physics between the neural steps is the work: every thread gets plenty
            threads = min(batch, threads or body.threads or torch.get_num_threads())
        else:
            threads = torch.get_num_threads() if threads is None else threads
            # a thread is started per call: only where it gets enough work to pay for its start
            threads = max(1, min(threads, batch * int(n) * self.statements // MIN_WORK_PER_THREAD))
        self.fn(batch, int(n), int(skip), float(t0), int(offset), threads, (ctypes.c_void_p * len(args))(*args))
        if body is not None:
            return yc_out, yd_out, events, samples, finite, failed
        return yc_out, yd_out, events, samples, finite


class _buffers:
    """Temporarily replace a module's tensors (in :func:`_named_tensors` order) by others."""

    def __init__(self, module: torch.nn.Module, values: Sequence[Tensor]) -> None:
        self.module, self.values = module, values

    def __enter__(self):
        self.saved = []
        for (owner, table, leaf), new in zip(_tensor_slots(self.module), self.values, strict=True):
            self.saved.append((owner, table, leaf, getattr(owner, table)[leaf]))
            getattr(owner, table)[leaf] = new

    def __exit__(self, *exc):
        for owner, table, leaf, old in self.saved:
            getattr(owner, table)[leaf] = old


def _named_tensors(module: torch.nn.Module) -> list[tuple[str, Tensor]]:
    """The tensors a step reads from the module: its buffers, then its parameters (a tensor
    registered twice is replaced under both names)."""
    return list(module.named_buffers(remove_duplicate=False)) + list(module.named_parameters(remove_duplicate=False))


def _tensor_slots(module: torch.nn.Module) -> list[tuple[torch.nn.Module, str, str]]:
    """Where each of :func:`_named_tensors` lives: its owner, its table, its name there."""
    slots = []
    for table, named in (("_buffers", module.named_buffers), ("_parameters", module.named_parameters)):
        for name, _ in named(remove_duplicate=False):
            owner, _, leaf = name.rpartition(".")
            slots.append((module.get_submodule(owner) if owner else module, table, leaf))
    return slots


def _outputs(gm: torch.fx.GraphModule) -> list:
    return list(next(n for n in gm.graph.nodes if n.op == "output").args[0])
