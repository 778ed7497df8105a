"""How a simulator advances its circuit by a chunk of steps in each stepping mode
(:mod:`neurobody.stepping`), and the fallback chain between the modes.

A :class:`SteppingStrategy` owns everything the modes need: the pure step (one RK4 step and the
discrete updates), the unrolled chunk (``eager``, ``unrolled``), the ``while_loop`` of single
steps with events in slots (``loop``, ``compiled``), the fused C++ loop
(:class:`~neurobody.fused.FusedStepper`; with an external body that has C entry points, the
body's physics inside the loop) and, where a mode cannot run, the step down
(:data:`~neurobody.stepping.FALLBACK`) with a warning and a line in :attr:`fallbacks`. The
:class:`~neurobody.simulator.Simulator` around it samples, records, checkpoints and resumes.
"""

from __future__ import annotations

import math
import warnings

import torch
from torch import Tensor
from torch._higher_order_ops.while_loop import while_loop

from .block import Event
from .body import BODY_OUTPUTS, ExternalBody
from .circuit import Circuit, PortRef
from .fused import Coupling, FusedStepper, FusionError
from .integrators import get_integrator
from .recording import largest_divisor_at_most
from .stepping import Mode

__all__ = ["FUSED_SLOT_STEPS", "MAX_SAMPLES_PER_CALL", "SteppingStrategy"]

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


