"""Run a circuit for a duration: fixed-step integration, discrete updates, events, recording.

The hot path is a *chunk*: many steps advanced by one call of a pure tensor function, so Python
overhead is paid per chunk, not per step. How a chunk is stepped is the simulator's ``stepping``
mode (:mod:`neurobody.stepping`): :meth:`Simulator.advance` unrolls its steps (``"eager"``, and
``"unrolled"`` compiled with ``torch.compile``, whose graph and compile time grow with the chunk),
:meth:`Simulator.advance_loop` runs them in a ``while_loop`` (``"loop"``, and ``"compiled"``: one
step compiled, a chunk of any length inside one compiled call). The fast path of long runs,
``"fused"``, replaces the latter by one C++ loop over systems and steps generated from the traced
step (:class:`~neurobody.fused.FusedStepper`), with the same results and event slots. Between
chunks the simulator takes the samples that are due, collects events, checks that the state is
finite, updates the progress bar, and every ``checkpoint_seconds`` saves the state and events of
a streamed run.
"""

from __future__ import annotations

import contextlib
import math
import time
import warnings
from collections.abc import Iterable
from pathlib import Path

import torch
from tensordict import TensorDict
from torch import Tensor
from torch._higher_order_ops.while_loop import while_loop
from tqdm.auto import tqdm

from .block import Event
from .body import BODY_INPUT, BODY_OUTPUTS, ExternalBody, HeldBody
from .circuit import Circuit, PortRef, batch_of
from .fused import Coupling, FusedStepper, FusionError
from .integrators import get_integrator
from .recording import Recorder, Run, largest_divisor_at_most, n_samples
from .stepping import Mode, mode_of
from .versioning import RunMismatchError, circuit_hash, differences

__all__ = ["Simulator", "SimulationError"]


#: the most samples one call of the fused step takes (its event slots grow with them)
MAX_SAMPLES_PER_CALL = 64
#: a fused call keeps ``event_slots`` events of each kind per this many steps (or per sample, where
#: it takes several), so that a long chunk does not overflow its slots and step again eagerly
FUSED_SLOT_STEPS = 1000


