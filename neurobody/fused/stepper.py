"""The fused stepper: a circuit's traced step, lowered and compiled, called on a batch of systems
(and, with a :class:`Coupling`, an external body's physics inside the same loop)."""

from __future__ import annotations

import copy
import ctypes
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.fx.traceback as fx_traceback
from torch import Tensor
from torch.fx.experimental.proxy_tensor import make_fx

from ..body import CompiledBody
from ..circuit import Circuit
from .build import build_library
from .lanes import LIBMVEC_FLAGS, lanes_for, preamble, vector_libm
from .lowering import Lowering, constant_array
from .module_tensors import named_tensors, swapped_tensors, tensor_slots
from .scalar import CTYPES, Emitter, FusionError, Sym, code_of

__all__ = ["Coupling", "FusedStepper", "MIN_WORK_PER_THREAD"]

#: statements (about a nanosecond each) a thread of a call must get before the call starts it
MIN_WORK_PER_THREAD = 500_000


@dataclass(frozen=True)
class Coupling:
    """An external body inside the fused loop: before every ``control_steps``-th step the body's
    outputs (:attr:`CompiledBody.observe`) are written into the discrete state rows ``rows`` (one
    per output, as :meth:`~neurobody.circuit.Circuit.assign` writes them); after it the held
    body's command ``command(yc, yd) -> [B, n]`` goes to :attr:`CompiledBody.act`."""

    rows: tuple[int, ...]
    command: Callable
    control_steps: int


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
        lanes: systems computed at once, in the lanes of vector instructions
            (:mod:`~neurobody.fused.lanes`; ``None``: ``$NEUROBODY_FUSED_LANES``, else
            :func:`~neurobody.fused.lanes.lanes_for`); the numbers do not depend on it. In a
            co-simulation the body is called system by system, a lane's systems in turn.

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
        lanes: int | None = None,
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
        if lanes is None:
            lanes = int(os.environ.get("NEUROBODY_FUSED_LANES", 0)) or lanes_for(self.dtype, batch)
        #: systems per lane of the compiled step
        self.lanes = int(lanes)
        #: whether the lanes call glibc's vector libm (:func:`~neurobody.fused.lanes.vector_libm`)
        self.libmvec = vector_libm() and self.dtype == torch.float64 and self.lanes == 4
        named = named_tensors(circuit)
        grad = [name for name, b in named if b.requires_grad]
        if grad:
            raise FusionError(
                f"{', '.join(grad)} require(s) a gradient, and the fused step does not differentiate:"
                " step eagerly (stepping='eager')"
            )
        per_system = circuit.per_system_buffers(batch)
        self.batched = [name in per_system for name, _ in named]
        # where each tensor lives, read anew at each call (circuit.to(dtype) replaces them): its
        # module's own table (a dict, which nn.Module keeps for its life) and its name there
        self._tables = [(getattr(owner, table), leaf) for owner, table, leaf in tensor_slots(circuit)]
        self.buffer_specs = [(b.shape, b.dtype) for _, b in named]
        #: the shared integer tensors, compiled in as constants
        self.literals = {
            k: b.clone() for k, (_, b) in enumerate(named) if not self.batched[k] and not b.dtype.is_floating_point
        }
        self._results: list | None = None
        #: per side of the results, the call's array of addresses and the list it was made from,
        #: and the addresses the side's state spans
        self._arrays: list[tuple | None] = [None, None]
        self._spans: list[tuple[int, int]] = []
        self.shapes = (tuple(yc.shape), tuple(yd.shape))
        self._buffers: list[Tensor] = []
        self._pointers: list[int] = []
        #: the tensors' in-place versions at the last full check (``None``: none since a refresh)
        self._versions: list[int] | None = None
        self.batch = batch
        one = [b[:1] if batched else b for (_, b), batched in zip(named, self.batched, strict=True)]
        yc1, yd1 = yc[:, :1].clone(), yd[:, :1].clone()
        t = torch.zeros((), dtype=torch.float64)

        def traced_step(yc, yd, t, *buffers):
            with swapped_tensors(circuit, buffers):
                yc, yd, events = step(yc, yd, t)
            flat = [yc, yd]
            for name in self.names:
                e = events[name]
                flat += [e.mask, e.time, e.values]
            return tuple(flat)

        def traced_read(yc, yd, *buffers):
            with swapped_tensors(circuit, buffers):
                return tuple(read(yc, yd))

        def traced_command(yc, yd, *buffers):
            with swapped_tensors(circuit, buffers):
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
        self.lib = build_library(source, LIBMVEC_FLAGS if self.libmvec else ())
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
        T = CTYPES[self.dtype]
        em = Emitter("v")
        prologue, per_system = [], []
        inputs = []
        for k, (buf, batched) in enumerate(zip(buffers, self.batched, strict=True)):
            ctype = CTYPES.get(buf.dtype)
            if ctype is None:
                raise FusionError(f"a circuit buffer has dtype {buf.dtype}, which the fused step does not support")
            if not batched and not buf.dtype.is_floating_point:
                # integers shared by the systems (an index permutation) are known when compiling,
                # so that they can index; :meth:`fits` sees when they change
                inputs.append(constant_array(buf))
                continue
            prologue.append(f"const {ctype}* P{k} = (const {ctype}*)args[{2 + k}];")
            arr = np.empty(buf.numel(), dtype=object)
            for j in range(buf.numel()):
                # a per-system buffer is [B, ...]: system b's values start at b * (its size per
                # system), a lane's at its systems'; a shared one is a scalar of every lane
                if batched:
                    per_system.append(f"const auto p{k}_{j} = nb_gather(P{k} + {j}, {buf.numel()}, idx);")
                else:
                    prologue.append(f"const {ctype} p{k}_{j} = P{k}[{j}];")
                arr[j] = Sym(f"p{k}_{j}", buf.dtype)
            inputs.append(arr.reshape(tuple(buf.shape)))
        first_event = 2 + len(buffers)
        dc, dd = yc1.shape[0], yd1.shape[0]
        yc_syms = np.array([Sym(f"yc{k}", self.dtype) for k in range(dc)], dtype=object).reshape(dc, 1)
        yd_syms = np.array([Sym(f"yd{k}", self.dtype) for k in range(dd)], dtype=object).reshape(dd, 1)
        t_sym = np.array(Sym("t", torch.float64), dtype=object)
        outs = Lowering(g_step, em).run([yc_syms, yd_syms, t_sym, *inputs])
        body = em.live([x for out in outs for x in np.asarray(out, dtype=object).reshape(-1)])
        #: the straight-line statements of one step (of a lane of systems), one a line
        self.step_code = body
        new_c, new_d = outs[0].reshape(-1), outs[1].reshape(-1)
        assign = [f"const auto n_yc{k} = {code_of(v)};" for k, v in enumerate(new_c)]
        assign += [f"const auto n_yd{k} = {code_of(v)};" for k, v in enumerate(new_d)]
        assign += [f"yc{k} = nb_put<{T}>(n_yc{k});" for k in range(dc)]
        assign += [f"yd{k} = nb_put<{T}>(n_yd{k});" for k in range(dd)]
        events, ev_decl, ev_store = [], [], []
        # in a co-simulation, a system whose body failed has stopped: its lane computes on unused
        stopped = " || failed_at[l]" if self.coupling is not None else ""
        slot = 4  # pointers per kind of event: count, step, time, values
        for k in range(len(self.names)):
            mask, time, values = outs[2 + 3 * k : 5 + 3 * k]
            t_type, v_type, width = self.event_specs[k]
            p = f"e{k}"
            ev_decl += [
                f"int64_t* {p}_count = (int64_t*)ev[{slot * k}];",
                f"int64_t* {p}_step = (int64_t*)ev[{slot * k + 1}];",
                f"{CTYPES[t_type]}* {p}_time = ({CTYPES[t_type]}*)ev[{slot * k + 2}];",
                f"{CTYPES[v_type]}* {p}_values = ({CTYPES[v_type]}*)ev[{slot * k + 3}];",
            ]
            vals, m = values.reshape(-1), code_of(mask.reshape(-1)[0])
            # a lane's events are its systems': kept system by system
            events += [
                f"if (nb_any({m})) {{",
                "  for (int l = 0; l < nl; ++l) {",
                f"    if (!nb_at({m}, l){stopped}) continue;",
                f"    if ({p}_n[l] < {self.slots}) {{",
                f"      {p}_step[{p}_n[l] * B + b + l] = i;",
                f"      {p}_time[{p}_n[l] * B + b + l] = nb_at({code_of(time.reshape(-1)[0])}, l);",
                *(
                    f"      {p}_values[({p}_n[l] * B + b + l) * {width} + {j}] = nb_at({code_of(v)}, l);"
                    for j, v in enumerate(vals)
                ),
                "    }",
                f"    ++{p}_n[l];",
                "  }",
                "}",
            ]
            ev_store.append(f"{p}_count[b + l] = {p}_n[l];")
        em_read = Emitter("r")
        yc_r = np.array([Sym(f"yc{k}", self.dtype) for k in range(dc)], dtype=object).reshape(dc, 1)
        yd_r = np.array([Sym(f"yd{k}", self.dtype) for k in range(dd)], dtype=object).reshape(dd, 1)
        read_outs = Lowering(g_read, em_read).run([yc_r, yd_r, *inputs])
        samples = []
        # sample s of system b: [S, B, *shape] (S = 1: [B, *shape], s = 0)
        for k, out in enumerate(read_outs):
            flat = out.reshape(-1)
            samples += [
                f"  out[{k}][(s * B + b + l) * {flat.size} + {j}] = nb_at({code_of(v)}, l);" for j, v in enumerate(flat)
            ]
        read = em_read.live([x for o in read_outs for x in o.reshape(-1)])
        read += [
            "for (int l = 0; l < nl; ++l) {",
            *([f"  if ({stopped[4:]}) continue;"] if stopped else []),
            *samples,
            "}",
        ]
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
        states = [f"c{j}" for j in range(dc)] + [f"d{j}" for j in range(dd)]
        lines = [
            preamble(self.lanes, self.libmvec),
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
            # a lane of systems b..b+nl-1; a lane past the last system repeats it (its results unused)
            "  for (int64_t b = b_lo; b < b_hi; b += NB_W) {",
            "    const int nl = (int)(b_hi - b < NB_W ? b_hi - b : NB_W);",
            "    int64_t idx[NB_W];",
            "    for (int l = 0; l < NB_W; ++l) idx[l] = b + (l < nl ? l : nl - 1);",
            *("    " + x for x in per_system),
            *(f"    nb_lanes<{T}> yc{k} = nb_gather(yc + {k} * B, 1, idx);" for k in range(dc)),
            *(f"    nb_lanes<{T}> yd{k} = nb_gather(yd + {k} * B, 1, idx);" for k in range(dd)),
            *(f"    int64_t e{k}_n[NB_W] = {{}};" for k in range(n_ev)),
            *(["    int64_t failed_at[NB_W] = {};"] if self.coupling is not None else []),
            "    for (int64_t i = 0; i < n; ++i) {",
            *("      " + x for x in observe),
            # the time of the run's step offset + i from its start t0 (an int to double, then one
            # product), whatever the calls the run is split into
            f"      const double t = t0 + (double)(offset + i) * {dt!r};",
            *("      " + x for x in body + events + assign + in_loop + act),
            "    }",
            "    for (int l = 0; l < nl; ++l) {",
            *("      " + x for x in ev_store + body_store),
            # a stopped system's state was stored when it stopped
            *([f"      if ({stopped[4:]}) continue;"] if stopped else []),
            *(f"      y{k[0]}[{k[1:]} * B + b + l] = nb_at(y{k}, l);" for k in states),
            "    }",
            "    for (int l = 0; l < nl; ++l) {",
            *(f"      all_finite = all_finite && std::isfinite(y{k[0]}[{k[1:]} * B + b + l]);" for k in states),
            "    }",
            *("    " + x for x in at_end),
            "  }",
            "  *finite_out = all_finite;",
            "}",
            # the lanes split over `threads` threads (this one among them), joined before return
            'extern "C" void nb_chunk(int64_t B, int64_t n, int64_t skip, double t0, int64_t offset,'
            " int64_t threads, void** args) {",
            "  const int64_t G = (B + NB_W - 1) / NB_W;",
            "  const int64_t k = threads < 1 ? 1 : (threads > G ? G : threads);",
            "  auto lo = [=](int64_t j) { const int64_t b = j * G / k * NB_W; return b < B ? b : B; };",
            "  std::vector<char> ok(k, 1);",
            "  std::vector<std::thread> pool;",
            "  for (int64_t j = 1; j < k; ++j)",
            "    pool.emplace_back([=, &ok] {",
            "      bool f;",
            "      nb_range(B, lo(j), lo(j + 1), n, skip, t0, offset, args, &f);",
            "      ok[j] = f;",
            "    });",
            "  bool f0;",
            "  nb_range(B, 0, lo(1), n, skip, t0, offset, args, &f0);",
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
        fails stops, ``failed_at`` its step + 1, while the others of its lane go on), their
        declarations and the failure's store."""
        if self.coupling is None:
            return [], [], [], []
        T, c = CTYPES[self.dtype], self.coupling
        em = Emitter("k")
        yc_k = np.array([Sym(f"yc{k}", self.dtype) for k in range(dc)], dtype=object).reshape(dc, 1)
        yd_k = np.array([Sym(f"yd{k}", self.dtype) for k in range(dd)], dtype=object).reshape(dd, 1)
        command = Lowering(g_command, em).run([yc_k, yd_k, *inputs])[0].reshape(-1)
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
            "  for (int l = 0; l < nl; ++l) {",
            "    if (failed_at[l]) continue;",
            f"    double obs[{len(c.rows)}];",
            "    body_observe(body, b + l, obs);",
            *(f"    nb_set(yd{r}, l, ({T})obs[{j}]);" for j, r in enumerate(c.rows)),
            "  }",
            "}",
        ]
        states = [f"c{j}" for j in range(dc)] + [f"d{j}" for j in range(dd)]
        cmd = [f"(double)nb_at({code_of(v)}, l)" for v in command]
        act = [
            f"if ((i + 1) % {c.control_steps} == 0) {{",
            *("  " + x for x in em.live(list(command))),
            "  bool running = false;",
            "  for (int l = 0; l < nl; ++l) {",
            "    if (failed_at[l]) continue;",
            f"    const double cmd[{command.size}] = {{{', '.join(cmd)}}};",
            "    if (!body_act(body, b + l, cmd)) { running = true; continue; }",
            # the system stops here: its state as the step left it
            "    failed_at[l] = i + 1;",
            *(f"    y{k[0]}[{k[1:]} * B + b + l] = nb_at(y{k}, l);" for k in states),
            "  }",
            "  if (!running) break;",
            "}",
        ]
        return observe, act, decl, ["failed[b + l] = failed_at[l];"]

    def fits(self, yc: Tensor, yd: Tensor) -> bool:
        """Whether this compiled step runs the state ``(yc, yd)`` with the circuit's tensors as
        they are: the state's dtype and batch size (which decides the tensors held per system),
        the tensors' shapes and dtypes, and the values of the integers compiled in."""
        return self._fits(yc, self._tensors())

    def bind(self, yc: Tensor, yd: Tensor) -> bool:
        """:meth:`fits`, and where it does, the circuit's tensors read again (one replaced by
        another of the same shape and dtype is read from its new address): what a caller that
        steps call by call, its circuit's tensors free to change between calls, checks first."""
        current = self._tensors()
        versions = [b._version for b in current]
        same = all(new is old for new, old in zip(current, self._buffers, strict=True))
        # the same tensors, not written in place since the last check (a resize is a write):
        # their shapes, dtypes and integer values are as they were
        if same and versions == self._versions and yc.dtype == self.dtype and yc.shape[-1] == self.batch:
            return True
        if not self._fits(yc, current):
            return False
        if not same:
            if not all(b.is_contiguous() for b in current):
                return False
            self._buffers, self._pointers = current, [b.data_ptr() for b in current]
        self._versions = versions
        return True

    def twin(self) -> FusedStepper:
        """The same compiled step with result buffers of its own: for a second caller, whose calls
        may come between this one's (each caller's results stay valid until its next call but
        one), without tracing and compiling the step again."""
        other = copy.copy(self)
        other._results = None
        return other

    def _tensors(self) -> list[Tensor]:
        """The circuit's tensors the step reads, where they live now."""
        return [table[leaf] for table, leaf in self._tables]

    def _fits(self, yc: Tensor, current: list[Tensor]) -> bool:
        if yc.dtype != self.dtype or yc.shape[-1] != self.batch:
            return False
        if [(b.shape, b.dtype) for b in current] != self.buffer_specs:
            return False
        return all(torch.equal(current[k], v) for k, v in self.literals.items())

    def refresh(self) -> None:
        """Read the buffers' addresses again (the simulator does at the start of every run:
        ``circuit.to(dtype)`` may have replaced them; values changed in place need nothing)."""
        current = self._tensors()
        for buf, (shape, dtype), (_, leaf) in zip(current, self.buffer_specs, self._tables, strict=True):
            if buf.shape != shape or buf.dtype != dtype:
                raise FusionError(
                    f"buffer {leaf} is now {tuple(buf.shape)} {buf.dtype}, fused as {tuple(shape)} {dtype}"
                )
            if not buf.is_contiguous():
                raise FusionError(f"buffer {leaf} is not contiguous: the fused step reads it by address")
        # the tensors are kept, so that the addresses stay theirs
        self._buffers, self._pointers = current, [b.data_ptr() for b in current]
        self._versions = None  # the next bind checks them all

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
        t0: Tensor | float,
        n: Tensor | int,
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
            self._arrays = [None, None]
            self._spans = [(r[0].data_ptr(), r[0].data_ptr() + r[0].nbytes) for r in self._results]
        # write into the buffer the input does not live in (a caller may have replaced one of
        # yc and yd since the last call, or hold both from calls before)
        starts = (yc.data_ptr(), yd.data_ptr())
        where = [any(lo <= p < hi for p in starts) for lo, hi in self._spans]
        if all(where):
            yc, yd = yc.clone(), yd.clone()
        side = 1 if where[0] else 0
        state, (yc_out, yd_out), events, samples, finite, pointers, failed = self._results[side]
        torch.cat([yc.reshape(-1), yd.reshape(-1)], out=state)
        n, threads = int(n), self.threads
        if body is not None:
            if n % self.coupling.control_steps:
                raise ValueError(f"{n} steps are not whole control steps of {self.coupling.control_steps}")
            args = [state.data_ptr(), *pointers[:1], *self._pointers, *pointers[1:]]
            args += [body.observe, body.act, body.context, failed.data_ptr()]
            array = (ctypes.c_void_p * len(args))(*args)
            # the physics between the neural steps is the work: every thread gets plenty
            threads = min(batch, threads or body.threads or torch.get_num_threads())
        else:
            # the addresses of a side's buffers and the circuit's tensors, kept while they are
            # the same (a call that steps little pays for every microsecond)
            kept = self._arrays[side]
            if kept is None or kept[0] is not self._pointers:
                args = [state.data_ptr(), *pointers[:1], *self._pointers, *pointers[1:]]
                self._arrays[side] = kept = (self._pointers, (ctypes.c_void_p * len(args))(*args))
            array = kept[1]
            threads = torch.get_num_threads() if threads is None else threads
            # a thread is started per call: only where it gets enough work to pay for its start
            threads = max(1, min(threads, batch * n * self.statements // MIN_WORK_PER_THREAD))
        self.fn(batch, n, int(skip), float(t0), int(offset), threads, array)
        if body is not None:
            return yc_out, yd_out, events, samples, finite, failed
        return yc_out, yd_out, events, samples, finite


def _outputs(gm: torch.fx.GraphModule) -> list:
    return list(next(n for n in gm.graph.nodes if n.op == "output").args[0])
