"""Run a circuit for a duration: fixed-step integration, discrete updates, events, recording.

The hot path is a *chunk*: many steps advanced by one call of a pure tensor function
(:meth:`Simulator.advance`), so Python overhead is paid per chunk, not per step, and the chunk can
be compiled with ``torch.compile`` (``compile=True``). Between chunks the simulator takes the
samples that are due, collects events, checks that the state is finite, updates the progress bar,
and every ``checkpoint_seconds`` saves the state and events of a streamed run.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable
from pathlib import Path

import torch
from tensordict import TensorDict
from torch import Tensor
from tqdm.auto import tqdm

from .block import Event
from .body import BODY_INPUT, ExternalBody, HeldBody
from .circuit import Circuit, PortRef
from .integrators import get_integrator
from .recording import Recorder, Run, largest_divisor_at_most, n_samples

__all__ = ["Simulator", "SimulationError"]


class SimulationError(RuntimeError):
    """A run stopped: the message names the block and state key and the batch elements; the run
    folder (``path``) keeps everything recorded until then and the last finite state."""

    def __init__(self, message: str, run: Run | None = None) -> None:
        super().__init__(message)
        self.run = run


class Simulator:
    """Integrates a :class:`~neurobody.circuit.Circuit` with a fixed step.

    Args:
        circuit: the circuit to run.
        dt: the step (s); recipes use 0.01, the paper 0.001.
        method: ``"rk4"`` (classical Runge-Kutta) or ``"euler"``.
        record: keys ``"block.port"`` (state or output ports) to sample.
        every: sample every ``every`` steps (the initial state is sample 0).
        chunk: at most this many steps per call of the stepping function; the chunk used is the
            largest divisor of ``every`` not above it, so samples fall on chunk ends.
        compile: compile the chunk with ``torch.compile`` (worth it for long runs; the first
            call takes a while). ``"cpp_wrapper"`` also turns on inductor's C++ wrapper.
        progress: show a progress bar.
        checkpoint_seconds: how often a streamed run saves its state and events.
        body: an :class:`~neurobody.body.ExternalBody` to co-simulate (explicit scheme): before
            each control step its outputs are written into the circuit's
            :class:`~neurobody.body.HeldBody` block ``body_block`` and held while the circuit
            takes ``control_steps`` steps of ``dt``; then the body advances over the control
            step under the command the held body reads. ``every`` must be a multiple of
            ``control_steps``. The body's own state is not part of a saved run.
        body_block: the circuit's held-body block.
        control_steps: neural steps per control step (with ``body``).
    """

    def __init__(
        self,
        circuit: Circuit,
        dt: float,
        method: str = "rk4",
        record: Iterable[str] = (),
        every: int = 1,
        chunk: int = 50,
        compile: bool | str = False,
        progress: bool = True,
        checkpoint_seconds: float = 60.0,
        body: ExternalBody | None = None,
        body_block: str = "body",
        control_steps: int | None = None,
    ) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0, got {dt}")
        if int(every) < 1 or int(chunk) < 1:
            raise ValueError(f"every and chunk must be >= 1, got every={every}, chunk={chunk}")
        self.circuit = circuit
        self.dt = float(dt)
        self.method = method
        self._integrator = get_integrator(method)
        resolved = [circuit.resolve(k) for k in record]
        self.record_keys: list[PortRef] = [r for r, _ in resolved]
        self._shapes = {(r.block, r.port): s for r, s in resolved}
        self.every = int(every)
        self.chunk = largest_divisor_at_most(self.every, int(chunk))
        self.progress = progress
        self.checkpoint_seconds = float(checkpoint_seconds)
        self.compile = compile
        self._compiled = None
        self.body = body
        self._command = PortRef(body_block, BODY_INPUT)
        if body is not None:
            if not isinstance(circuit.blocks[body_block] if body_block in circuit.blocks else None, HeldBody):
                raise ValueError(f"co-simulation needs a HeldBody block named {body_block!r} in the circuit")
            if control_steps is None or int(control_steps) < 1 or self.every % int(control_steps):
                raise ValueError(
                    f"control_steps must be >= 1 and divide every={self.every}, got control_steps={control_steps}"
                )
            self.chunk = int(control_steps)

    # -- the pure stepping functions ------------------------------------------------------------
    def step(self, yc: Tensor, yd: Tensor, t: Tensor | float) -> tuple[Tensor, Tensor, dict[str, Event]]:
        """One step from ``t``: integrate the continuous state with the discrete state held, then
        run the discrete updates. Pure; returns the new flat state and the step's events."""
        yc1 = self._integrator(lambda _t, y: self.circuit.derivative(y, yd), t, yc, self.dt)
        return self.circuit.update(yc, yd, yc1, yd, torch.as_tensor(t, dtype=torch.float64), self.dt)

    def step_state(self, state: TensorDict, t: float) -> tuple[TensorDict, dict[str, Event]]:
        """One step on a state TensorDict (convenient, not fast)."""
        yc, yd = self.circuit.pack(state)
        yc, yd, events = self.step(yc, yd, torch.tensor(t, dtype=torch.float64))
        return self.circuit.to_tensordict(yc, yd), events

    def advance(
        self, yc: Tensor, yd: Tensor, t0: Tensor, n: int
    ) -> tuple[Tensor, Tensor, dict[str, tuple[Tensor, Tensor, Tensor]], Tensor]:
        """``n`` steps from ``t0``: the new state, the events stacked ``[n, B, ...]`` and whether
        the state stayed finite."""
        stacked: dict[str, list[Event]] = {}
        for i in range(n):
            yc, yd, events = self.step(yc, yd, t0 + i * self.dt)
            for name, e in events.items():
                stacked.setdefault(name, []).append(e)
        events_out = {
            name: (
                torch.stack([e.mask for e in es]),
                torch.stack([e.time for e in es]),
                torch.stack([e.values for e in es]),
            )
            for name, es in stacked.items()
        }
        finite = torch.isfinite(yc).all() & torch.isfinite(yd).all()
        return yc, yd, events_out, finite

    def _advance_fn(self, n: int):
        if not self.compile or n != self.chunk:
            return self.advance
        if self._compiled is None:
            options = {"cpp_wrapper": True} if self.compile == "cpp_wrapper" else None
            self._compiled = torch.compile(self.advance, dynamic=False, options=options)
        return self._compiled

    # -- running ---------------------------------------------------------------------------------
    def run(
        self,
        state: TensorDict,
        duration: float,
        t0: float = 0.0,
        out_dir: str | Path | None = None,
        progress: bool | None = None,
        meta: dict | None = None,
    ) -> Run:
        """Run every system of ``state`` for ``duration`` seconds from time ``t0``.

        With ``out_dir`` the samples stream to memory-mapped files there, events and state are
        saved every ``checkpoint_seconds`` and at the end; :meth:`Run.load` reads the folder
        back, and ``run(loaded.state, more, t0=loaded.t, out_dir=new)`` resumes it.

        Raises:
            SimulationError: a NaN or Inf appeared; the message names the block, state key and
                batch elements, and what was recorded until then is kept (``error.run``).
        """
        if not (duration >= 0 and math.isfinite(duration)):
            raise ValueError(f"duration must be >= 0, got {duration}")
        steps = int(round(duration / self.dt))
        batch = int(state.batch_size[0])
        yc, yd = self.circuit.pack(state)
        self.circuit.to(dtype=yc.dtype, device=yc.device)
        self.circuit.check_batch(batch)
        self.circuit.check_shapes(yc, yd)
        widths = self._event_widths(yc, yd, t0)
        info = {
            "dt": self.dt,
            "method": self.method,
            "every": self.every,
            "chunk": self.chunk,
            "compile": str(self.compile),
            "t0": t0,
            "duration": duration,
            "dtype": str(yc.dtype),
            "record": [str(k) for k in self.record_keys],
            "circuit": self.circuit.describe(),
            "torch": torch.__version__,
            "scheme": self._scheme(),
        } | (meta or {})
        recorder = Recorder(out_dir, batch, n_samples(steps, self.every), self._shapes, widths, yc.dtype, info)
        recorder.sample(t0, self._read(yc, yd))
        done, last_save = 0, time.monotonic()
        bar = tqdm(total=steps, unit="step", disable=not (self.progress if progress is None else progress))
        complete = False
        try:
            while done < steps:
                n = min(self.chunk, steps - done)
                due = (done + n) % self.every == 0
                t_start = t0 + done * self.dt
                if self.body is not None:
                    yc, yd = self.circuit.assign(yc, yd, self._command.block, self.body.observe())
                yc_new, yd_new, events, finite = self._advance_fn(n)(
                    yc, yd, torch.tensor(t_start, dtype=torch.float64), n
                )
                if not bool(finite):
                    self._fail(recorder, yc, yd, yc_new, yd_new, t_start, done)
                if self.body is not None:
                    # a body that fails here leaves the last state at t_start, where the records end
                    self.body.advance(self.circuit.input_value(self._command, yc_new, yd_new), n * self.dt)
                yc, yd = yc_new, yd_new
                done += n
                for name, (mask, t, v) in events.items():
                    step_idx, b_idx = mask.nonzero(as_tuple=True)
                    if step_idx.numel():
                        recorder.events(name, b_idx, t[step_idx, b_idx], v[step_idx, b_idx])
                if due:
                    # read eagerly: samples are rare, and one compiled graph per chunk is enough
                    recorder.sample(t0 + done * self.dt, self._read(yc, yd))
                bar.update(n)
                if recorder.path is not None and time.monotonic() - last_save > self.checkpoint_seconds:
                    recorder.flush(self.circuit.to_tensordict(yc, yd), t0 + done * self.dt, done, False)
                    last_save = time.monotonic()
            complete = True
        finally:
            bar.close()
            if not complete and recorder.path is not None:
                # an interruption or error: keep what was recorded and the last finite state
                recorder.flush(self.circuit.to_tensordict(yc, yd), t0 + done * self.dt, done, False)
        return recorder.result(self.circuit.to_tensordict(yc, yd), t0 + done * self.dt, done, True)

    def _scheme(self) -> str:
        if self.body is None:
            return f"native: one {self.method} state for circuit and body, dt={self.dt:g}"
        physics = getattr(self.body, "physics_dt", None)
        return (
            f"explicit co-simulation: control step {self.chunk * self.dt:g} s = {self.chunk} {self.method} neural steps"
            f" of {self.dt:g} s with the body's outputs held, then the body advances (physics step {physics} s)"
        )

    def _read(self, yc: Tensor, yd: Tensor) -> dict[tuple[str, str], Tensor]:
        return {(k.block, k.port): v for k, v in self.circuit.read(self.record_keys, yc, yd).items()}

    def _event_widths(self, yc: Tensor, yd: Tensor, t0: float) -> dict[str, int]:
        """The events the circuit emits and their widths, from one probe step."""
        _, _, events = self.step(yc, yd, torch.tensor(t0, dtype=torch.float64))
        return {name: int(e.values.shape[-1]) for name, e in events.items()}

    def _fail(self, recorder: Recorder, yc, yd, yc_bad, yd_bad, t_start: float, done: int) -> None:
        where = self.circuit.locate_nonfinite(yc_bad, yd_bad)
        key, elems = where if where is not None else ("?", [])
        t_end = t_start + self.chunk * self.dt
        run = recorder.result(self.circuit.to_tensordict(yc, yd), t_start, done, False)
        saved = (
            f"; recorded data and the last finite state (t={t_start:g}) are in {recorder.path}" if recorder.path else ""
        )
        raise SimulationError(
            f"non-finite value in state {key} for batch element(s) {elems}"
            f" between t={t_start:g} and t={t_end:g}{saved}",
            run,
        )
