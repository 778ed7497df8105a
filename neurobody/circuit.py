"""A circuit: named blocks wired by name, with a packed flat state for stepping.

The state is a TensorDict of batch size ``[B]`` nested by block name (``state["cpg", "x"]``).
For stepping it is packed into two flat tensors: ``yc`` ``[Dc, B]`` with the continuous state
ports (what an integrator advances) and ``yd`` ``[Dd, B]`` with the discrete ones (changed only by
discrete updates). Inside a step blocks see named ``[B, *shape]`` views of these tensors, so no
copy is made. The batch is the last, contiguous dimension of the flat tensors so that compiled
kernels loop over the batch innermost and vectorise: on the paper's circuit at B = 256 (inductor,
one thread) this ran at 0.61-0.65 of the numba loop's rate against 0.41-0.42 with the batch first.

Evaluation order: first every block's state-only outputs (``Port.feedthrough=False``), then the
feedthrough outputs block by block in a topological order computed once when the circuit is
built; a cycle among feedthrough outputs is an algebraic loop and an error.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import torch
import torch.fx.traceback as fx_traceback
from tensordict import TensorDict
from torch import Tensor, nn

from .block import Block, Event, Port, Transition

__all__ = ["Circuit", "WiringError", "PortRef", "parse_ref"]

Views = dict[str, dict[str, Tensor]]


class WiringError(ValueError):
    """A circuit's wiring is invalid; the message names the culprit."""


@dataclass(frozen=True)
class PortRef:
    """``block.port``."""

    block: str
    port: str

    def __str__(self) -> str:
        return f"{self.block}.{self.port}"


def parse_ref(ref: str | tuple[str, str] | PortRef) -> PortRef:
    """Parse ``"block.port"`` (or a ``(block, port)`` pair) into a :class:`PortRef`."""
    if isinstance(ref, PortRef):
        return ref
    if isinstance(ref, tuple):
        return PortRef(*ref)
    parts = str(ref).split(".")
    if len(parts) != 2 or not all(parts):
        raise WiringError(f"{ref!r} is not of the form 'block.port'")
    return PortRef(*parts)


class _Tagged:
    """While a step is traced with node metadata kept (the fused path does), the operations a
    block's method records carry ``meta["custom"]["block"]``, and an error raised in it gets the
    note ``in block '<name>'``, so that what cannot be fused names its block; otherwise nothing."""

    __slots__ = ("block", "inner")

    def __init__(self, block: str) -> None:
        self.block, self.inner = block, None

    def __enter__(self) -> None:
        if fx_traceback.has_preserved_node_meta():
            self.inner = fx_traceback.annotate({"block": self.block})
            self.inner.__enter__()

    def __exit__(self, kind, error, tb) -> None:
        if self.inner is None:
            return
        self.inner.__exit__(kind, error, tb)
        self.inner = None
        if isinstance(error, Exception) and not any("in block" in n for n in getattr(error, "__notes__", ())):
            error.add_note(f"in block {self.block!r}")


def batch_of(flat: Tensor) -> int:
    """The batch size of a flat state tensor ``[D, B]``."""
    return flat.shape[-1]


def _join(parts: list[Tensor], batch: int, dtype, device) -> Tensor:
    """Pack ``[B, size]`` parts into a flat tensor ``[D, B]``."""
    if not parts:
        return torch.zeros(0, batch, dtype=dtype, device=device)
    return torch.cat([p.t() for p in parts], dim=0)


@dataclass(frozen=True)
class _Slot:
    block: str
    port: str
    shape: tuple[int, ...]
    offset: int
    size: int


def _parse_wire(wire: str | tuple) -> tuple[PortRef, PortRef]:
    if isinstance(wire, str):
        if "->" not in wire:
            raise WiringError(f"wire {wire!r} must read 'src.port -> dst.port'")
        src, dst = (w.strip() for w in wire.split("->"))
        return parse_ref(src), parse_ref(dst)
    src, dst = wire
    return parse_ref(src), parse_ref(dst)


