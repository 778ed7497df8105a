"""Run a circuit for a duration: fixed-step integration, discrete updates, events, recording.

The hot path is a *chunk*: many steps advanced by one call of a pure tensor function, so Python
overhead is paid per chunk, not per step. How a chunk is stepped is the simulator's ``stepping``
mode (:mod:`neurobody.stepping`), carried out by its :class:`~neurobody.strategies.SteppingStrategy`:
unrolled (``"eager"``, and ``"unrolled"`` compiled with ``torch.compile``), a ``while_loop`` of
single steps (``"loop"``, and ``"compiled"``), or one C++ loop over systems and steps generated from
the traced step (``"fused"``, :class:`~neurobody.fused.FusedStepper`), with the same results and
event slots. Between chunks the simulator takes the samples that are due, collects events, checks
that the state is finite, updates the progress bar, and every ``checkpoint_seconds`` saves the
state and events of a streamed run.
"""

from __future__ import annotations

import contextlib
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
from .circuit import Circuit, PortRef, batch_of
from .integrators import get_integrator
from .recording import Recorder, Run, n_samples
from .stepping import Mode, mode_of
from .strategies import SteppingStrategy
from .versioning import RunMismatchError, circuit_hash, differences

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
            largest divisor of ``every`` not above it, so samples fall on chunk ends. With
            ``stepping="fused"`` and no body, a chunk longer than ``every`` is a multiple of it
            instead (``chunk // every`` samples taken inside each call of the C++ loop, at most
            :data:`~neurobody.strategies.MAX_SAMPLES_PER_CALL`), so that the Python between calls is paid once per
            that many samples.
        stepping: the mode (:mod:`neurobody.stepping`): ``"eager"`` (the default), ``"loop"``,
            ``"unrolled"``, ``"compiled"`` or ``"fused"`` (the fast path of long runs: the step
            lowered to one C++ loop over systems and steps, :mod:`neurobody.fused`). A looped
            mode runs each chunk as a ``while_loop`` of single steps (:meth:`advance_loop`):
            compile time no longer grows with ``chunk``, so ``chunk`` can be as large as
            ``every``; events are kept in ``event_slots`` slots per system and chunk, and a chunk
            with more events is stepped again unrolled, so none is lost. A mode that cannot run
            falls back (:data:`~neurobody.stepping.FALLBACK`) with a warning naming why;
            :attr:`stepping` is the mode that runs and :attr:`fallbacks` says how it got there.
        event_slots: events of one kind a system can have in one looped chunk (a fused chunk:
            per :data:`~neurobody.strategies.FUSED_SLOT_STEPS` steps, or per sample where a call takes several).
        progress: show a progress bar.
        checkpoint_seconds: how often a streamed run saves a checkpoint (0: after every chunk).
        body: an :class:`~neurobody.body.ExternalBody` to co-simulate (explicit scheme): before
            each control step its outputs are written into the circuit's
            :class:`~neurobody.body.HeldBody` block ``body_block`` and held while the circuit
            takes ``control_steps`` steps of ``dt``; then the body advances over the control
            step under the command the held body reads. ``every`` must be a multiple of
            ``control_steps``. A streamed run's checkpoints save the body's state too (where it has
            ``get_state``/``set_state``), so that :meth:`resume` continues it. With
            ``stepping="fused"`` and a body that has C entry points
            (:meth:`~neurobody.body.ExternalBody.compiled`, e.g. a MuJoCo body's ``"native"``
            backend), one call of the C++ loop runs ``chunk // every`` samples' worth of
            control steps (at most :data:`~neurobody.strategies.MAX_SAMPLES_PER_CALL`), the body's physics
            included, with the same numbers.
        body_block: the circuit's held-body block.
        control_steps: neural steps per control step (with ``body``).
        threads: threads the fused step splits the systems over (``None``: torch's intra-op
            threads, :func:`torch.get_num_threads`); the numbers do not depend on it.
    """

    def __init__(
        self,
        circuit: Circuit,
        dt: float,
        method: str = "rk4",
        record: Iterable[str] = (),
        every: int = 1,
        chunk: int = 50,
        stepping: str | Mode = Mode.EAGER,
        progress: bool = True,
        checkpoint_seconds: float = 60.0,
        body: ExternalBody | None = None,
        body_block: str = "body",
        control_steps: int | None = None,
        event_slots: int = 4,
        threads: int | None = None,
    ) -> None:
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0, got {dt}")
        if int(every) < 1 or int(chunk) < 1:
            raise ValueError(f"every and chunk must be >= 1, got every={every}, chunk={chunk}")
        if not checkpoint_seconds >= 0:
            raise ValueError(f"checkpoint_seconds must be >= 0, got {checkpoint_seconds}")
        if int(event_slots) < 1:
            raise ValueError(f"event_slots must be >= 1, got {event_slots}")
        if threads is not None and int(threads) < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        self.circuit = circuit
        self.dt = float(dt)
        self.method = method
        get_integrator(method)  # an unknown name is refused here
        resolved = [circuit.resolve(k) for k in record]
        self.record_keys: list[PortRef] = [r for r, _ in resolved]
        self._shapes = {(r.block, r.port): s for r, s in resolved}
        self.every = int(every)
        self.progress = progress
        self.checkpoint_seconds = float(checkpoint_seconds)
        self.event_slots = int(event_slots)
        self.body = body
        self._command = PortRef(body_block, BODY_INPUT)
        if body is not None:
            if not isinstance(circuit.blocks[body_block] if body_block in circuit.blocks else None, HeldBody):
                raise ValueError(f"co-simulation needs a HeldBody block named {body_block!r} in the circuit")
            if control_steps is None or int(control_steps) < 1 or self.every % int(control_steps):
                raise ValueError(
                    f"control_steps must be >= 1 and divide every={self.every}, got control_steps={control_steps}"
                )
        #: how chunks are stepped in the mode asked for, and where it fell back to
        self.strategy = SteppingStrategy(
            circuit,
            self.dt,
            method,
            self.record_keys,
            self.every,
            int(chunk),
            mode_of(stepping),
            self.event_slots,
            None if threads is None else int(threads),
            body,
            self._command,
            None if control_steps is None else int(control_steps),
        )
        #: one step, a chunk unrolled, a chunk as a loop (pure; see :class:`SteppingStrategy`)
        self.step, self.advance, self.advance_loop = (
            self.strategy.step,
            self.strategy.advance,
            self.strategy.advance_loop,
        )
        # what a run finds out once (a short run, an environment's step, pays it once): the
        # shapes the blocks compute per batch, dtype and device; the circuit's hash while none
        # of its tensors changes
        self._checked: set[tuple] = set()
        #: the run's circuit tensors, by address, in-place version, dtype and shape
        self._tensors_key: tuple = ()
        self._hash: tuple[tuple, str] | None = None

    @property
    def requested(self) -> Mode:
        """The mode asked for; what runs is :attr:`stepping`."""
        return self.strategy.requested

    @property
    def stepping(self) -> Mode:
        """The mode that steps now: the one asked for, or where it fell back to."""
        return self.strategy.stepping

    @property
    def fallbacks(self) -> list[str]:
        """Each step down the fallback chain so far, ``"from -> to: why"`` (saved in the runs' meta)."""
        return self.strategy.fallbacks

    @property
    def chunk(self) -> int:
        """Steps per call of the stepping function (samples fall on chunk ends)."""
        return self.strategy.chunk

    def step_state(self, state: TensorDict, t: float) -> tuple[TensorDict, dict[str, Event]]:
        """One step on a state TensorDict (convenient, not fast)."""
        yc, yd = self.circuit.pack(state)
        yc, yd, events = self.step(yc, yd, torch.tensor(t, dtype=torch.float64))
        return self.circuit.to_tensordict(yc, yd), events

    def steps_of(self, duration: float) -> int:
        """The steps :meth:`run` takes for ``duration`` seconds."""
        return int(round(duration / self.dt))

    # -- running ---------------------------------------------------------------------------------
    def run(
        self,
        state: TensorDict,
        duration: float,
        t0: float = 0.0,
        out_dir: str | Path | None = None,
        progress: bool | None = None,
        meta: dict | None = None,
        fsync: bool = True,
    ) -> Run:
        """Run every system of ``state`` for ``duration`` seconds from time ``t0``.

        With ``out_dir`` the samples stream to memory-mapped files there, and a checkpoint (the
        state, the events and how far the run got) is saved right after the first sample, every
        ``checkpoint_seconds``, at the end, and when the run stops early; :meth:`Run.load` reads
        the folder back at its last checkpoint, :meth:`resume` continues an incomplete one in
        place, and ``run(loaded.state, more, t0=loaded.t, out_dir=new)`` extends a complete one.
        A co-simulated run's checkpoints hold its body's state too (where the body has
        ``get_state`` and ``set_state``, as :class:`~bodies.mujoco.MujocoBody`), so it
        resumes as well. ``fsync``: each checkpoint's files reach the disk before the meta that
        counts them (off: faster for a scratch run; a power cut may then lose more than what
        followed the last checkpoint).

        A loop of short runs that needs no records (a controller acting every few steps, a
        renormalised Lyapunov exponent) goes faster through a :class:`~neurobody.live.LiveRun`,
        which packs the state once and makes each piece one call of the fused step.

        Raises:
            SimulationError: a NaN or Inf appeared; the message names the block, state key and
                batch elements, and what was recorded until then is kept (``error.run``).
            ValueError: a bad duration, time or state (not one floating dtype and device, or a
                batch that does not match the parameters).
        """
        if not (duration >= 0 and math.isfinite(duration)):
            raise ValueError(f"duration must be >= 0, got {duration}")
        if not math.isfinite(t0):
            raise ValueError(f"t0 must be finite, got {t0}")
        steps = self.steps_of(duration)
        yc, yd = self.pack(state)
        widths = self.strategy.event_widths(yc, yd, t0)
        info = self._configuration(yc, t0, duration) | (meta or {})
        shape = (batch_of(yc), n_samples(steps, self.every))
        recorder = Recorder(out_dir, *shape, self._shapes, widths, yc.dtype, info, fsync=fsync)
        recorder.sample(t0, self.strategy.read(yc, yd))
        if recorder.path is not None:
            recorder.flush(self.circuit.to_tensordict(yc, yd), t0, 0, False, self._body_state())
        return self._stream(recorder, yc, yd, t0, steps, 0, progress)

    def resume(
        self, path: str | Path, progress: bool | None = None, allow_mismatch: bool = False, fsync: bool | None = None
    ) -> Run:
        """Continue the incomplete run in folder ``path`` from its last checkpoint, in place, to the
        duration it was started with; on CPU the result is bit for bit the run that was never
        interrupted (fused or not, co-simulated or not: a co-simulated run's body is put back in
        the state its checkpoint saved). A complete run is returned as it is. A folder whose
        file fails its checksum goes on from the last good checkpoint (see
        :meth:`~neurobody.recording.Run.load`). ``fsync``: ``None`` keeps the run's setting.

        Raises:
            RunMismatchError: the run was made by another circuit (structure or parameters),
                configuration, dtype, batch or version of neurobody or torch; the message lists
                each difference (``allow_mismatch=True`` continues anyway).
            RunFolderError: ``path`` is not a run folder, or a file is truncated or corrupted.
            ValueError: the run is co-simulated and its checkpoint holds no state of the body
                (a body without ``get_state``), or this simulator has no body for it.
        """
        saved = Run.load(path, allow_mismatch=allow_mismatch)
        if saved.complete:
            return saved
        if (self.body is None) != (saved.body_state is None):
            raise ValueError(
                f"{path} cannot be resumed by this simulator: the run saved {'no' if saved.body_state is None else 'a'}"
                f" body state, and this simulator has {'a' if self.body is not None else 'no'} body"
                + (f" ({type(self.body).__name__} has no get_state)" if self._body_state() is None else "")
            )
        if saved.body_state is not None and not bool(torch.isfinite(saved.body_state).all()):
            raise ValueError(
                f"{path} stopped with its body ahead of its neural state (an error inside a co-simulated"
                " call): its last checkpoint holds no body state to resume from"
            )
        yc, yd = self.pack(saved.state)
        t0, duration = saved.meta["t0"], saved.meta["duration"]
        events = self.strategy.event_widths(yc, yd, t0)  # first: it settles the mode the configuration names
        current = self._configuration(yc, t0, duration) | {"events": events}
        found = differences(saved.meta, current, current)
        if found and not allow_mismatch:
            raise RunMismatchError(
                f"{path} was not made by this simulator ({'; '.join(found)}); allow_mismatch=True continues anyway"
            )
        recorder = Recorder.reopen(path, checkpoint=saved.meta["checkpoint"], fsync=fsync)
        if self.body is not None:
            self.body.set_state(saved.body_state.numpy())
        return self._stream(recorder, yc, yd, t0, self.steps_of(duration), saved.steps, progress)

    def _body_state(self):
        """The external body's state to save with a checkpoint (``None``: no body, or one that
        cannot give its state)."""
        get = getattr(self.body, "get_state", None)
        return None if get is None else get()

    def pack(self, state: TensorDict) -> tuple[Tensor, Tensor]:
        """Check a state against the circuit and pack it into the flat ``(yc, yd)``
        (:meth:`~neurobody.circuit.Circuit.pack`); the circuit's parameters move to the state's
        dtype and device.

        Raises:
            ValueError: not a TensorDict of batch size ``[B]``, not of one floating dtype and
                device, empty, or of shapes the circuit's blocks or parameters do not take.
        """
        if not isinstance(state, TensorDict) or state.batch_dims != 1:
            raise ValueError(f"the state must be a TensorDict of batch size [B], got {type(state).__name__}")
        # an empty state is refused by circuit.pack, below
        leaves = dict(state.items(include_nested=True, leaves_only=True))
        kinds = {(v.dtype, v.device) for v in leaves.values()}
        if len(kinds) > 1 or not all(v.is_floating_point() for v in leaves.values()):
            listing = ", ".join(
                f"{'.'.join((k,) if isinstance(k, str) else k)}: {v.dtype} on {v.device}" for k, v in leaves.items()
            )
            raise ValueError(f"the state must be of one floating dtype on one device, got {listing}")
        yc, yd = self.circuit.pack(state)
        tensors = list(self.circuit.buffers()) + list(self.circuit.parameters())
        # nn.Module.to casts the floating tensors and moves all: a walk of every module, skipped
        # where there is nothing to cast or move
        if any(t.device != yc.device or (t.is_floating_point() and t.dtype != yc.dtype) for t in tensors):
            self.circuit.to(dtype=yc.dtype, device=yc.device)
            tensors = list(self.circuit.buffers()) + list(self.circuit.parameters())
        self.strategy.needs_grad = self.circuit.requiring_grad() if any(t.requires_grad for t in tensors) else []
        if self.body is not None and self.strategy.needs_grad:
            raise ValueError(
                f"{', '.join(self.strategy.needs_grad)} require(s) a gradient, but the body"
                f" {type(self.body).__name__} advances outside torch (MuJoCo is not differentiable), so no"
                " gradient flows through it: differentiate a circuit with a native body (e.g. the mass-spring)"
            )
        self._tensors_key = tuple((t.data_ptr(), t._version, t.dtype, tuple(t.shape)) for t in tensors)
        checked = (batch_of(yc), yc.dtype, yc.device, tuple(tuple(t.shape) for t in tensors))
        if checked not in self._checked:
            self.circuit.check_batch(batch_of(yc))
            self.circuit.check_shapes(yc, yd)
            self._checked.add(checked)
        return yc, yd

    def _configuration(self, yc: Tensor, t0: float, duration: float) -> dict:
        """What a run's meta records of the simulator, the circuit and the state; resuming
        compares all of it."""
        return {
            "dt": self.dt,
            "method": self.method,
            "every": self.every,
            "chunk": self.chunk,
            "stepping": str(self.stepping),
            "fallbacks": list(self.fallbacks),
            "event_slots": self.event_slots,
            "t0": t0,
            "duration": duration,
            "batch": batch_of(yc),
            "dtype": str(yc.dtype),
            "record": [str(k) for k in self.record_keys],
            "circuit": self.circuit.describe(),
            "circuit_hash": self._circuit_hash(),
            "torch": torch.__version__,
            "scheme": self._scheme(),
            "body": self._body_description(),
        }

    def _body_description(self) -> dict | None:
        """What a resumed co-simulation must share with the run: the body's kind, size, physics
        step and damage schedule."""
        if self.body is None:
            return None
        return {
            "type": type(self.body).__name__,
            "batch": self.body.batch_size,
            "n_muscles": self.body.n_muscles,
            "physics_dt": getattr(self.body, "physics_dt", None),
            "damage": [repr(d) for d in getattr(self.body, "damage", ())],
        }

    def _stream(self, recorder: Recorder, yc: Tensor, yd: Tensor, t0: float, steps: int, done: int, progress) -> Run:
        """Step from step ``done`` to ``steps`` (times ``t0 + i dt``, chunks aligned from step 0, so
        a resumed run takes the same chunks), sampling, logging events and saving checkpoints."""
        last_save = time.monotonic()
        # true while the body may be ahead of (yc, yd, done): a Ctrl-C then keeps the last
        # checkpoint, whose body state matches its neural state, and an error saves the records
        # without a body state (that run cannot be resumed)
        stepping = False
        bar = tqdm(
            total=steps, initial=done, unit="step", disable=not (self.progress if progress is None else progress)
        )
        try:
            while done < steps:
                skip = done % self.every
                t_start = t0 + done * self.dt
                stepping = self.body is not None  # the fused co-simulation moves it inside
                # a body that fails in a chunk leaves the last state at t_start, where the records end
                coupled = self.strategy.coupled_chunk(yc, yd, t0, done, steps, skip) if self.body is not None else None
                if coupled is not None:
                    n, yc_new, yd_new, rows, samples, finite = coupled
                    if not bool(finite):
                        # the body has moved past yc, yd: the failed run keeps no body state
                        self._fail(recorder, yc, yd, yc_new, yd_new, t_start, done, n, with_body=False)
                else:
                    stepping = False
                    n = min(self.chunk, steps - done)
                    if self.body is not None:
                        yc, yd = self.circuit.assign(yc, yd, self._command.block, self.body.observe())
                    yc_new, yd_new, rows, samples, finite = self.strategy.advance_chunk(yc, yd, t0, done, n, skip)
                    if not bool(finite):
                        self._fail(recorder, yc, yd, yc_new, yd_new, t_start, done, n)
                    if self.body is not None:
                        stepping = True
                        self.body.advance(self.strategy.command_value(yc_new, yd_new), n * self.dt)
                due = (skip + n) // self.every  # samples in this chunk
                yc, yd = yc_new, yd_new
                done += n
                stepping = False
                for name, b_idx, t, v in rows:
                    recorder.events(name, b_idx, t, v)
                if due and samples is not None and (self.strategy.samples_per_call > 1 or coupled is not None):
                    first = done - n - skip + self.every
                    times = [t0 + (first + j * self.every) * self.dt for j in range(due)]
                    recorder.sample_many(times, {k: v[:due] for k, v in samples.items()})
                elif due:
                    # the unrolled chunk reads eagerly: one compiled graph per chunk is enough
                    recorder.sample(t0 + done * self.dt, samples if samples is not None else self.strategy.read(yc, yd))
                bar.update(n)
                if recorder.path is not None and time.monotonic() - last_save >= self.checkpoint_seconds:
                    state = self.circuit.to_tensordict(yc, yd)
                    recorder.flush(state, t0 + done * self.dt, done, False, self._body_state())
                    last_save = time.monotonic()
        except BaseException as error:
            # an interruption or error: keep what was recorded and the last finite state; if this
            # save fails too (a full disk), the folder keeps its last checkpoint and the first
            # error is the one to report
            if recorder.path is not None and not (stepping and isinstance(error, KeyboardInterrupt)):
                with contextlib.suppress(OSError):
                    state = self.circuit.to_tensordict(yc, yd)
                    body = None if stepping else self._body_state()
                    recorder.flush(state, t0 + done * self.dt, done, False, body)
            raise
        finally:
            bar.close()
        state = self.circuit.to_tensordict(yc, yd)
        return recorder.result(state, t0 + done * self.dt, done, True, self._body_state())

    def _scheme(self) -> str:
        if self.body is None:
            return f"native: one {self.method} state for circuit and body, dt={self.dt:g}"
        physics = getattr(self.body, "physics_dt", None)
        return (
            f"explicit co-simulation: control step {self.chunk * self.dt:g} s = {self.chunk} {self.method} neural steps"
            f" of {self.dt:g} s with the body's outputs held, then the body advances (physics step {physics} s)"
        )

    def _circuit_hash(self) -> str:
        """:func:`~neurobody.versioning.circuit_hash`, computed again only where a tensor of the
        circuit is another or was written in place (its version counter)."""
        if self._hash is None or self._hash[0] != self._tensors_key:
            self._hash = (self._tensors_key, circuit_hash(self.circuit))
        return self._hash[1]

    def _fail(
        self, recorder: Recorder, yc, yd, yc_bad, yd_bad, t_start: float, done: int, n: int, with_body: bool = True
    ) -> None:
        where = self.circuit.locate_nonfinite(yc_bad, yd_bad)
        key, elems = where if where is not None else ("?", [])
        t_end = t_start + n * self.dt
        body = self._body_state() if with_body else None
        run = recorder.result(self.circuit.to_tensordict(yc, yd), t_start, done, False, body)
        saved = (
            f"; recorded data and the last finite state (t={t_start:g}) are in {recorder.path}" if recorder.path else ""
        )
        raise SimulationError(
            f"non-finite value in state {key} for batch element(s) {elems}"
            f" between t={t_start:g} and t={t_end:g}{saved}",
            run,
        )
