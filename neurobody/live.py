"""A run held in memory and continued call by call: the state packed once, each call one call of
the fused step.

:meth:`Simulator.run <neurobody.simulator.Simulator.run>` is a whole run: it checks and packs a
state TensorDict, logs the events, records the samples and returns a
:class:`~neurobody.recording.Run` holding the final state as a TensorDict. A short run pays that
at every call (about 2 ms at batch 8, where 100 steps of the paper's circuit take 0.3 ms). A
:class:`LiveRun` pays the checks and the packing once; each :meth:`LiveRun.advance` is then one
call of the fused step (:mod:`neurobody.fused`), which also reads the ports asked for at its end.
What it leaves out is what makes a run a record: no samples, no event log, no folder. The events
still happen (a block's discrete update is the same); only their log is not kept.

Stepped from the same state and time, a live run reaches bit for bit the state that one
:meth:`~neurobody.simulator.Simulator.run` over the same steps reaches, however its steps are split
into calls: the fused step's times are ``t0 + (steps so far + i) * dt``, as a run's.
"""

from __future__ import annotations

import math
import warnings
import weakref
from collections.abc import Iterable

from tensordict import TensorDict
from torch import Tensor

from .fused import FusedStepper, FusionError
from .simulator import SimulationError, Simulator
from .stepping import Mode

__all__ = ["LiveRun"]

#: the fused steps built for each simulator, by the ports they read: another live run of the
#: simulator (a copy) calls a twin of one, instead of tracing and compiling the step again (seconds)
_BUILT: weakref.WeakKeyDictionary[Simulator, dict[tuple[str, ...], FusedStepper]] = weakref.WeakKeyDictionary()