#: each requested mode as (what compiles the chunk, whether it is looped)
_PATHS = {
    Mode.EAGER: (False, False),
    Mode.LOOP: (False, True),
    Mode.UNROLLED: (True, False),
    Mode.COMPILED: ("cpp_wrapper", True),
    Mode.FUSED: ("fused", True),
}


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
            :data:`MAX_SAMPLES_PER_CALL`), so that the Python between calls is paid once per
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
            per :data:`FUSED_SLOT_STEPS` steps, or per sample where a call takes several).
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
            control steps (at most :data:`MAX_SAMPLES_PER_CALL`), the body's physics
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
        self.threads = None if threads is None else int(threads)
        self.circuit = circuit
        self.dt = float(dt)
        self.method = method
        self._integrator = get_integrator(method)
        resolved = [circuit.resolve(k) for k in record]
        self.record_keys: list[PortRef] = [r for r, _ in resolved]
        self._shapes = {(r.block, r.port): s for r, s in resolved}
        self._keys = [(r.block, r.port) for r in self.record_keys]
        self.every = int(every)
        self.chunk = largest_divisor_at_most(self.every, int(chunk))
        self.progress = progress
        self.checkpoint_seconds = float(checkpoint_seconds)
        #: the mode asked for; what runs is :attr:`stepping`
        self.requested = mode_of(stepping)
        self._compile, self._loop = _PATHS[self.requested]
        self.event_slots = int(event_slots)
        self._requested_chunk = int(chunk)
        #: samples per call of the fused step (1: one at a chunk's end when due)
        self._samples_per_call = 1
        if self.requested is Mode.FUSED and body is None and int(chunk) > self.every:
            self._samples_per_call = min(int(chunk) // self.every, MAX_SAMPLES_PER_CALL)
            self.chunk = self._samples_per_call * self.every
        self._compiled = None
        #: each step down the fallback chain so far, "from -> to: why" (saved in the runs' meta)
        self.fallbacks: list[str] = []
        #: the fused co-simulation (physics inside the loop) and the steps of one of its calls
        self._coupled: FusedStepper | None = None
        self._coupled_steps = 0
        #: steps up to which the co-simulation runs a control step per call (events overflowed)
        self._separate_until = 0
        # the fused step also reads the held body's command at the end of a chunk (an eager
        # evaluation of the circuit costs a millisecond, a control step's worth of neural steps)
        self._held_command: Tensor | None = None
        self._event_specs: dict[str, tuple[int, torch.dtype, torch.dtype]] = {}
        # what a run finds out once (a short run, an environment's step, pays it once): the
        # shapes the blocks compute per batch, dtype and device; the events, from a probe step,
        # per dtype and device; the circuit's hash while none of its tensors changes
        self._checked: set[tuple] = set()
        #: the run's circuit tensors, by address, in-place version, dtype and shape
        self._tensors_key: tuple = ()
        #: the circuit's tensors that require a gradient (a run steps eagerly where any does)
        self._grad: list[str] = []
        self._probed: dict[tuple, dict[str, tuple[int, torch.dtype, torch.dtype]]] = {}
        self._hash: tuple[tuple, str] | None = None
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
            if self.requested is Mode.FUSED:
                self._coupled_steps = min(max(1, int(chunk) // self.every), MAX_SAMPLES_PER_CALL) * self.every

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

    def advance_loop(
        self, yc: Tensor, yd: Tensor, t0: Tensor, n: Tensor
    ) -> tuple[Tensor, Tensor, dict[str, tuple[Tensor, Tensor, Tensor, Tensor]], tuple[Tensor, ...], Tensor]:
        """``n`` (a 0-d int64 tensor) steps from ``t0`` in a ``while_loop``, bitwise equal to
        :meth:`advance` when not compiled. Events come back per kind as ``(count [B], step [S, B],
        time [S, B], values [S, B, K])``: the first ``S = event_slots`` events of each system, at
        the step index (from 0) where they happened, and how many there were (more than ``S``:
        some are missing, and the caller must step the chunk again with :meth:`advance`). Also
        returns the recorded keys' values at the end (read in the same call: an eager read costs
        milliseconds, many steps' worth) and whether the state stayed finite."""
        batch = yc.shape[-1]
        slots = torch.arange(self.event_slots, device=yc.device)[:, None]
        names = list(self._event_specs)
        buffers = []
        for name in names:
            width, vtype, ttype = self._event_specs[name]
            buffers += [
                torch.zeros(batch, dtype=torch.int64, device=yc.device),
                torch.zeros(self.event_slots, batch, dtype=torch.int64, device=yc.device),
                torch.zeros(self.event_slots, batch, dtype=ttype, device=yc.device),
                torch.zeros(self.event_slots, batch, width, dtype=vtype, device=yc.device),
            ]

        # the loop carries flat copies: a carried value must keep its layout exactly, and a
        # step may return a transposed view, or a size-1 dimension with another stride
        shapes = [yc.shape, yd.shape] + [b.shape for b in buffers]

        def cond(i, *flat):
            return i < n

        def body(i, *flat):
            yc, yd, *buffers = (x.reshape(shape) for x, shape in zip(flat, shapes, strict=True))
            # t0 + i * dt as in advance (int to double, then one product): the same times, bit for bit
            yc, yd, events = self.step(yc, yd, t0 + i.to(torch.float64) * self.dt)
            out = []
            for k, name in enumerate(names):
                count, step, time, values = buffers[4 * k : 4 * k + 4]
                e = events[name]
                put = e.mask[None, :] & (slots == count[None, :])
                out += [
                    count + e.mask.to(torch.int64),
                    torch.where(put, i, step),
                    torch.where(put, e.time[None, :], time),
                    torch.where(put[..., None], e.values[None], values),
                ]
            flat = (x.contiguous().reshape(-1) for x in (yc, yd, *out))
            # while_loop refuses a carried value returned as it came (a circuit without discrete
            # state returns yd unchanged): a copy, which inductor elides
            return (i + 1, *(x.clone() for x in flat)) if torch.compiler.is_compiling() else (i + 1, *flat)

        i0 = torch.zeros((), dtype=torch.int64, device=yc.device)
        carried = (i0, *(x.contiguous().reshape(-1) for x in (yc, yd, *buffers)))
        if torch.compiler.is_compiling():
            carried = while_loop(cond, body, carried)
        else:
            # eager: the same body in a Python loop (an eager while_loop would trace it with dynamo)
            while cond(*carried):
                carried = body(*carried)
        yc, yd, *buffers = (x.reshape(shape) for x, shape in zip(carried[1:], shapes, strict=True))
        events_out = {name: tuple(buffers[4 * k : 4 * k + 4]) for k, name in enumerate(names)}
        samples = tuple(self.circuit.read(self.record_keys, yc, yd).values())
        finite = torch.isfinite(yc).all() & torch.isfinite(yd).all()
        return yc, yd, events_out, samples, finite

    @property
    def stepping(self) -> Mode:
        """The mode that steps now: the one asked for, or where it fell back to."""
        if self._compile == "fused":
            return Mode.FUSED_BODY if self._coupled is not None and self._coupled_steps else Mode.FUSED
        if self._compile:
            return Mode.COMPILED if self._compile == "cpp_wrapper" else Mode.UNROLLED
        return Mode.LOOP if self._loop else Mode.EAGER

    def _fall_back(self, reason: str, to: Mode) -> None:
        """Step on the slower mode ``to`` from now on, with one warning naming ``reason``."""
        warnings.warn(f"{reason}; stepping {to} instead", stacklevel=4)
        self.fallbacks.append(f"{self.stepping} -> {to}: {reason}")
        (self._compile, self._loop), self._compiled = _PATHS[to], None
        self._coupled_steps = 0
        if self._samples_per_call > 1:
            self.chunk = largest_divisor_at_most(self.every, self._requested_chunk)
            self._samples_per_call = 1

    def _call(self, advance, *args):
        """``advance(*args)``; where torch.compile fails in it (it compiles at the first call, and
        may fail from deep inside torch), the same call stepped eagerly, and eager from then on."""
        try:
            return advance(*args)
        except Exception as error:
            if advance is not self._compiled or isinstance(advance, FusedStepper):
                raise
            lines = [line.strip() for line in str(error).splitlines() if line.strip()]
            self._fall_back(
                f"torch.compile failed on this circuit ({type(error).__name__}: {' '.join(lines[:3])})",
                Mode.LOOP if self._loop else Mode.EAGER,
            )
            return (self.advance_loop if self._loop else self.advance)(*args)

    def _advance_fn(self, n: int, yc: Tensor, yd: Tensor):
        if self._compile and self._grad:
            self._fall_back(
                f"{', '.join(self._grad)} require(s) a gradient, which only eager stepping gives",
                Mode.LOOP if self._loop else Mode.EAGER,
            )
        if self._compile == "fused" and not (self._compiled is not None and self._compiled.fits(yc, yd)):
            try:
                self._compiled = FusedStepper(
                    self.step,
                    self._fused_reads,
                    self.circuit,
                    yc,
                    yd,
                    list(self._event_specs),
                    self._fused_slots(),
                    self.dt,
                    samples=self._samples_per_call,
                    every=self.every,
                    threads=self.threads,
                )
            except FusionError as error:
                self._fall_back(str(error), Mode.COMPILED)
        if self._loop:
            if not self._compile:
                return self.advance_loop
        elif not self._compile or n != self.chunk:
            return self.advance
        if self._compiled is None:
            # dynamo keeps its compiled graphs per code object, so every circuit compiled in one
            # process (a sweep's dozen) counts against one limit, past which it silently runs eager
            torch._dynamo.config.recompile_limit = max(torch._dynamo.config.recompile_limit, 256)
            torch._dynamo.config.accumulated_recompile_limit = max(
                torch._dynamo.config.accumulated_recompile_limit, 4096
            )
            options = {"cpp_wrapper": True} if self._compile == "cpp_wrapper" else None
            fn = self.advance_loop if self._loop else self.advance
            self._compiled = torch.compile(fn, dynamic=False, options=options)
        return self._compiled

    def _fused_slots(self, coupled: bool = False) -> int:
        """Event slots of each kind per system in one fused call (of the co-simulation)."""
        steps, samples = (self._coupled_steps, self._coupled_steps // self.every) if coupled else (self.chunk, 1)
        return self.event_slots * max(samples, self._samples_per_call, math.ceil(steps / FUSED_SLOT_STEPS))

    def _coupled_stepper(self, yc: Tensor, yd: Tensor) -> FusedStepper | None:
        """The fused co-simulation, built on first use; ``None`` where the step cannot be fused."""
        if self._coupled is None or not self._coupled.fits(yc, yd):
            coupling = Coupling(
                tuple(self.circuit.discrete_rows(self._command.block, BODY_OUTPUTS)),
                lambda yc, yd: self.circuit.input_value(self._command, yc, yd),
                self.chunk,
            )
            try:
                self._coupled = FusedStepper(
                    self.step,
                    lambda yc, yd: list(self.circuit.read(self.record_keys, yc, yd).values()),
                    self.circuit,
                    yc,
                    yd,
                    list(self._event_specs),
                    self._fused_slots(coupled=True),
                    self.dt,
                    samples=self._coupled_steps // self.every,
                    every=self.every,
                    threads=self.threads,
                    coupling=coupling,
                )
            except FusionError as error:
                warnings.warn(f"{error}; the body advances between fused neural steps instead", stacklevel=3)
                self.fallbacks.append(f"{Mode.FUSED_BODY} -> {Mode.FUSED}: {error}")
                self._coupled_steps = 0
                return None
        return self._coupled

    def _coupled_chunk(self, yc: Tensor, yd: Tensor, t0: float, done: int, steps: int, skip: int):
        """A call of the fused co-simulation from step ``done``: its steps, the new state, the
        event rows, the samples (``[S, B, ...]``) and whether the state stayed finite; ``None``
        where it does not apply (no C body, a body change within the next control step, or a
        stretch whose events overflowed the slots: it runs a control step per call)."""
        if not self._coupled_steps or done < self._separate_until:
            return None
        found = self.body.compiled(self.chunk * self.dt)
        stepper = self._coupled_stepper(yc, yd) if found is not None else None
        if stepper is None:
            return None
        body, acts = found
        n = min(self._coupled_steps - skip, steps - done) // self.chunk * self.chunk
        if acts is not None:
            n = min(n, acts * self.chunk)
        if n < self.chunk:
            return None
        saved = self.body.get_state()  # to step again if the events overflow their slots
        yc_new, yd_new, events, samples, finite, failed = stepper(
            yc, yd, torch.tensor(t0, dtype=torch.float64), torch.tensor(n, dtype=torch.int64), skip, body, done
        )
        if not bool(finite):
            return n, yc_new, yd_new, [], None, finite
        body.finish(n // self.chunk, failed)
        most = torch.stack([count for count, *_ in events.values()]).amax(dim=1).tolist() if events else []
        if any(m > stepper.slots for m in most):
            self.body.set_state(saved)
            self._separate_until = done + n
            return None
        happened = {name: e for (name, e), m in zip(events.items(), most, strict=True) if m}
        read = dict(zip(self._keys, samples, strict=True))
        return n, yc_new, yd_new, self._loop_rows(happened, yc.shape[-1]), read, finite

    def _fused_reads(self, yc: Tensor, yd: Tensor) -> list[Tensor]:
        """What the fused step returns at the end of a chunk: the recorded values and, in a
        co-simulation, the held body's command."""
        reads = list(self.circuit.read(self.record_keys, yc, yd).values())
        return reads + ([self.circuit.input_value(self._command, yc, yd)] if self.body is not None else [])

    def _command_value(self, yc: Tensor, yd: Tensor) -> Tensor:
        """The held body's command at ``(yc, yd)``, the end of the last chunk."""
        if self._held_command is not None:
            return self._held_command
        return self.circuit.input_value(self._command, yc, yd)

    def _chunk(self, yc: Tensor, yd: Tensor, t0: float, done: int, n: int, skip: int = 0) -> tuple:
        """One chunk of ``n`` steps: the new state, the event rows ``(name, batch, time, values)``
        in step order (then batch order), the recorded values at the end (``None``: not read;
        with several samples per call, each value ``[S, B, ...]`` holding the chunk's samples,
        ``skip`` steps after the last one before it) and whether the state stayed finite. The
        chunk starts ``done`` steps after the run's start ``t0``."""
        t_start = t0 + done * self.dt
        t = torch.tensor(t_start, dtype=torch.float64)
        self._held_command = None
        if self._loop:
            advance = self._advance_fn(n, yc, yd)
            fused = isinstance(advance, FusedStepper)
            steps = torch.tensor(n, dtype=torch.int64)
            yc_new, yd_new, events, samples, finite = (
                advance(yc, yd, torch.tensor(t0, dtype=torch.float64), steps, skip, None, done)
                if fused
                else self._call(advance, yc, yd, t, steps)
            )
            if fused and self.body is not None:
                *samples, command = samples
                self._held_command = command.clone()
            slots = self._fused_slots() if fused else self.event_slots
            # the most events of each kind a system had (one small op for all kinds: per chunk, it counts)
            most = torch.stack([count for count, *_ in events.values()]).amax(dim=1).tolist() if events else []
            if all(m <= slots for m in most):
                read = dict(zip(self._keys, samples, strict=True))
                happened = {name: e for (name, e), m in zip(events.items(), most, strict=True) if m}
                return yc_new, yd_new, self._loop_rows(happened, yc.shape[-1]), read, finite
            # more events than slots in this chunk: step it again unrolled, so that none is lost
        unrolled = self.advance if self._loop else self._advance_fn(n, yc, yd)
        if self._samples_per_call == 1:
            yc_new, yd_new, events, finite = self._call(unrolled, yc, yd, t, n)
            return yc_new, yd_new, self._unrolled_rows(events), None, finite
        # a chunk of several samples: in pieces that end where samples are due, each one read
        rows, reads, moved, finite = [], [], 0, torch.tensor(True)
        while moved < n:
            k = min(self.every - (skip + moved) % self.every, n - moved)
            yc, yd, events, ok = unrolled(yc, yd, torch.tensor(t_start + moved * self.dt, dtype=torch.float64), k)
            rows += self._unrolled_rows(events)
            finite = finite & ok
            moved += k
            if (skip + moved) % self.every == 0:
                reads.append(self._read(yc, yd))
        read = {key: torch.stack([r[key] for r in reads]) for key in self._keys} if reads else None
        return yc, yd, rows, read, finite

    @staticmethod
    def _unrolled_rows(events: dict) -> list[tuple[str, Tensor, Tensor, Tensor]]:
        """The event rows of an unrolled chunk's stacked events, in step order (then batch order)."""
        rows = []
        for name, (mask, at, values) in events.items():
            step_idx, b_idx = mask.nonzero(as_tuple=True)
            if step_idx.numel():
                rows.append((name, b_idx, at[step_idx, b_idx], values[step_idx, b_idx]))
        return rows

    @staticmethod
    def _loop_rows(events: dict, batch: int) -> list[tuple[str, Tensor, Tensor, Tensor]]:
        rows = []
        for name, (count, step, at, values) in events.items():
            slot_idx, b_idx = (torch.arange(step.shape[0])[:, None] < count[None, :]).nonzero(as_tuple=True)
            if slot_idx.numel():
                order = torch.argsort(step[slot_idx, b_idx] * batch + b_idx)
                s, b = slot_idx[order], b_idx[order]
                rows.append((name, b, at[s, b], values[s, b]))
        return rows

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
        yc, yd = self._prepare(state)
        widths = self._event_widths(yc, yd, t0)
        info = self._configuration(yc, t0, duration) | (meta or {})
        shape = (batch_of(yc), n_samples(steps, self.every))
        recorder = Recorder(out_dir, *shape, self._shapes, widths, yc.dtype, info, fsync=fsync)
        recorder.sample(t0, self._read(yc, yd))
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
        yc, yd = self._prepare(saved.state)
        t0, duration = saved.meta["t0"], saved.meta["duration"]
        events = self._event_widths(yc, yd, t0)  # first: it settles the mode the configuration names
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

    def _prepare(self, state: TensorDict) -> tuple[Tensor, Tensor]:
        """Check a state against the circuit and pack it; the circuit's parameters move to the
        state's dtype and device."""
        if not isinstance(state, TensorDict) or state.batch_dims != 1:
            raise ValueError(f"the state must be a TensorDict of batch size [B], got {type(state).__name__}")
        leaves = dict(state.items(include_nested=True, leaves_only=True))
        if not leaves:
            raise ValueError("the state is empty: a circuit with no state port has nothing to integrate")
        kinds = {(v.dtype, v.device) for v in leaves.values()}
        if len(kinds) > 1 or not all(v.is_floating_point() for v in leaves.values()):
            listing = ", ".join(
                f"{'.'.join((k,) if isinstance(k, str) else k)}: {v.dtype} on {v.device}" for k, v in leaves.items()
            )
            raise ValueError(f"the state must be of one floating dtype on one device, got {listing}")
        yc, yd = self.circuit.pack(state)
        self.circuit.to(dtype=yc.dtype, device=yc.device)
        tensors = list(self.circuit.buffers()) + list(self.circuit.parameters())  # cast by circuit.to
        self._grad = self.circuit.requiring_grad() if any(t.requires_grad for t in tensors) else []
        if self.body is not None and self._grad:
            raise ValueError(
                f"{', '.join(self._grad)} require(s) a gradient, but the body"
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
                coupled = self._coupled_chunk(yc, yd, t0, done, steps, skip) if self.body is not None else None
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
                    yc_new, yd_new, rows, samples, finite = self._chunk(yc, yd, t0, done, n, skip)
                    if not bool(finite):
                        self._fail(recorder, yc, yd, yc_new, yd_new, t_start, done, n)
                    if self.body is not None:
                        stepping = True
                        self.body.advance(self._command_value(yc_new, yd_new), n * self.dt)
                due = (skip + n) // self.every  # samples in this chunk
                yc, yd = yc_new, yd_new
                done += n
                stepping = False
                for name, b_idx, t, v in rows:
                    recorder.events(name, b_idx, t, v)
                if due and samples is not None and (self._samples_per_call > 1 or coupled is not None):
                    first = done - n - skip + self.every
                    times = [t0 + (first + j * self.every) * self.dt for j in range(due)]
                    recorder.sample_many(times, {k: v[:due] for k, v in samples.items()})
                elif due:
                    # the unrolled chunk reads eagerly: one compiled graph per chunk is enough
                    recorder.sample(t0 + done * self.dt, samples if samples is not None else self._read(yc, yd))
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

    def _read(self, yc: Tensor, yd: Tensor) -> dict[tuple[str, str], Tensor]:
        return {(k.block, k.port): v for k, v in self.circuit.read(self.record_keys, yc, yd).items()}

    def _circuit_hash(self) -> str:
        """:func:`~neurobody.versioning.circuit_hash`, computed again only where a tensor of the
        circuit is another or was written in place (its version counter)."""
        if self._hash is None or self._hash[0] != self._tensors_key:
            self._hash = (self._tensors_key, circuit_hash(self.circuit))
        return self._hash[1]

    def _event_widths(self, yc: Tensor, yd: Tensor, t0: float) -> dict[str, int]:
        """The events the circuit emits and their widths, from one probe step (once per dtype and
        device: they do not depend on the values)."""
        if (yc.dtype, yc.device) not in self._probed:
            _, _, events = self.step(yc, yd, torch.tensor(t0, dtype=torch.float64))
            specs = {n: (int(e.values.shape[-1]), e.values.dtype, e.time.dtype) for n, e in events.items()}
            self._probed[yc.dtype, yc.device] = specs
        self._event_specs = self._probed[yc.dtype, yc.device]
        if self._compile:
            # compile now, before the run's description is written, so that it names the mode
            # that runs: a step that cannot be fused runs "compiled", one that
            # torch.compile fails on eagerly (a probe chunk, whose result is dropped)
            if self._coupled_steps and self.body.compiled(self.chunk * self.dt) is not None:
                self._coupled_stepper(yc, yd)  # the co-simulation's fallback, too, is in the meta
            advance = self._advance_fn(self.chunk, yc, yd)
            if isinstance(advance, FusedStepper):
                advance.refresh()  # the run's circuit.to() may have replaced buffers
            elif advance is self._compiled:
                t = torch.tensor(t0, dtype=torch.float64)
                self._call(advance, yc, yd, t, torch.tensor(self.chunk) if self._loop else self.chunk)
        return {name: spec[0] for name, spec in self._event_specs.items()}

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
