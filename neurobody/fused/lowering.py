"""Lowering a traced aten graph to scalar code: every tensor becomes an object array of its
elements (:class:`~neurobody.fused.scalar.Sym` or Python numbers), and each operation is a rule of
:data:`RULES` (elementwise operations are :data:`~neurobody.fused.scalar.ELEMENTWISE`'s). An
operation without a rule raises :class:`~neurobody.fused.scalar.FusionError` naming it and, where
the trace kept it, its block."""

from __future__ import annotations

import operator
from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from .scalar import ELEMENTWISE, Emitter, FusionError, Sym, cast, dtype_of

__all__ = ["RULES", "Lowering", "as_array", "constant_array"]

aten = torch.ops.aten

#: op -> rule(lowering, node, args, kwargs) -> the result's array
RULES: dict = {}


def rule(*ops) -> Callable:
    """Register the decorated function as the rule of ``ops``."""

    def register(fn: Callable) -> Callable:
        for op in ops:
            RULES[op] = fn
        return fn

    return register


def as_array(x) -> np.ndarray:
    return x if isinstance(x, np.ndarray) else np.asarray(x, dtype=object)


def constant_array(t: Tensor) -> np.ndarray:
    """A tensor's values as an object array of Python numbers."""
    return np.asarray(t.detach().cpu().tolist(), dtype=object).reshape(tuple(t.shape))


class Lowering:
    """Runs an aten graph on object arrays of scalars, emitting the operations into ``em``."""

    def __init__(self, gm: torch.fx.GraphModule, em: Emitter) -> None:
        self.gm, self.em = gm, em

    def run(self, inputs: Sequence) -> list:
        env: dict = {}
        placeholders = iter(inputs)
        outputs = None
        for node in self.gm.graph.nodes:
            if node.op == "placeholder":
                env[node] = next(placeholders)
            elif node.op == "get_attr":
                env[node] = constant_array(getattr(self.gm, node.target))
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

    def call(self, node, args, kwargs):
        op = node.target
        if op in ELEMENTWISE:
            return self.elementwise(op, node, args, kwargs)
        if op not in RULES:
            raise FusionError(f"the fused step does not support the operation {op} (node {node.name})")
        return RULES[op](self, node, args, kwargs)

    def elementwise(self, op, node, args, kwargs) -> np.ndarray:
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
            return x if x.dtype == dtype else self.em.var(dtype, cast(x, dtype), (x,))
        return torch.tensor(x, dtype=dtype_of(x)).to(dtype).item()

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

    def fold(self, a: np.ndarray, dims, keepdim: bool, combine, dtype: torch.dtype, finish=None) -> np.ndarray:
        """Reduce ``a`` over ``dims`` (all when empty) by ``combine`` (an elementwise op) from the
        first element, then ``finish(total, count)`` where given."""

        def reduce(xs):
            s = self.convert(xs[0], dtype)
            for x in xs[1:]:
                s = self.em.elem(combine, (s, x), dtype)
            return finish(s, len(xs)) if finish is not None else s

        return _reduce(a, dims, keepdim, reduce)


def _shape(node) -> tuple[int, ...]:
    return tuple(node.meta["val"].shape)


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


def _constant_index(index, node) -> np.ndarray:
    """An index array whose entries are all known (indexing by a state value is not lowered)."""
    flat = as_array(index).reshape(-1)
    if any(isinstance(i, Sym) for i in flat):
        raise FusionError(f"the fused step cannot index by a value computed in the step (node {node.name})")
    return np.asarray(flat.tolist(), dtype=np.int64).reshape(as_array(index).shape)


def _option(args, kwargs, position: int, name: str, default):
    """An operation's argument given by position or by name."""
    return args[position] if len(args) > position else kwargs.get(name, default)


# -- shapes and copies --------------------------------------------------------------------------


@rule(operator.getitem)
def _getitem(lw, node, args, kwargs):
    return args[0][args[1]]


@rule(aten._to_copy.default, aten.to.dtype, aten.to.dtype_layout)
def _to(lw, node, args, kwargs):
    a = as_array(args[0])
    dtype = node.meta["val"].dtype
    return np.array([lw.convert(x, dtype) for x in a.reshape(-1)] or [], dtype=object).reshape(a.shape)


@rule(
    aten.view.default,
    aten._unsafe_view.default,
    aten.reshape.default,
    aten.squeeze.dim,
    aten.squeeze.default,
    aten.squeeze.dims,
    aten.unsqueeze.default,
    aten.view_as.default,
)
def _reshape(lw, node, args, kwargs):
    return as_array(args[0]).reshape(_shape(node))


