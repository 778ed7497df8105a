"""A run held in memory and continued call by call: the state packed once, each call one call of
the fused step.

:meth:`Simulator.run <neurobody.simulator.Simulator.run>` is a whole run: it checks and packs a
state TensorDict, logs the events, records the samples and returns a
:class:`~neurobody.recording.Run` holding the final state as a TensorDict. A short run pays that
at every call (about 1.5 ms at batch 8, where 100 steps of the paper's circuit take 0.3 ms). A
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
from collections.abc import Iterable

import torch
from tensordict import TensorDict
from torch import Tensor

from .fused import FusedStepper, FusionError
from .simulator import SimulationError, Simulator
from .stepping import Mode

__all__ = ["LiveRun"]


class LiveRun:
    """The systems of ``state`` under ``simulator``, from time ``t0``, advanced by :meth:`advance`.

    Args:
        simulator: the simulator whose circuit, step and ``dt`` it uses. With ``stepping="fused"``
            each :meth:`advance` is one call of the fused step; in the other modes, and where
            the circuit cannot be fused or a tensor of it requires a gradient, the steps run
            eagerly, one after another (with a warning naming why, where fusion was asked for);
            :attr:`stepping` says which.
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
        self._t0 = torch.tensor(float(t0), dtype=torch.float64)
        #: the steps taken since ``t0``
        self.steps = 0
        #: the flat state ``[D, B]`` (:meth:`~neurobody.circuit.Circuit.pack`'s layout); after a
        #: fused call, the fused step's buffers, valid until the next call but one: copy to keep
        self.yc, self.yd = simulator.pack(state)
        self._fused = simulator.requested is Mode.FUSED and simulator.stepping is Mode.FUSED
        self._stepper: FusedStepper | None = None

    @property
    def t0(self) -> float:
        """The time the live run started from."""
        return float(self._t0)

    @property
    def t(self) -> float:
        """The time of the current state."""
        return self.t0 + self.steps * self.simulator.dt

    @property
    def stepping(self) -> str:
        """``"fused"`` while :meth:`advance` calls the fused step, else ``"eager"``."""
        return "fused" if self._fused else "eager"

    @property
    def state(self) -> TensorDict:
        """The current state as a TensorDict (a copy)."""
        return self.circuit.to_tensordict(self.yc, self.yd)

    @state.setter
    def state(self, state: TensorDict) -> None:
        # checked and packed as a run's start is (the time goes on)
        self.yc, self.yd = self.simulator.pack(state)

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
            n_steps = torch.tensor(n, dtype=torch.int64)
            yc, yd, _, values, finite = stepper(self.yc, self.yd, self._t0, n_steps, 0, None, self.steps)
        else:
            yc, yd = self.yc, self.yd
            for i in range(n):
                yc, yd, _ = self.simulator.step(yc, yd, self.t0 + (self.steps + i) * self.simulator.dt)
            values = tuple(self.circuit.read(self.keys, yc, yd).values())
            finite = torch.isfinite(yc).all() & torch.isfinite(yd).all()
        if strict and not bool(finite):
            where = self.circuit.locate_nonfinite(yc, yd)
            key, elems = where if where is not None else ("?", [])
            raise SimulationError(
                f"non-finite value in state {key} for batch element(s) {elems} between t={self.t:g} and"
                f" t={self.t + n * self.simulator.dt:g}; the live run keeps its state at t={self.t:g}"
            )
        self.yc, self.yd, self.steps = yc, yd, self.steps + n
        return {name: v.clone() for name, v in zip(self._names, values, strict=True)}

    def _fused_stepper(self) -> FusedStepper | None:
        """The fused step of any number of steps that reads :attr:`keys` at its end and logs no
        events, built at the first call and again where the circuit's tensors no longer fit it;
        ``None``: stepping eagerly. A tensor of the circuit replaced since the last call is read
        from its new address."""
        if not self._fused:
            return None
        if self._stepper is None or not self._stepper.bind(self.yc, self.yd):
            try:
                grads = self.circuit.requiring_grad()
                if grads:
                    raise FusionError(f"{', '.join(grads)} require(s) a gradient, which only eager stepping gives")
                self._stepper = FusedStepper(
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
                warnings.warn(f"{error}; the live run steps eagerly instead", stacklevel=3)
                self._fused = False
                return None
        return self._stepper