class LiveRun:
    """The systems of ``state`` under ``simulator``, from time ``t0``, advanced by :meth:`advance`.

    Args:
        simulator: the simulator whose circuit, step, ``dt`` and mode it uses. With
            ``stepping="fused"`` each :meth:`advance` is one call of the fused step; in the
            other modes, and where the live run's fused step cannot be built (a tensor of the
            circuit requires a gradient, or an operation the fusion does not take), the steps
            go in the simulator's chunks, as its runs step them (with its fallbacks and their
            warnings); :attr:`stepping` says which.
        state: the state TensorDict to start from (checked as :meth:`Simulator.run` checks it).
        t0: the time of ``state``.
        read: ``"block.port"`` keys (state or output ports) that :meth:`advance` returns.

    Raises:
        ValueError: the simulator co-simulates an external body (a live run steps the circuit
            alone: use :meth:`Simulator.run`), a bad time, or a bad state.
        KeyError: a key of ``read`` is not a state or output port of the circuit.
    """

    def __init__(self, simulator: Simulator, state: TensorDict, t0: float = 0.0, read: Iterable[str] = ()) -> None:
        if simulator.body is not None:
            raise ValueError(
                f"a live run steps the circuit alone, and this simulator co-simulates {type(simulator.body).__name__}:"
                " use Simulator.run"
            )
        if not math.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0}")
        self.simulator, self.circuit = simulator, simulator.circuit
        self.keys = [self.circuit.resolve(k)[0] for k in read]
        self._names = [str(k) for k in self.keys]
        self._t0 = float(t0)
        #: the steps taken since ``t0``
        self.steps = 0
        #: the flat state ``[D, B]`` (:meth:`~neurobody.circuit.Circuit.pack`'s layout); after a
        #: fused call, the fused step's buffers, valid until the next call but one: copy to keep
        self.yc, self.yd = simulator.pack(state)
        #: whether the state the last :meth:`advance` reached is finite everywhere
        self.finite = True
        self._fused = simulator.requested is Mode.FUSED and simulator.stepping is Mode.FUSED
        self._stepper: FusedStepper | None = None

    @property
    def t0(self) -> float:
        """The time the live run started from."""
        return self._t0

    @property
    def t(self) -> float:
        """The time of the current state."""
        return self.t0 + self.steps * self.simulator.dt

    @property
    def stepping(self) -> str:
        """``"fused"`` while :meth:`advance` calls the live run's fused step, else the mode the
        simulator's chunks step in (:attr:`Simulator.stepping`)."""
        return "fused" if self._fused else str(self.simulator.stepping)

    @property
    def state(self) -> TensorDict:
        """The current state as a TensorDict (a copy)."""
        return self.circuit.to_tensordict(self.yc, self.yd)

    @state.setter
    def state(self, state: TensorDict) -> None:
        # checked and packed as a run's start is (the time goes on)
        self.yc, self.yd = self.simulator.pack(state)

    def copy(self) -> LiveRun:
        """A live run from this one's state (a copy), start time and steps, reading the same
        ports: a branch that goes on by itself (as the displaced copy of a Lyapunov exponent)."""
        other = LiveRun(self.simulator, self.state, self.t0, self._names)
        other.steps = self.steps
        return other

    def advance(self, steps: int, strict: bool = True) -> dict[str, Tensor]:
        """Take ``steps`` steps; returns the ports of ``read`` at the end, ``{"block.port": [B,
        *shape]}`` (copies).

        Raises:
            SimulationError: (``strict``) a state stopped being finite; the live run keeps the
                state it had before the call. ``strict=False`` steps on, non-finite systems too
                (as an environment does, which ends their episodes).
            ValueError: ``steps`` is negative.
        """
        n = int(steps)
        if n < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        stepper = self._fused_stepper() if n else None
        if stepper is not None:
            # the run's start and its steps so far: the times do not depend on how it is split
            yc, yd, _, values, finite = stepper(self.yc, self.yd, self.t0, n, 0, None, self.steps)
        else:
            yc, yd, finite = self._in_chunks(n, strict)
            values = tuple(self.circuit.read(self.keys, yc, yd).values())
        if strict and not bool(finite):
            where = self.circuit.locate_nonfinite(yc, yd)
            key, elems = where if where is not None else ("?", [])
            raise SimulationError(
                f"non-finite value in state {key} for batch element(s) {elems} between t={self.t:g} and"
                f" t={self.t + n * self.simulator.dt:g}; the live run keeps its state at t={self.t:g}"
            )
        self.yc, self.yd, self.steps, self.finite = yc, yd, self.steps + n, bool(finite)
        return {name: v.clone() for name, v in zip(self._names, values, strict=True)}

    def _in_chunks(self, n: int, strict: bool) -> tuple[Tensor, Tensor, bool]:
        """``n`` steps in the simulator's chunks, counted from ``t0`` as a run's are (their event
        rows dropped): the state and whether it stayed finite (``strict``: stopping at the first
        chunk where it did not)."""
        strategy, every = self.simulator.strategy, self.simulator.every
        yc, yd, finite, done = self.yc, self.yd, True, 0
        while done < n and (finite or not strict):
            k, at = min(strategy.chunk, n - done), self.steps + done
            yc, yd, _, _, ok = strategy.advance_chunk(yc, yd, self.t0, at, k, at % every)
            finite, done = finite and bool(ok), done + k
        return yc, yd, finite

    def _fused_stepper(self) -> FusedStepper | None:
        """The fused step of any number of steps that reads :attr:`keys` at its end and logs no
        events, built at the first call and again where the circuit's tensors no longer fit it;
        ``None``: stepping in the simulator's chunks. A tensor of the circuit replaced since the
        last call is read from its new address."""
        if not self._fused:
            return None
        if self._stepper is None or not self._stepper.bind(self.yc, self.yd):
            if self.circuit.requiring_grad():
                # the simulator's chunks step it eagerly, with its warning naming the tensors
                self._fused = False
                return None
            built = _BUILT.setdefault(self.simulator, {})
            key = tuple(self._names)
            if key not in built or not built[key].fits(self.yc, self.yd):
                try:
                    built[key] = FusedStepper(
                        self.simulator.step,
                        lambda yc, yd: list(self.circuit.read(self.keys, yc, yd).values()),
                        self.circuit,
                        self.yc,
                        self.yd,
                        [],
                        1,
                        self.simulator.dt,
                        threads=self.simulator.strategy.threads,
                    )
                except FusionError as error:
                    warnings.warn(f"{error}; the live run steps in its simulator's chunks instead", stacklevel=3)
                    self._fused = False
                    return None
            self._stepper = built[key].twin()
            self._stepper.bind(self.yc, self.yd)
        return self._stepper