@rule(aten.clone.default, aten.alias.default, aten.lift_fresh_copy.default, aten.detach.default)
def _same(lw, node, args, kwargs):
    return as_array(args[0])


@rule(aten.t.default)
def _t(lw, node, args, kwargs):
    return as_array(args[0]).T


@rule(aten.transpose.int)
def _transpose(lw, node, args, kwargs):
    return np.swapaxes(as_array(args[0]), args[1], args[2])


@rule(aten.permute.default)
def _permute(lw, node, args, kwargs):
    return np.transpose(as_array(args[0]), [d % len(args[1]) for d in args[1]])


@rule(aten.expand.default)
def _expand(lw, node, args, kwargs):
    return np.broadcast_to(as_array(args[0]), _shape(node))


@rule(aten.split_with_sizes.default, aten.split.Tensor)
def _split(lw, node, args, kwargs):
    a, sizes = as_array(args[0]), args[1]
    dim = _option(args, kwargs, 2, "dim", 0) % a.ndim
    if isinstance(sizes, int):
        sizes = [min(sizes, a.shape[dim] - s) for s in range(0, a.shape[dim], sizes)]
    return np.split(a, np.cumsum(sizes)[:-1], axis=dim)


@rule(aten.unbind.int)
def _unbind(lw, node, args, kwargs):
    a = as_array(args[0])
    dim = _option(args, kwargs, 1, "dim", 0) % a.ndim
    return [np.take(a, i, axis=dim) for i in range(a.shape[dim])]


@rule(aten.stack.default)
def _stack(lw, node, args, kwargs):
    dim = _option(args, kwargs, 1, "dim", 0)
    return np.stack([as_array(x) for x in args[0]], axis=dim % len(_shape(node)))


@rule(aten.cat.default)
def _cat(lw, node, args, kwargs):
    dim = _option(args, kwargs, 1, "dim", 0)
    parts = [as_array(x) for x in args[0] if as_array(x).size or as_array(x).ndim > 1]
    return np.concatenate(parts, axis=dim % len(_shape(node))).reshape(_shape(node))


@rule(aten.slice.Tensor)
def _slice(lw, node, args, kwargs):
    a = as_array(args[0])
    dim, start, end, step = (list(args[1:]) + [0, None, None, 1][len(args) - 1 :])[:4]
    index = [slice(None)] * a.ndim
    index[dim % a.ndim] = slice(start, end, step)
    return a[tuple(index)]


@rule(aten.select.int)
def _select(lw, node, args, kwargs):
    a = as_array(args[0])
    return np.take(a, args[2], axis=args[1] % a.ndim)


@rule(aten.flip.default)
def _flip(lw, node, args, kwargs):
    return np.flip(as_array(args[0]), axis=tuple(args[1]))


# -- indexing by constants ----------------------------------------------------------------------


@rule(aten.index.Tensor)
def _index(lw, node, args, kwargs):
    index = tuple(slice(None) if i is None else _constant_index(i, node) for i in args[1])
    return as_array(args[0])[index].reshape(_shape(node))


@rule(aten.index_select.default)
def _index_select(lw, node, args, kwargs):
    return np.take(as_array(args[0]), _constant_index(args[2], node), axis=args[1]).reshape(_shape(node))


@rule(aten.gather.default)
def _gather(lw, node, args, kwargs):
    a = as_array(args[0])
    return np.take_along_axis(a, _constant_index(args[2], node), axis=args[1] % a.ndim)


# -- elementwise beyond ELEMENTWISE -------------------------------------------------------------


@rule(aten.clamp.default, aten.clamp.Tensor)
def _clamp(lw, node, args, kwargs):
    x = args[0]
    lo, hi = _option(args, kwargs, 1, "min", None), _option(args, kwargs, 2, "max", None)
    if lo is not None:
        x = lw.elementwise(aten.clamp_min.default, node, (x, lo), {})
    if hi is not None:
        x = lw.elementwise(aten.clamp_max.default, node, (x, hi), {})
    return x


@rule(aten.softplus.default)
def _softplus(lw, node, args, kwargs):
    """torch's softplus: ``x`` where ``beta x > threshold``, else ``log1p(exp(beta x)) / beta``."""
    x = as_array(args[0])
    beta, threshold = _option(args, kwargs, 1, "beta", 1), _option(args, kwargs, 2, "threshold", 20)
    dtype, em = node.meta["val"].dtype, lw.em
    out = np.empty(x.size, dtype=object)
    for i, v in enumerate(x.reshape(-1)):
        bx = em.elem(aten.mul.Tensor, (v, beta), dtype)
        soft = em.elem(aten.log1p.default, (em.elem(aten.exp.default, (bx,), dtype),), dtype)
        soft = em.elem(aten.div.Tensor, (soft, beta), dtype)
        out[i] = em.elem(aten.where.self, (em.elem(aten.gt.Scalar, (bx, threshold), torch.bool), v, soft), dtype)
    return out.reshape(x.shape)


