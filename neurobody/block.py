"""The block contract: a stateless ``nn.Module`` with declared ports and pure dynamics.

A block owns parameters only. Its state is data held by the circuit (a TensorDict of batch size
``[B]``); the block describes it with :class:`Port` declarations and maps it to derivatives and
outputs with pure functions, so RK4 may call it several times a step without side effects.

Shapes: every port declares its shape *per batch element*, units first, e.g. ``(N,)`` for one
value per unit or ``(N, 2 * N)`` for a weight matrix; the tensors it carries are ``[B, *shape]``.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import torch
from torch import Tensor, nn

TensorMap = Mapping[str, Tensor]

__all__ = ["Port", "Block", "Event", "Transition", "as_parameter", "heaviside"]


@dataclass(frozen=True)
class Port:
    """A named port of a block.

    Attributes:
        name: the port's name, unique among the block's ports of its kind.
        shape: the shape per batch element, units first (``()`` is not allowed: use ``(1,)``).
        discrete: for a state port, ``True`` when it changes only in :meth:`Block.update`
            (its derivative is zero), e.g. a latched phase measurement.
        feedthrough: for an output port, ``True`` when it depends on the block's inputs at the
            same instant (an algebraic dependency); ``False`` when it is a function of the
            block's state alone. The circuit orders feedthrough outputs and rejects algebraic
            loops among them.
    """

    name: str
    shape: tuple[int, ...]
    discrete: bool = False
    feedthrough: bool = True

    def __post_init__(self) -> None:
        if not self.name.isidentifier():
            raise ValueError(f"port name {self.name!r} must be a Python identifier")
        if len(self.shape) == 0 or any(int(s) <= 0 for s in self.shape):
            raise ValueError(f"port {self.name!r}: shape {self.shape} must be non-empty and positive")


@dataclass(frozen=True)
class Event:
    """What a discrete update detected during one step, for each batch element.

    Attributes:
        mask: ``[B]`` bool, where the event happened in this step.
        time: ``[B]`` the (interpolated) time at which it happened.
        values: ``[B, K]`` the values to log with it.
    """

    mask: Tensor
    time: Tensor
    values: Tensor


class Transition(NamedTuple):
    """One step of a circuit from ``t`` to ``t + dt``, as a block's :meth:`Block.update` sees it:
    the block's state and inputs at both ends of the step (e.g. a zero crossing of an input
    between ``inputs_before`` and ``inputs_after``, located by linear interpolation in ``dt``).

    Attributes:
        before: the block's state ports at ``t``.
        after: the block's state ports at ``t + dt``, as the integrator left them.
        inputs_before: the block's inputs at ``t``.
        inputs_after: the block's inputs at ``t + dt``.
        t: the step's start time (a 0-d tensor, or ``[B]``).
        dt: the step.
    """

    before: TensorMap
    after: TensorMap
    inputs_before: TensorMap
    inputs_after: TensorMap
    t: Tensor
    dt: float


def _float64(value: float | Tensor, what: str) -> Tensor:
    """``value`` as a float64 tensor (whatever torch's default: a float32 round trip would perturb
    the paper's constants), or a ``ValueError`` naming ``what``."""
    try:
        return torch.as_tensor(value, dtype=torch.float64)
    except (TypeError, ValueError, RuntimeError):
        raise ValueError(f"{what} must be a real number or tensor, got {value!r}") from None


def heaviside(x: Tensor) -> Tensor:
    """H(x) = 1 for x > 0, else 0, in the dtype of ``x``."""
    return (x > 0).to(x.dtype)


def as_parameter(value: float | Tensor, name: str, units: int | None = None) -> Tensor:
    """Turn a parameter into a tensor that broadcasts against ``[B, units]``.

    A float gives a 0-d tensor; a tensor of shape ``[B]`` becomes ``[B, 1]`` (one value per
    batch element); ``[B, units]`` stays (one value per unit and batch element); ``[units]`` is
    not accepted because it is ambiguous with ``[B]``: pass ``[1, units]`` for per-unit values
    shared by the batch. The batch size is checked against the state when a circuit starts.

    Raises:
        ValueError: the value is not a real number or tensor, holds NaN or an infinity, or has
            another shape.
    """
    t = _float64(value, f"parameter {name!r}")
    if not bool(torch.isfinite(t).all()):
        raise ValueError(f"parameter {name!r} must be finite, got {_show(t)}")
    if t.dim() == 0:
        return t
    if t.dim() == 1:
        return t.reshape(-1, 1)
    if t.dim() == 2 and units is not None and t.shape[1] == units:
        return t
    raise ValueError(f"parameter {name!r} has shape {tuple(t.shape)}: expected a scalar, [B] or [B, {units}]")


class Block(nn.Module):
    """Base class of every neural or body block.

    Subclasses declare ``state_ports``, ``input_ports`` and ``output_ports`` (tuples of
    :class:`Port`) in ``__init__`` and implement:

    * :meth:`derivative` -- the ODE right-hand side of the continuous state ports;
    * :meth:`state_output` -- the outputs declared ``feedthrough=False`` (functions of the
      state alone), and :meth:`output` -- the feedthrough ones (functions of state and inputs);
    * :meth:`initial_state`, and where a state starts at an input's value,
      :meth:`refine_initial_state`;
    * :meth:`update` -- only for blocks with discrete updates (set ``has_update = True``).

    What a block holds is declared, never guessed from a tensor's shape:

    * a **per-system parameter** (one value per system of a batch: a sweep) is registered with
      :func:`register_parameters` (scalars, ``[B]``, ``[B, units]``) or
      :meth:`register_per_system` (any ``[B, *shape]``, e.g. a per-system matrix ``[B, n, n]``);
      inside a step it is seen as ``[B, *shape]`` (one system's row on the fused path);
    * a **shared constant** (a coupling matrix ``[n, n]``, a lookup table, an index permutation)
      is registered with :meth:`register_constant`, or with ``register_buffer`` as in any
      ``nn.Module``: it is the same for every system and never sliced;
    * an ``nn.Parameter`` is a shared constant too; one that requires a gradient is stepped
      eagerly (the compiled paths do not differentiate).

    Floating values are float64; the circuit casts them to the run's dtype, so
    ``block.to(dtype)`` and per-batch sweeps work alike.

    All of these are pure: no ``dt`` in ``derivative``, no mutation of the module or the inputs.
    """

    has_update: bool = False

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        update = cls.__dict__.get("update")
        if update is not None and len(inspect.signature(update).parameters) != 2:
            # the former update(self, before, after, inputs_before, inputs_after, t, dt) would fail
            # later, deep in a step, with a confusing count of missing arguments
            raise TypeError(
                f"{cls.__name__}.update{inspect.signature(update)} must be update(self, step: Transition):"
                " the state and inputs before and after the step are step.before, step.after,"
                " step.inputs_before, step.inputs_after, with step.t and step.dt"
            )

    def __init__(self) -> None:
        super().__init__()
        self.state_ports: tuple[Port, ...] = ()
        self.input_ports: tuple[Port, ...] = ()
        self.output_ports: tuple[Port, ...] = ()
        #: the buffers that hold one value per system (see :meth:`register_per_system`)
        self._per_system: set[str] = set()

    # -- dynamics ---------------------------------------------------------------------------
    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        """d(state)/dt for the continuous state ports (discrete ones may be omitted)."""
        return {}

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        """The output ports declared with ``feedthrough=False``."""
        return {}

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        """The output ports declared with ``feedthrough=True`` (the default)."""
        return {}

    def update(self, step: Transition) -> tuple[dict[str, Tensor], dict[str, Event]]:
        """A discrete update after a step from ``step.t`` to ``step.t + step.dt``: pure, like
        :meth:`derivative` (it returns new values, it assigns none).

        Returns the state ports it changes (new values) and the events it detected.
        """
        return {}, {}

    # -- initial state ----------------------------------------------------------------------
    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        """The paper's initial state; zeros unless a subclass says otherwise."""
        return {p.name: torch.zeros(batch, *p.shape, dtype=dtype, device=device) for p in self.state_ports}

    def refine_initial_state(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        """Set states that start at their input's initial value (filters); default: unchanged."""
        return dict(state)

    # -- helpers ----------------------------------------------------------------------------
    def ports(self, kind: str) -> dict[str, Port]:
        """The ports of one kind (``"state"``, ``"input"`` or ``"output"``) by name."""
        table = {"state": self.state_ports, "input": self.input_ports, "output": self.output_ports}
        return {p.name: p for p in table[kind]}

    def register_constant(self, name: str, value: float | Tensor) -> None:
        """Hold ``value`` as a constant shared by every system of a batch, of any shape (a
        coupling matrix ``[n, n]``, a lookup table, an index permutation): a buffer that is never
        sliced per system. A floating value is stored as float64 (the circuit casts it to the
        run's dtype); an integer or bool one keeps its dtype.

        Raises:
            ValueError: ``value`` is not a number or tensor, or holds NaN or an infinity.
        """
        try:
            t = torch.as_tensor(value)
        except (TypeError, ValueError, RuntimeError):
            raise ValueError(f"constant {name!r} must be a number or tensor, got {value!r}") from None
        if t.is_floating_point():
            # from the value itself: a list of floats made float32 first would lose digits
            t = _float64(value, f"constant {name!r}")
            if not bool(torch.isfinite(t).all()):
                raise ValueError(f"constant {name!r} must be finite, got {_show(t)}")
        self._per_system.discard(name)
        self.register_buffer(name, t.contiguous())  # the fused step reads it by address

    def register_per_system(self, name: str, value: Tensor) -> None:
        """Hold ``value`` ``[B, *shape]`` as one value per system of a batch of ``B`` (``B = 1``:
        the same for all), e.g. a per-system coupling matrix ``[B, n, n]``; the circuit checks
        ``B`` against the state's batch. Stored as float64 (a tensor that requires a gradient
        keeps it).

        Raises:
            ValueError: ``value`` has fewer than two dimensions (a ``[B]`` value is
                :func:`register_parameters`'s), or is not finite.
        """
        t = _float64(value, f"per-system value {name!r}")
        if t.dim() < 2:
            raise ValueError(
                f"per-system value {name!r} has shape {tuple(t.shape)}: expected [B, *shape] with a shape"
                " (for one number per system use register_parameters, which takes [B])"
            )
        if not bool(torch.isfinite(t).all()):
            raise ValueError(f"per-system value {name!r} must be finite, got {_show(t)}")
        self.register_buffer(name, t.contiguous())
        self._per_system.add(name)

    def parameter_batch_sizes(self) -> dict[str, int]:
        """Batch sizes of the per-system parameters (:meth:`register_per_system`,
        :func:`register_parameters`' ``[B]`` and ``[B, units]`` values)."""
        per_system = getattr(self, "_per_system", set())
        return {name: int(b.shape[0]) for name, b in self.named_buffers(recurse=False) if name in per_system}

    def extra_repr(self) -> str:
        s = ", ".join(p.name for p in self.state_ports)
        i = ", ".join(p.name for p in self.input_ports)
        o = ", ".join(p.name for p in self.output_ports)
        return f"state=({s}), inputs=({i}), outputs=({o})"


def _show(t: Tensor) -> str:
    """A parameter's value for an error message (a long tensor by its bad entries)."""
    if t.numel() <= 8:
        return str(t.tolist())
    bad = t[~(torch.isfinite(t) & (t > 0))]
    return f"a tensor of shape {tuple(t.shape)} holding {bad[:4].tolist()}"


def check_positive(**values: float | Tensor) -> None:
    """Raise ``ValueError`` naming the first value that is not strictly positive (NaN included)."""
    for name, v in values.items():
        t = _float64(v, name)
        if not bool(torch.all(t > 0)):
            shown = _show(t) if torch.is_tensor(v) else repr(v)
            raise ValueError(f"{name} must be > 0, got {shown}")


def register_parameters(block: Block, units: int | None, **values: float | Tensor) -> None:
    """Register each value as a buffer via :func:`as_parameter`: a ``[B]`` or ``[B, units]``
    value is per system (:meth:`Block.register_per_system`), a float shared."""
    for name, v in values.items():
        t = as_parameter(v, name, units)
        if t.dim() >= 2:
            block.register_per_system(name, t)
        else:
            block._per_system.discard(name)
            block.register_buffer(name, t, persistent=True)