class SteppingStrategy:
    """Advances a circuit's flat state ``(yc, yd)`` by chunks of steps in one stepping mode.

    Args:
        circuit: the circuit.
        dt: the step (s).
        method: the integrator's name (:func:`~neurobody.integrators.get_integrator`).
        record_keys: the ports a chunk reads at its end.
        every: steps between samples.
        chunk: at most this many steps per call (see :class:`~neurobody.simulator.Simulator`).
        mode: the mode asked for.
        event_slots: events of one kind a system keeps per looped chunk.
        threads: threads of the fused step (``None``: torch's intra-op threads).
        body: the co-simulated external body, or ``None``.
        command: the held body block's input port (the body's command).
        control_steps: neural steps per control step (with ``body``).
    """

    def __init__(
        self,
        circuit: Circuit,
        dt: float,
        method: str,
        record_keys: list[PortRef],
        every: int,
        chunk: int,
        mode: Mode,
        event_slots: int,
        threads: int | None,
        body: ExternalBody | None,
        command: PortRef,
        control_steps: int | None,
    ) -> None:
        self.circuit = circuit
        self.dt = dt
        self._integrator = get_integrator(method)
        self.record_keys = record_keys
        self._keys = [(r.block, r.port) for r in record_keys]
        self.every = every
        #: steps per call of the stepping function (samples fall on chunk ends)
        self.chunk = largest_divisor_at_most(every, chunk)
        self.requested = mode
        self._compile, self._loop = _PATHS[mode]
        self.event_slots = event_slots
        self.threads = threads
        self.body = body
        self._command = command
        self._requested_chunk = chunk
        #: samples per call of the fused step (1: one at a chunk's end when due)
        self.samples_per_call = 1
        if mode is Mode.FUSED and body is None and chunk > every:
            self.samples_per_call = min(chunk // every, MAX_SAMPLES_PER_CALL)
            self.chunk = self.samples_per_call * every
        self._compiled = None
        #: each step down the fallback chain so far, "from -> to: why" (saved in the runs' meta)
        self.fallbacks: list[str] = []
        #: the fused co-simulation (physics inside the loop) and the steps of one of its calls
        self._coupled: FusedStepper | None = None
        self._coupled_steps = 0
        #: steps up to which the co-simulation runs a control step per call (events overflowed)
        self.separate_until = 0
        # the fused step also reads the held body's command at the end of a chunk (an eager
        # evaluation of the circuit costs a millisecond, a control step's worth of neural steps)
        self._held_command: Tensor | None = None
        self._event_specs: dict[str, tuple[int, torch.dtype, torch.dtype]] = {}
        # the events, from a probe step, per dtype and device (a short run pays it once)
        self._probed: dict[tuple, dict[str, tuple[int, torch.dtype, torch.dtype]]] = {}
        #: the circuit's tensors that require a gradient (a run steps eagerly where any does)
        self.needs_grad: list[str] = []
        if body is not None:
            self.chunk = control_steps
            if mode is Mode.FUSED:
                self._coupled_steps = min(max(1, chunk // every), MAX_SAMPLES_PER_CALL) * every

    def step(self, yc: Tensor, yd: Tensor, t: Tensor | float) -> tuple[Tensor, Tensor, dict[str, Event]]:
        """One step from ``t``: integrate the continuous state with the discrete state held, then
        run the discrete updates. Pure; returns the new flat state and the step's events."""
        yc1 = self._integrator(lambda _t, y: self.circuit.derivative(y, yd), t, yc, self.dt)
        return self.circuit.update(yc, yd, yc1, yd, torch.as_tensor(t, dtype=torch.float64), self.dt)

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
    def fused(self) -> FusedStepper | None:
        """The fused step built for the last chunk (``None``: not fused, or not built yet)."""
        return self._compiled if isinstance(self._compiled, FusedStepper) else None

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
        if self.samples_per_call > 1:
            self.chunk = largest_divisor_at_most(self.every, self._requested_chunk)
            self.samples_per_call = 1

    def _call(self, advance, *args):
        """``advance(*args)``; where torch.compile fails in it (it compiles at the first call, and
        may fail from deep inside torch), the same call stepped eagerly, and eager from then on."""
        try:
            if advance is self._compiled and not isinstance(advance, FusedStepper):
                with _dynamo_limits():
                    return advance(*args)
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
        if self._compile and self.needs_grad:
            self._fall_back(
                f"{', '.join(self.needs_grad)} require(s) a gradient, which only eager stepping gives",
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
                    samples=self.samples_per_call,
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
            options = {"cpp_wrapper": True} if self._compile == "cpp_wrapper" else None
            fn = self.advance_loop if self._loop else self.advance
            self._compiled = torch.compile(fn, dynamic=False, options=options)
        return self._compiled

    def _fused_slots(self, coupled: bool = False) -> int:
        """Event slots of each kind per system in one fused call (of the co-simulation)."""
        steps, samples = (self._coupled_steps, self._coupled_steps // self.every) if coupled else (self.chunk, 1)
        return self.event_slots * max(samples, self.samples_per_call, math.ceil(steps / FUSED_SLOT_STEPS))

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

    def coupled_chunk(self, yc: Tensor, yd: Tensor, t0: float, done: int, steps: int, skip: int):
        """A call of the fused co-simulation from step ``done``: its steps, the new state, the
        event rows, the samples (``[S, B, ...]``) and whether the state stayed finite; ``None``
        where it does not apply (no C body, a body change within the next control step, or a
        stretch whose events overflowed the slots: it runs a control step per call)."""
        if not self._coupled_steps or done < self.separate_until:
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
            self.separate_until = done + n
            return None
        happened = {name: e for (name, e), m in zip(events.items(), most, strict=True) if m}
        read = dict(zip(self._keys, samples, strict=True))
        return n, yc_new, yd_new, self._loop_rows(happened, yc.shape[-1]), read, finite

    def _fused_reads(self, yc: Tensor, yd: Tensor) -> list[Tensor]:
        """What the fused step returns at the end of a chunk: the recorded values and, in a
        co-simulation, the held body's command."""
        reads = list(self.circuit.read(self.record_keys, yc, yd).values())
        return reads + ([self.circuit.input_value(self._command, yc, yd)] if self.body is not None else [])

    def command_value(self, yc: Tensor, yd: Tensor) -> Tensor:
        """The held body's command at ``(yc, yd)``, the end of the last chunk."""
        if self._held_command is not None:
            return self._held_command
        return self.circuit.input_value(self._command, yc, yd)

    def advance_chunk(self, yc: Tensor, yd: Tensor, t0: float, done: int, n: int, skip: int = 0) -> tuple:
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
        if self.samples_per_call == 1:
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
                reads.append(self.read(yc, yd))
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

    def read(self, yc: Tensor, yd: Tensor) -> dict[tuple[str, str], Tensor]:
        return {(k.block, k.port): v for k, v in self.circuit.read(self.record_keys, yc, yd).items()}

    def event_widths(self, yc: Tensor, yd: Tensor, t0: float) -> dict[str, int]:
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


def _dynamo_limits():
    """torch's dynamo settings for a call of a compiled chunk, torch's own globals left as they
    are: dynamo keeps its compiled graphs per code object, so every circuit compiled in one process
    (a sweep's dozen) counts against one recompile limit, past which it silently runs eagerly."""
    config = torch._dynamo.config
    return config.patch(
        recompile_limit=max(config.recompile_limit, 256),
        accumulated_recompile_limit=max(config.accumulated_recompile_limit, 4096),
    )