class Circuit(nn.Module):
    """Named blocks and the wires between them.

    Args:
        blocks: block name -> block.
        wires: ``"src.output -> dst.input"`` strings or ``(src, dst)`` pairs.
        constants: ``"dst.input"`` -> value (a float, a tensor of the port's shape, or
            ``[B, *shape]``) for inputs held constant.
        disconnected: inputs deliberately left unconnected; they read zero (section 4.4
            disconnects the CPGs' sensory input to hold a pattern fixed).

    Raises:
        WiringError: an unknown block or port, a shape mismatch, an input wired twice, an
            unconnected input, or an algebraic loop.
    """

    def __init__(
        self,
        blocks: Mapping[str, Block],
        wires: Iterable[str | tuple] = (),
        constants: Mapping[str, float | Tensor] | None = None,
        disconnected: Iterable[str] = (),
    ) -> None:
        super().__init__()
        for name, block in blocks.items():
            if not name.isidentifier():
                raise WiringError(f"block name {name!r} must be a Python identifier")
            if not isinstance(block, Block):
                raise WiringError(f"block {name!r} is a {type(block).__name__}, not a neurobody Block")
        self.blocks = nn.ModuleDict(dict(blocks))
        self._sources: dict[PortRef, PortRef] = {}
        self._constants: dict[PortRef, str] = {}
        self._disconnected: set[PortRef] = set()
        for wire in wires:
            src, dst = _parse_wire(wire)
            self._check_port(src, "output", f"wire {src} -> {dst}")
            self._check_port(dst, "input", f"wire {src} -> {dst}")
            s_shape = self._port(src, "output").shape
            d_shape = self._port(dst, "input").shape
            if s_shape != d_shape:
                raise WiringError(f"wire {src} -> {dst}: shape {s_shape} does not match {d_shape}")
            self._claim(dst)
            self._sources[dst] = src
        for i, (ref, value) in enumerate((constants or {}).items()):
            dst = parse_ref(ref)
            self._check_port(dst, "input", f"constant for {dst}")
            self._claim(dst)
            shape = self._port(dst, "input").shape
            t = torch.as_tensor(value, dtype=torch.float64)
            if t.shape != () and t.shape != shape and t.shape[1:] != shape:
                raise WiringError(f"constant for {dst} has shape {tuple(t.shape)}, expected {shape} or [B, *{shape}]")
            buffer = f"_const{i}"
            self.register_buffer(buffer, t)
            self._constants[dst] = buffer
        for ref in disconnected:
            dst = parse_ref(ref)
            self._check_port(dst, "input", f"disconnected input {dst}")
            self._claim(dst)
            self._disconnected.add(dst)
        missing = [
            str(PortRef(b, p.name))
            for b, block in self.blocks.items()
            for p in block.input_ports
            if PortRef(b, p.name) not in self._sources
            and PortRef(b, p.name) not in self._constants
            and PortRef(b, p.name) not in self._disconnected
        ]
        if missing:
            raise WiringError(
                f"unconnected input(s): {', '.join(missing)}; wire them, set a constant, or mark them disconnected"
            )
        self._layout()
        self._order = self._feedthrough_order()
        self._build_tables()

    def rewired(self, blocks: Mapping[str, Block] | None = None, wires: Iterable[str | tuple] = ()) -> Circuit:
        """A new circuit with ``blocks`` added and ``wires`` feeding their destination inputs in
        place of whatever fed them here (a wire, a constant or a disconnection); every other
        connection as here. The blocks are shared with this circuit (they hold parameters only).

        Raises:
            WiringError: a block name already taken, or any error of the new wiring.
        """
        added = dict(blocks or {})
        taken = sorted(set(added) & set(self.blocks))
        if taken:
            raise WiringError(f"block name(s) {', '.join(taken)} already in the circuit")
        new = [_parse_wire(w) for w in wires]
        replaced = {dst for _, dst in new}
        return Circuit(
            {**dict(self.blocks.items()), **added},
            [(src, dst) for dst, src in self._sources.items() if dst not in replaced] + new,
            constants={str(dst): getattr(self, buf) for dst, buf in self._constants.items() if dst not in replaced},
            disconnected=[str(dst) for dst in self._disconnected if dst not in replaced],
        )

    # -- construction helpers ------------------------------------------------------------------
    def _port(self, ref: PortRef, kind: str) -> Port:
        return self.blocks[ref.block].ports(kind)[ref.port]

    def _check_port(self, ref: PortRef, kind: str, where: str) -> None:
        if ref.block not in self.blocks:
            raise WiringError(f"{where}: no block {ref.block!r} (blocks: {', '.join(self.blocks)})")
        ports = self.blocks[ref.block].ports(kind)
        if ref.port not in ports:
            raise WiringError(
                f"{where}: block {ref.block!r} has no {kind} {ref.port!r} ({kind}s: {', '.join(ports) or 'none'})"
            )

    def _claim(self, dst: PortRef) -> None:
        if dst in self._sources or dst in self._constants or dst in self._disconnected:
            raise WiringError(f"input {dst} is connected more than once")

    def _layout(self) -> None:
        cont: list[_Slot] = []
        disc: list[_Slot] = []
        oc = od = 0
        for b, block in self.blocks.items():
            for p in block.state_ports:
                size = math.prod(p.shape)
                if p.discrete:
                    disc.append(_Slot(b, p.name, p.shape, od, size))
                    od += size
                else:
                    cont.append(_Slot(b, p.name, p.shape, oc, size))
                    oc += size
        self._cont, self._disc = cont, disc
        self.n_continuous, self.n_discrete = oc, od
        self._update_blocks = [b for b, block in self.blocks.items() if block.has_update]

    def _feedthrough_order(self) -> list[str]:
        """Blocks with feedthrough outputs, sources before the blocks that read them."""
        ft = {b for b, block in self.blocks.items() if any(p.feedthrough for p in block.output_ports)}
        deps: dict[str, set[str]] = {b: set() for b in ft}
        for dst, src in self._sources.items():
            if dst.block in ft and self._port(src, "output").feedthrough:
                deps[dst.block].add(src.block)
        order: list[str] = []
        state: dict[str, int] = {}

        def visit(b: str, path: list[str]) -> None:
            if state.get(b) == 2:
                return
            if state.get(b) == 1:
                cycle = path[path.index(b) :] + [b]
                raise WiringError(f"algebraic loop through feedthrough outputs: {' -> '.join(reversed(cycle))}")
            state[b] = 1
            for d in sorted(deps[b]):
                visit(d, path + [b])
            state[b] = 2
            order.append(b)

        for b in self.blocks:
            if b in ft:
                visit(b, [])
        return order

    # -- state ---------------------------------------------------------------------------------
    def initial_state(
        self, batch: int, dtype: torch.dtype = torch.float64, device: torch.device | str = "cpu"
    ) -> TensorDict:
        """The paper's initial state of every block for ``batch`` systems, as a TensorDict ``[B]``.

        States that start at their input's value (filters) are set from one evaluation of the
        circuit at the blocks' own initial states.
        """
        device = torch.device(device)
        self.to(dtype=dtype, device=device)
        self.check_batch(batch)
        raw = {b: block.initial_state(batch, dtype, device) for b, block in self.blocks.items()}
        self._check_state_shapes(raw, batch)
        yc, yd = self._pack_views(raw, batch, dtype, device)
        views = self.unpack(yc, yd)
        outputs = self.evaluate(views, yc)
        refined = {
            b: block.refine_initial_state(views[b], self.inputs_of(b, outputs, yc)) for b, block in self.blocks.items()
        }
        self._check_state_shapes(refined, batch)
        self.check_shapes(*self._pack_views(refined, batch, dtype, device))
        return TensorDict(
            {b: TensorDict(s, batch_size=[batch]) for b, s in refined.items() if s}, batch_size=[batch], device=device
        )

    def check_batch(self, batch: int) -> None:
        """Raise when a per-batch-element parameter or constant does not match ``batch``."""
        for b, block in self.blocks.items():
            for name, size in block.parameter_batch_sizes().items():
                if size not in (1, batch):
                    raise ValueError(f"parameter {b}.{name} has batch size {size}, but the state has batch {batch}")
        for ref, buf in self._constants.items():
            t = getattr(self, buf)
            if t.dim() > len(self._port(ref, "input").shape) and t.shape[0] not in (1, batch):
                raise ValueError(f"constant for {ref} has batch size {t.shape[0]}, but the state has batch {batch}")

    def requiring_grad(self) -> list[str]:
        """The parameters and buffers (names as in ``named_parameters`` / ``named_buffers``) that
        require a gradient: a circuit with any is stepped eagerly, where autograd follows it."""
        tensors = list(self.named_buffers()) + list(self.named_parameters())
        return [name for name, t in tensors if t.requires_grad]

    def per_system_buffers(self, batch: int) -> set[str]:
        """The buffers (names as in ``named_buffers``) that hold one value per system of a batch
        of ``batch``: blocks' per-batch parameters and constants given ``[B, *shape]``."""
        if batch == 1:
            return set()
        names = {
            f"blocks.{b}.{name}"
            for b, block in self.blocks.items()
            for name, size in block.parameter_batch_sizes().items()
            if size == batch
        }
        for ref, buf in self._constants.items():
            t = getattr(self, buf)
            if t.dim() > len(self._port(ref, "input").shape) and t.shape[0] == batch:
                names.add(buf)
        return names

    def _check_state_shapes(self, states: Mapping[str, Mapping[str, Tensor]], batch: int) -> None:
        for b, block in self.blocks.items():
            for p in block.state_ports:
                if p.name not in states[b]:
                    raise ValueError(f"block {b!r} gave no initial value for its state {p.name!r}")
                got = tuple(states[b][p.name].shape)
                if got != (batch, *p.shape):
                    raise ValueError(f"state {b}.{p.name} has shape {got}, expected {(batch, *p.shape)}")

    def pack(self, state: TensorDict) -> tuple[Tensor, Tensor]:
        """The flat ``(yc, yd)`` tensors of a state TensorDict."""
        batch = int(state.batch_size[0])
        # the leaves in one pass: a TensorDict's lookups cost microseconds each
        leaves = list(state.items(include_nested=True, leaves_only=True))
        if not leaves:
            raise ValueError("the state is empty: a circuit with no state port has nothing to integrate")
        blocks: dict[str, dict[str, Tensor]] = {b: {} for b in self.blocks}
        for key, value in leaves:
            if isinstance(key, tuple) and len(key) == 2 and key[0] in blocks:
                blocks[key[0]][key[1]] = value
        self._check_state_shapes(blocks, batch)
        return self._pack_views(blocks, batch, leaves[0][1].dtype, state.device)

    def _pack_views(self, state, batch: int, dtype, device) -> tuple[Tensor, Tensor]:
        def cat(slots: list[_Slot]) -> Tensor:
            if not slots:
                return _join([], batch, dtype, device)
            return _join([state[s.block][s.port].reshape(batch, s.size) for s in slots], batch, dtype, device)

        return cat(self._cont), cat(self._disc)

    def unpack(self, yc: Tensor, yd: Tensor) -> Views:
        """Named views ``{block: {port: [B, *shape]}}`` into the flat tensors (no copy)."""
        views: Views = {b: {} for b in self.blocks}
        batch = batch_of(yc)
        for slots, y in ((self._cont, yc), (self._disc, yd)):
            if slots:
                # columns of the transposed tensor: one view op per port (it runs at every RK4 stage)
                rows = y.t()
                for s in slots:
                    part = rows[:, s.offset] if not s.shape else rows[:, s.offset : s.offset + s.size]
                    views[s.block][s.port] = part if len(s.shape) < 2 else part.view(batch, *s.shape)
        return views

    def to_tensordict(self, yc: Tensor, yd: Tensor) -> TensorDict:
        """The state TensorDict (a copy) of flat tensors: its leaves are views of one copy of each."""
        batch = batch_of(yc)
        views = self.unpack(yc.clone(), yd.clone())
        # nested plain dicts: the TensorDict builds (and checks) the blocks' TensorDicts once
        return TensorDict(
            {b: s for b, s in views.items() if s},
            batch_size=[batch],
            device=yc.device,
        )

    # -- evaluation ----------------------------------------------------------------------------
    def _build_tables(self) -> None:
        """Resolve every input once (a wire, a constant or zero) so evaluation is plain lookups."""
        self._inputs: dict[str, list[tuple[str, int, str, str, tuple[int, ...]]]] = {}
        for b, block in self.blocks.items():
            rows = []
            for p in block.input_ports:
                ref = PortRef(b, p.name)
                if ref in self._sources:
                    src = self._sources[ref]
                    rows.append((p.name, 0, src.block, src.port, p.shape))
                elif ref in self._constants:
                    rows.append((p.name, 1, self._constants[ref], "", p.shape))
                else:
                    rows.append((p.name, 2, "", "", p.shape))
            self._inputs[b] = rows
        self._with_state_outputs = [
            b for b, block in self.blocks.items() if any(not p.feedthrough for p in block.output_ports)
        ]
        self._with_derivative = [
            b for b, block in self.blocks.items() if any(not p.discrete for p in block.state_ports)
        ]
        # what the discrete updates read: their inputs' sources and, through feedthrough outputs,
        # the sources of those, so a step evaluates only that much twice more
        needed: set[str] = set()
        todo = [b for b in self._update_blocks]
        while todo:
            for _, kind, src, _, _ in self._inputs[todo.pop()]:
                if kind == 0 and src not in needed:
                    needed.add(src)
                    if src in self._order:
                        todo.append(src)
        self._update_needs = needed

    def inputs_of(self, block: str, outputs: Mapping[str, Mapping[str, Tensor]], like: Tensor) -> dict[str, Tensor]:
        """The inputs of ``block`` given the outputs computed so far (``like`` gives the batch,
        dtype and device of constants and disconnected inputs)."""
        batch = batch_of(like)
        result: dict[str, Tensor] = {}
        for name, kind, a, b, shape in self._inputs[block]:
            if kind == 0:
                result[name] = outputs[a][b]
            elif kind == 1:
                result[name] = getattr(self, a).expand(batch, *shape)
            else:
                result[name] = like.new_zeros(()).expand(batch, *shape)
        return result

    def evaluate(self, views: Views, like: Tensor, only: set[str] | None = None) -> dict[str, dict[str, Tensor]]:
        """The outputs of every block (or of the blocks in ``only``) at the state ``views``."""
        outputs: dict[str, dict[str, Tensor]] = {b: {} for b in self.blocks}
        for b in self._with_state_outputs:
            if only is None or b in only:
                with _Tagged(b):
                    outputs[b] = dict(self.blocks[b].state_output(views[b]))
        for b in self._order:
            if only is None or b in only:
                with _Tagged(b):
                    outputs[b].update(self.blocks[b].output(views[b], self.inputs_of(b, outputs, like)))
        return outputs

    def derivative(self, yc: Tensor, yd: Tensor) -> Tensor:
        """d(yc)/dt: the packed derivative of the continuous state (one RHS evaluation)."""
        views = self.unpack(yc, yd)
        outputs = self.evaluate(views, yc)
        batch = batch_of(yc)
        per_block = {}
        for b in self._with_derivative:
            with _Tagged(b):
                per_block[b] = self.blocks[b].derivative(views[b], self.inputs_of(b, outputs, yc))
        if not self._cont:
            return torch.zeros_like(yc)
        return _join(
            [per_block[s.block][s.port].reshape(batch, s.size) for s in self._cont], batch, yc.dtype, yc.device
        )

    def check_shapes(self, yc: Tensor, yd: Tensor) -> None:
        """Evaluate once and check every output and derivative against its declared shape."""
        views = self.unpack(yc, yd)
        batch = batch_of(yc)
        outputs = self.evaluate(views, yc)
        for b, block in self.blocks.items():
            for p in block.output_ports:
                got = outputs[b].get(p.name)
                if got is None:
                    raise ValueError(f"block {b!r} did not compute its output {p.name!r}")
                if tuple(got.shape) != (batch, *p.shape):
                    raise ValueError(f"output {b}.{p.name} has shape {tuple(got.shape)}, declared {(batch, *p.shape)}")
            d = block.derivative(views[b], self.inputs_of(b, outputs, yc))
            for p in block.state_ports:
                if p.discrete:
                    continue
                if p.name not in d:
                    raise ValueError(f"block {b!r} gave no derivative for its state {p.name!r}")
                if tuple(d[p.name].shape) != (batch, *p.shape):
                    raise ValueError(
                        f"derivative of {b}.{p.name} has shape {tuple(d[p.name].shape)}, declared {(batch, *p.shape)}"
                    )

    def update(
        self, yc0: Tensor, yd0: Tensor, yc1: Tensor, yd1: Tensor, t: Tensor, dt: float
    ) -> tuple[Tensor, Tensor, dict[str, Event]]:
        """Run the discrete updates after a step from ``(yc0, yd0)`` at ``t`` to ``(yc1, yd1)``."""
        if not self._update_blocks:
            return yc1, yd1, {}
        before, after = self.unpack(yc0, yd0), self.unpack(yc1, yd1)
        out0 = self.evaluate(before, yc0, self._update_needs)
        out1 = self.evaluate(after, yc1, self._update_needs)
        batch = batch_of(yc0)
        changed: dict[str, dict[str, Tensor]] = {}
        events: dict[str, Event] = {}
        for b in self._update_blocks:
            with _Tagged(b):
                step = Transition(
                    before[b], after[b], self.inputs_of(b, out0, yc0), self.inputs_of(b, out1, yc1), t, dt
                )
                new, ev = self.blocks[b].update(step)
            if new:
                changed[b] = new
            for name, e in ev.items():
                events[f"{b}.{name}"] = e
        if not changed:
            return yc1, yd1, events

        def repack(slots: list[_Slot], y: Tensor) -> Tensor:
            if not any(s.block in changed and s.port in changed[s.block] for s in slots):
                return y
            parts = [
                (
                    changed[s.block][s.port]
                    if s.block in changed and s.port in changed[s.block]
                    else after[s.block][s.port]
                )
                for s in slots
            ]
            return _join([p.reshape(batch, -1) for p in parts], batch, y.dtype, y.device)

        return repack(self._cont, yc1), repack(self._disc, yd1), events

    def read(self, keys: Iterable[PortRef], yc: Tensor, yd: Tensor) -> dict[PortRef, Tensor]:
        """The values of state or output ports ``keys`` at ``(yc, yd)`` (state ports first)."""
        views = self.unpack(yc, yd)
        outputs = None
        result: dict[PortRef, Tensor] = {}
        for ref in keys:
            if ref.port in views.get(ref.block, {}):
                result[ref] = views[ref.block][ref.port]
            else:
                if outputs is None:
                    outputs = self.evaluate(views, yc)
                result[ref] = outputs[ref.block][ref.port]
        return result

    def assign(self, yc: Tensor, yd: Tensor, block: str, values: Mapping[str, Tensor]) -> tuple[Tensor, Tensor]:
        """New flat tensors with some state ports of ``block`` replaced (e.g. an external body's
        held outputs before a control step)."""
        batch = batch_of(yc)
        out = []
        for slots, y in ((self._cont, yc), (self._disc, yd)):
            mine = [s for s in slots if s.block == block and s.port in values]
            if mine:
                # a copy with the rows replaced: called every control step, so no split and join
                y = y.clone()
                for s in mine:
                    y[s.offset : s.offset + s.size] = values[s.port].reshape(batch, s.size).t().to(y)
            out.append(y)
        return out[0], out[1]

    def discrete_rows(self, block: str, ports: Sequence[str]) -> list[int]:
        """The rows of the flat discrete state ``yd`` that hold ``block``'s state ports ``ports``,
        in that order, each port's elements in order (where :meth:`assign` writes them)."""
        slots = {s.port: s for s in self._disc if s.block == block}
        missing = [p for p in ports if p not in slots]
        if missing:
            raise KeyError(f"block {block!r} has no discrete state port {missing[0]!r}")
        return [slots[p].offset + k for p in ports for k in range(slots[p].size)]

    def input_value(self, ref: PortRef, yc: Tensor, yd: Tensor) -> Tensor:
        """The value an input port ``ref`` reads at ``(yc, yd)`` (e.g. a held body's command)."""
        outputs = self.evaluate(self.unpack(yc, yd), yc)
        return self.inputs_of(ref.block, outputs, yc)[ref.port]

    def resolve(self, key: str | tuple[str, str] | PortRef) -> tuple[PortRef, tuple[int, ...]]:
        """Check a record key (a state or output port) and return it with its shape."""
        ref = parse_ref(key)
        if ref.block not in self.blocks:
            raise KeyError(f"no block {ref.block!r} to record (blocks: {', '.join(self.blocks)})")
        block = self.blocks[ref.block]
        for kind in ("state", "output"):
            if ref.port in block.ports(kind):
                return ref, block.ports(kind)[ref.port].shape
        names = sorted(set(block.ports("state")) | set(block.ports("output")))
        raise KeyError(f"block {ref.block!r} has no state or output {ref.port!r} (has: {', '.join(names)})")

    def locate_nonfinite(self, yc: Tensor, yd: Tensor) -> tuple[str, list[int]] | None:
        """The first state port holding NaN or Inf, and the batch elements affected."""
        for b, s in self.unpack(yc, yd).items():
            for k, v in s.items():
                bad = ~torch.isfinite(v.reshape(v.shape[0], -1)).all(dim=1)
                if bool(bad.any()):
                    return f"{b}.{k}", bad.nonzero().flatten().tolist()
        return None

    def describe(self) -> dict:
        """A JSON-able description of the blocks and wiring (saved beside a run)."""
        return {
            "blocks": {b: type(block).__name__ for b, block in self.blocks.items()},
            "wires": [f"{s} -> {d}" for d, s in self._sources.items()],
            "constants": [str(r) for r in self._constants],
            "disconnected": [str(r) for r in sorted(self._disconnected, key=str)],
        }