# -- reductions ---------------------------------------------------------------------------------


@rule(aten.sum.dim_IntList, aten.sum.default, aten.mean.dim, aten.mean.default)
def _sum(lw, node, args, kwargs):
    dtype = node.meta["val"].dtype
    mean = node.target in (aten.mean.dim, aten.mean.default)

    def finish(total, count):
        return lw.em.elem(aten.div.Tensor, (total, float(count)), dtype) if mean else total

    dims, keepdim = _option(args, kwargs, 1, "dim", None), _option(args, kwargs, 2, "keepdim", False)
    return lw.fold(as_array(args[0]), dims, keepdim, aten.add.Tensor, dtype, finish).reshape(_shape(node))


_COMBINE = {
    aten.amax.default: aten.maximum.default,
    aten.amin.default: aten.minimum.default,
    aten.any.dim: aten.logical_or.default,
    aten.any.default: aten.logical_or.default,
    aten.all.dim: aten.logical_and.default,
    aten.all.default: aten.logical_and.default,
}


@rule(*_COMBINE)
def _extremum(lw, node, args, kwargs):
    dims = _option(args, kwargs, 1, "dim", None)
    dims = [dims] if isinstance(dims, int) else dims
    keepdim = _option(args, kwargs, 2, "keepdim", False)
    dtype = node.meta["val"].dtype
    return lw.fold(as_array(args[0]), dims, keepdim, _COMBINE[node.target], dtype).reshape(_shape(node))


@rule(aten.linalg_vector_norm.default)
def _norm(lw, node, args, kwargs):
    order = _option(args, kwargs, 1, "ord", 2)
    if order != 2:
        raise FusionError(f"linalg_vector_norm of order {order} is not supported by the fused step")
    dtype = node.meta["val"].dtype
    a = as_array(args[0])
    squares = lw.elementwise(aten.mul.Tensor, node, (a, a), {})
    dims, keepdim = _option(args, kwargs, 2, "dim", None), _option(args, kwargs, 3, "keepdim", False)

    def root(total, count):
        return lw.em.elem(aten.sqrt.default, (total,), dtype)

    return lw.fold(squares, dims, keepdim, aten.add.Tensor, dtype, root).reshape(_shape(node))


@rule(aten.cumsum.default)
def _cumsum(lw, node, args, kwargs):
    a = as_array(args[0])
    dim, dtype = args[1] % a.ndim, node.meta["val"].dtype
    out = np.moveaxis(a, dim, -1).copy()
    for i in np.ndindex(*out.shape[:-1]):
        for j in range(out.shape[-1]):
            x = lw.convert(out[i + (j,)], dtype)
            out[i + (j,)] = x if j == 0 else lw.em.elem(aten.add.Tensor, (out[i + (j - 1,)], x), dtype)
    return np.moveaxis(out, -1, dim)


# -- products -----------------------------------------------------------------------------------


@rule(aten.bmm.default, aten.mm.default, aten.mv.default, aten.dot.default)
def _product(lw, node, args, kwargs):
    a, b = as_array(args[0]), as_array(args[1])
    a = a if a.ndim > 1 else a[None, :]
    b = b if b.ndim > 1 else b[:, None]
    return lw.matmul(a, b, node.meta["val"].dtype).reshape(_shape(node))


@rule(aten.addmm.default)
def _addmm(lw, node, args, kwargs):
    bias, a, b = (as_array(x) for x in args[:3])
    beta, alpha = kwargs.get("beta", 1), kwargs.get("alpha", 1)
    if beta != 1 or alpha != 1:
        raise FusionError(f"addmm with beta={beta}, alpha={alpha} is not supported by the fused step")
    product = lw.matmul(a, b, node.meta["val"].dtype)
    return lw.elementwise(aten.add.Tensor, node, (np.broadcast_to(bias, product.shape), product), {})


# -- constants made in the step -----------------------------------------------------------------


@rule(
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
)
def _creation(lw, node, args, kwargs):
    # run for real, arrays given as zeros of their shape and dtype: only the shape matters
    real = [
        torch.zeros(a.shape, dtype=node.args[i].meta["val"].dtype) if isinstance(a, np.ndarray) else a
        for i, a in enumerate(args)
    ]
    return constant_array(node.target(*real, **kwargs))
