"""The catalogue of faults and bad inputs (docs/errors.md): each row's message and what is kept on
disk. ``test_the_catalogue_names_existing_tests`` checks that every test the catalogue names exists."""

from __future__ import annotations

import argparse
import errno
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from bodies.massspring import MassSpring
from neurobody import Block, Circuit, Port, Simulator, WiringError
from neurobody import recording as recording_module
from neurobody.blocks import CPG, SAM, LandscapePerformance, LowPass
from neurobody.body import HeldBody
from neurobody.recording import Run, RunFolderError, read_meta, write_meta
from neurobody.versioning import RunMismatchError
from tests import run_in_subprocess as child
from tests.helpers import ROOT, CrossingCounter, Gain, Oscillator, assert_same_run, damaged_copy


class Misshapen(Block):
    """A block that breaks its own declarations in the way ``fault`` names."""

    def __init__(self, fault: str) -> None:
        super().__init__()
        self.fault = fault
        self.state_ports = (Port("s", (2,)),)
        self.output_ports = (Port("y", (2,), feedthrough=False),)

    def state_output(self, state):
        return {"y": state["s"][:, :1] if self.fault == "output" else state["s"]}

    def derivative(self, state, inputs):
        if self.fault == "no derivative":
            return {}
        return {"s": state["s"][:, :1] if self.fault == "derivative" else -state["s"]}

    def initial_state(self, batch, dtype, device):
        return {"s": torch.zeros(batch, 3 if self.fault == "initial" else 2, dtype=dtype, device=device)}


def _former_update() -> type[Block]:
    """A block class overriding ``update`` with the signature it had before :class:`Transition`."""

    class OldStyle(Block):
        has_update = True

        def update(self, before, after, inputs_before, inputs_after, t, dt):
            return {}, {}

    return OldStyle


def _misshapen(fault: str):
    """A circuit of one :class:`Misshapen` block, started (where the circuit checks the shapes)."""
    return lambda: Circuit({"m": Misshapen(fault)}).initial_state(2)


def _osc(**kw) -> Circuit:
    return Circuit({"osc": Oscillator(**kw)}, constants={"osc.f": 0.0})


def _sim(circuit: Circuit | None = None, **kw) -> Simulator:
    return Simulator(circuit or _osc(), **({"dt": 0.1, "progress": False} | kw))


def _run_state(state) -> None:
    _sim().run(state, 1.0)


def _mixed(kind: str) -> TensorDict:
    state = _osc().initial_state(1)
    if kind == "dtype":
        state["osc", "p"] = state["osc", "p"].float()
    elif kind == "integer":
        state = state.apply(lambda x: x.long())
    else:
        state = TensorDict({"osc": {"q": state["osc", "q"], "p": torch.zeros(1, 1, device="meta")}}, batch_size=[1])
    return state


def _wire(*wires, **kw):
    return lambda: Circuit({"osc": Oscillator(), "g": Gain(), "h": Gain()}, wires=wires, **kw)


#: id -> (what to call, the exception, a regex its message matches)
BAD_INPUT = {
    # wiring
    "wire from an unknown block": (
        _wire("nope.q -> osc.f", constants={"g.u": 0.0, "h.u": 0.0}),
        WiringError,
        r"wire nope\.q -> osc\.f: no block 'nope' \(blocks: osc, g, h\)",
    ),
    "wire from an unknown output": (
        _wire("osc.x -> g.u"),
        WiringError,
        r"block 'osc' has no output 'x' \(outputs: q\)",
    ),
    "wire into an unknown input": (_wire("osc.q -> g.v"), WiringError, r"block 'g' has no input 'v' \(inputs: u\)"),
    "wire shapes differ": (
        lambda: Circuit({"osc": Oscillator(), "g": Gain(2)}, wires=["osc.q -> g.u"], constants={"osc.f": 0.0}),
        WiringError,
        r"wire osc\.q -> g\.u: shape \(1,\) does not match \(2,\)",
    ),
    "input wired twice": (
        lambda: Circuit({"osc": Oscillator()}, constants={"osc.f": 0.0}, disconnected=["osc.f"]),
        WiringError,
        r"input osc\.f is connected more than once",
    ),
    "input left unconnected": (
        lambda: Circuit({"osc": Oscillator()}),
        WiringError,
        r"unconnected input\(s\): osc\.f; wire them, set a constant, or mark them disconnected",
    ),
    "algebraic loop": (
        _wire("g.y -> h.u", "h.y -> g.u", constants={"osc.f": 0.0}),
        WiringError,
        r"algebraic loop through feedthrough outputs: (g -> h -> g|h -> g -> h)",
    ),
    "wire without an arrow": (
        _wire("osc.q => g.u"),
        WiringError,
        r"wire 'osc\.q => g\.u' must read 'src\.port -> dst\.port'",
    ),
    "port reference without a port": (_wire("osc -> g.u"), WiringError, r"'osc' is not of the form 'block\.port'"),
    "block name not an identifier": (
        lambda: Circuit({"my osc": Oscillator()}, constants={"my osc.f": 0.0}),
        WiringError,
        r"block name 'my osc' must be a Python identifier",
    ),
    "block that is not a Block": (
        lambda: Circuit({"lin": torch.nn.Linear(1, 1)}),
        WiringError,
        r"block 'lin' is a Linear, not a neurobody Block",
    ),
    "constant of the wrong shape": (
        lambda: Circuit({"osc": Oscillator()}, constants={"osc.f": torch.zeros(3)}),
        WiringError,
        r"constant for osc\.f has shape \(3,\), expected \(1,\) or \[B, \*\(1,\)\]",
    ),
    # shapes a block computes
    "port of empty shape": (lambda: Port("x", ()), ValueError, r"port 'x': shape \(\) must be non-empty and positive"),
    "output of the wrong shape": (
        _misshapen("output"),
        ValueError,
        r"output m\.y has shape \(2, 1\), declared \(2, 2\)",
    ),
    "derivative of the wrong shape": (
        _misshapen("derivative"),
        ValueError,
        r"derivative of m\.s has shape \(2, 1\), declared \(2, 2\)",
    ),
    "derivative missing": (
        _misshapen("no derivative"),
        ValueError,
        r"block 'm' gave no derivative for its state 's'",
    ),
    "initial state of the wrong shape": (
        _misshapen("initial"),
        ValueError,
        r"state m\.s has shape \(2, 3\), expected \(2, 2\)",
    ),
    "update of the former signature": (
        _former_update,
        TypeError,
        r"OldStyle\.update\(self, before, after, inputs_before, inputs_after, t, dt\) must be"
        r" update\(self, step: Transition\)",
    ),
    "record key unknown": (lambda: _sim(record=["osc.z"]), KeyError, r"block 'osc' has no state or output 'z'"),
    # parameters
    "parameter NaN": (lambda: Oscillator(omega=math.nan), ValueError, r"parameter 'omega' must be finite, got nan"),
    "parameter infinite": (lambda: CPG(3, a=math.inf), ValueError, r"parameter 'a' must be finite, got inf"),
    "parameter NaN in one batch element": (
        lambda: CPG(3, delta=torch.tensor([0.01, math.nan], dtype=torch.float64)),
        ValueError,
        r"parameter 'delta' must be finite, got \[0\.01, nan\]",
    ),
    "time constant negative": (lambda: LowPass(2, tau=-1.0), ValueError, r"tau must be > 0, got -1\.0"),
    "time constant NaN": (lambda: SAM(3, tau_h=math.nan), ValueError, r"tau_h must be > 0, got nan"),
    "time constant zero in one batch element": (
        lambda: CPG(3, tau=torch.tensor([1.0, 0.0])),
        ValueError,
        r"tau must be > 0, got \[1\.0, 0\.0\]",
    ),
    "parameter not a number": (
        lambda: CPG(3, a="fast"),
        ValueError,
        r"parameter 'a' must be a real number or tensor, got 'fast'",
    ),
    "parameter of the wrong shape": (
        lambda: CPG(3, a=torch.ones(1, 2)),
        ValueError,
        r"parameter 'a' has shape \(1, 2\): expected a scalar, \[B\] or \[B, 3\]",
    ),
    "parameter batch size differs from the state's": (
        lambda: _osc(omega=torch.tensor([1.0, 2.0, 3.0])).initial_state(2),
        ValueError,
        r"parameter osc\.omega has batch size 3, but the state has batch 2",
    ),
    "constant batch size differs from the state's": (
        lambda: Circuit({"osc": Oscillator()}, constants={"osc.f": torch.zeros(3, 1)}).initial_state(2),
        ValueError,
        r"constant for osc\.f has batch size 3, but the state has batch 2",
    ),
    "landscape centre NaN": (
        lambda: LandscapePerformance(centers=((math.nan, 0.0),), heights=(1.0,)),
        ValueError,
        r"centers and heights must be finite",
    ),
    # the state a run starts from
    "state of mixed dtypes": (
        lambda: _run_state(_mixed("dtype")),
        ValueError,
        r"one floating dtype on one device, got osc\.q: torch\.float64 on cpu, osc\.p: torch\.float32 on cpu",
    ),
    "state of integers": (lambda: _run_state(_mixed("integer")), ValueError, r"one floating dtype.*torch\.int64"),
    "state on mixed devices": (lambda: _run_state(_mixed("device")), ValueError, r"one floating dtype.*on meta"),
    "state not a TensorDict": (
        lambda: _run_state({"osc": {}}),
        ValueError,
        r"the state must be a TensorDict of batch size \[B\], got dict",
    ),
    # the simulator's arguments
    "integrator unknown": (
        lambda: _sim(method="rk45"),
        ValueError,
        r"unknown integrator 'rk45'; choose one of rk4, euler",
    ),
    "dt zero": (lambda: _sim(dt=0.0), ValueError, r"dt must be > 0, got 0\.0"),
    "dt negative": (lambda: _sim(dt=-0.01), ValueError, r"dt must be > 0, got -0\.01"),
    "dt NaN": (lambda: _sim(dt=math.nan), ValueError, r"dt must be > 0, got nan"),
    "every below 1": (lambda: _sim(every=0), ValueError, r"every and chunk must be >= 1, got every=0"),
    "chunk below 1": (lambda: _sim(chunk=0), ValueError, r"every and chunk must be >= 1, got every=1, chunk=0"),
    "event slots below 1": (
        lambda: _sim(stepping="loop", event_slots=0),
        ValueError,
        r"event_slots must be >= 1, got 0",
    ),
    "fused threads below 1": (lambda: _sim(stepping="fused", threads=0), ValueError, r"threads must be >= 1, got 0"),
    "checkpoint interval negative": (
        lambda: _sim(checkpoint_seconds=-1.0),
        ValueError,
        r"checkpoint_seconds must be >= 0, got -1\.0",
    ),
    "duration negative": (
        lambda: _sim().run(_osc().initial_state(1), -1.0),
        ValueError,
        r"duration must be >= 0, got -1\.0",
    ),
    "duration infinite": (
        lambda: _sim().run(_osc().initial_state(1), math.inf),
        ValueError,
        r"duration must be >= 0, got inf",
    ),
    "start time NaN": (
        lambda: _sim().run(_osc().initial_state(1), 1.0, t0=math.nan),
        ValueError,
        r"t0 must be finite, got nan",
    ),
    "co-simulation without a held body": (
        lambda: _sim(body=object(), control_steps=1),
        ValueError,
        r"co-simulation needs a HeldBody block named 'body' in the circuit",
    ),
    # bodies
    "body with too few muscles": (
        lambda: MassSpring(1),
        ValueError,
        r"a body needs at least 2 muscles, got n_muscles=1",
    ),
}


@pytest.mark.parametrize("case", list(BAD_INPUT))
def test_bad_input(case):
    make, error, message = BAD_INPUT[case]
    with pytest.raises(error, match=message) as info:
        make()
    assert type(info.value) is error


def test_float32_state_runs_with_the_parameters_cast():
    """A float32 state and float64 parameters: the parameters follow the state (no mixed arithmetic)."""
    circuit = _osc(omega=torch.tensor([1.0, 2.0], dtype=torch.float64))
    run = _sim(circuit, dt=0.01, record=["osc.q"], every=100).run(circuit.initial_state(2, dtype=torch.float32), 1.0)
    assert run.records["osc", "q"].dtype == run.state["osc", "p"].dtype == circuit.blocks["osc"].omega.dtype
    assert run.records["osc", "q"].dtype == torch.float32


# -- run folders ----------------------------------------------------------------------------------


def _interrupt(sim: Simulator, folder: Path, at_chunk: int = 8, state=None) -> None:
    """Run the crash circuit into ``folder`` and press Ctrl-C before chunk ``at_chunk``."""
    real, calls = sim.strategy.advance_chunk, [0]

    def chunk(*args):
        calls[0] += 1
        if calls[0] == at_chunk:
            raise KeyboardInterrupt
        return real(*args)

    sim.strategy.advance_chunk = chunk
    with pytest.raises(KeyboardInterrupt):
        sim.run(sim.circuit.initial_state(3) if state is None else state, child.STEPS * child.DT, out_dir=folder)
    sim.strategy.advance_chunk = real


def test_output_folder_not_empty(tmp_path):
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "notes.txt").write_text("mine")
    with pytest.raises(FileExistsError, match=r"run folder .*run is not empty; choose a new one .*Simulator\.resume"):
        child.crash_run(tmp_path / "run")
    assert [p.name for p in (tmp_path / "run").iterdir()] == ["notes.txt"]


def test_output_folder_read_only(tmp_path, monkeypatch):
    # root ignores permission bits, so the refusal a read-only folder gives is what mkdir raises
    def refuse(self, *args, **kwargs):
        raise PermissionError(errno.EACCES, "Permission denied", str(self))

    monkeypatch.setattr(Path, "mkdir", refuse)
    with pytest.raises(PermissionError, match=r"cannot create the run folder .*run: Permission denied"):
        child.crash_run(tmp_path / "run")


def test_disk_full_keeps_the_last_checkpoint(whole, tmp_path, monkeypatch):
    """The events writer raises ENOSPC from its third write on (after writing a few bytes, as a
    full disk does); the run stops naming the folder and the checkpoint it keeps, and once there
    is space again the run resumes to the uninterrupted result."""
    real, calls = recording_module._write_at, [0]

    def full_disk(path, offset, data):
        calls[0] += 1
        if calls[0] >= 3:
            real(path, offset, data[:5])
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, offset, data)

    monkeypatch.setattr(recording_module, "_write_at", full_disk)
    with pytest.raises(OSError, match=r"saving the run in .* failed \(No space left on device\); its last") as info:
        child.crash_run(tmp_path / "run")
    assert info.value.errno == errno.ENOSPC
    kept = re.search(r"checkpoint \(t=([0-9.]+), step (\d+)\) is kept", str(info.value))
    monkeypatch.undo()
    saved = Run.load(tmp_path / "run")
    assert not saved.complete and saved.steps == int(kept.group(2)) and 0 < saved.steps < child.STEPS
    assert_same_run(child.crash_simulator().resume(tmp_path / "run"), whole)


def test_ctrl_c_keeps_everything_and_resumes(whole, tmp_path):
    sim = child.crash_simulator(checkpoint_seconds=3600.0)
    _interrupt(sim, tmp_path / "run", at_chunk=8)
    saved = Run.load(tmp_path / "run")
    assert not saved.complete and saved.steps == 7 * sim.chunk  # nothing lost: saved at the interruption
    assert_same_run(child.crash_simulator().resume(tmp_path / "run"), whole)


def test_resume_of_a_complete_run_returns_it(whole):
    assert_same_run(child.crash_simulator().resume(whole.path), whole)


def test_resume_keeps_the_dtype(tmp_path):
    sim = child.crash_simulator()
    state32 = sim.circuit.initial_state(3, dtype=torch.float32)
    reference = sim.run(state32, child.STEPS * child.DT, out_dir=tmp_path / "whole")
    _interrupt(child.crash_simulator(), tmp_path / "run", state=state32)
    resumed = child.crash_simulator().resume(tmp_path / "run")
    assert resumed.records["osc", "q"].dtype == torch.float32 and resumed.meta["dtype"] == "torch.float32"
    assert_same_run(resumed, reference)


def test_resume_of_a_cosimulated_run_is_refused_without_a_body_state(tmp_path):
    """A run that saved no body state (none had one, or the body has no get_state) cannot be
    continued by a co-simulation: its body would start from the wrong state."""
    _interrupt(child.crash_simulator(), tmp_path / "run")
    circuit = Circuit({"body": HeldBody(2)}, disconnected=["body.command"])
    sim = Simulator(circuit, dt=0.01, body=object(), control_steps=1, progress=False)
    with pytest.raises(
        ValueError, match=r"saved no body state, and this simulator has a body \(object has no get_state"
    ):
        sim.resume(tmp_path / "run")


def _other_circuit(change: str) -> Simulator:
    omega = torch.tensor([1.0, 2.0, 7.0], dtype=torch.float64)
    blocks = {"osc": Oscillator(omega=omega * (1.5 if change == "parameter" else 1.0)), "count": CrossingCounter()}
    wires = ["osc.q -> count.u"]
    if change == "structure":
        blocks["g"] = Gain()
        wires.append("osc.q -> g.u")
    circuit = Circuit(blocks, wires=wires, constants={"osc.f": 0.0})
    return Simulator(circuit, dt=child.DT, record=["osc.q", "count.count"], every=child.EVERY, chunk=child.CHUNK)


def _edit_meta(folder: Path, **changes) -> None:
    """Change the saved meta as another version or configuration would have written it (with
    its CRC-32 made anew, so that only the change is seen)."""
    write_meta(folder, read_meta(folder) | changes)


#: id -> (the simulator that resumes, an edit of the saved meta, a regex the refusal matches)
MISMATCH = {
    "circuit parameters differ": (lambda: _other_circuit("parameter"), {}, r"circuit_hash: saved '[0-9a-f]+', now"),
    "circuit structure differs": (lambda: _other_circuit("structure"), {}, r"circuit: saved .*circuit_hash: saved"),
    "dt differs": (
        lambda: Simulator(_other_circuit("").circuit, dt=0.1, record=["osc.q", "count.count"], every=10, chunk=5),
        {},
        r"dt: saved 0\.05, now 0\.1",
    ),
    "recorded keys differ": (
        lambda: Simulator(_other_circuit("").circuit, dt=child.DT, record=["osc.q"], every=10, chunk=5),
        {},
        r"record: saved \['osc\.q', 'count\.count'\], now \['osc\.q'\]",
    ),
    "sampling differs": (
        lambda: Simulator(_other_circuit("").circuit, dt=child.DT, record=["osc.q", "count.count"], every=5, chunk=5),
        {},
        r"every: saved 10, now 5",
    ),
    "torch version differs": (child.crash_simulator, {"torch": "2.0.0"}, r"torch: saved '2\.0\.0', now '"),
    "neurobody version differs": (
        child.crash_simulator,
        {"neurobody": "0.0.1"},
        r"written by another neurobody \(neurobody: saved '0\.0\.1', now '0\.1\.0'\); pass allow_mismatch=True",
    ),
    "later format": (child.crash_simulator, {"format": 99}, r"run format 99; this neurobody reads formats up to 3"),
}


@pytest.mark.parametrize("case", list(MISMATCH))
def test_resume_mismatch(case, tmp_path):
    make, edit, message = MISMATCH[case]
    _interrupt(child.crash_simulator(), tmp_path / "run")
    _edit_meta(tmp_path / "run", **edit)
    before = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    with pytest.raises(RunMismatchError, match=message):
        make().resume(tmp_path / "run")
    assert sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*")) == before  # nothing touched


def test_resume_mismatch_allowed_goes_on(whole, tmp_path):
    _interrupt(child.crash_simulator(), tmp_path / "run")
    _edit_meta(tmp_path / "run", torch="2.0.0")
    assert_same_run(child.crash_simulator().resume(tmp_path / "run", allow_mismatch=True), whole)


def test_format_1_run_loads_when_allowed(whole, tmp_path):
    """A run folder from before versioned runs (its state in ``state/``, no counts or checksums)."""
    folder = tmp_path / "old"
    shutil.copytree(whole.path, folder)
    meta = json.loads((folder / "meta.json").read_text())
    (folder / "states.bin").unlink()
    whole.state.memmap(prefix=str(folder / "state"))
    new_keys = ("format", "neurobody", "checkpoint", "chunks", "state_layout", "state_row_bytes", "event_rows")
    for key in (*new_keys, "fsync", "meta_crc32", "records_bytes"):
        del meta[key]
    (folder / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(RunMismatchError, match=r"format: saved None, now 3; neurobody: saved None"):
        Run.load(folder)
    assert_same_run(Run.load(folder, allow_mismatch=True), whole)


def test_a_study_resumes_with_the_options_it_was_started_with(tmp_path):
    """``--resume RUN`` (the robot recipes') takes the options saved in RUN, and no others."""
    from neurobody.experiments.runs import new_study, parse_resumable

    def parser() -> argparse.ArgumentParser:
        p = argparse.ArgumentParser()
        p.add_argument("--out", type=Path)
        p.add_argument("--seeds", type=int, default=8)
        return p

    args, resume = parse_resumable(parser(), ["--out", str(tmp_path / "study"), "--seeds", "4"])
    new_study(args.out, args, resume)
    args, resume = parse_resumable(parser(), ["--resume", str(tmp_path / "study")])
    assert resume and args.out == tmp_path / "study" and args.seeds == 4
    new_study(args.out, args, resume)  # its own folder: not refused
    with pytest.raises(SystemExit):
        parse_resumable(parser(), ["--resume", str(tmp_path / "study"), "--seeds", "2"])
    with pytest.raises(SystemExit):
        parse_resumable(parser(), ["--resume", str(tmp_path)])  # no arguments.json there


# -- damaged and foreign folders --------------------------------------------------------------------


def _first(folder: Path, pattern: str) -> Path:
    return sorted(folder.glob(pattern))[0]


def _truncate(path: Path, keep: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep)])


def _flip(path: Path, at: int = 24) -> None:
    data = bytearray(path.read_bytes())
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))


#: id -> (the damage, a regex the refusal matches)
DAMAGE = {
    "records file truncated": (
        lambda f: _truncate(f / "records" / "osc" / "q.memmap"),
        r"records/osc/q\.memmap is truncated or corrupted: \d+ bytes, expected \d+ bytes",
    ),
    "records file missing": (
        lambda f: (f / "records" / "osc" / "q.memmap").unlink(),
        r"q\.memmap is truncated or corrupted: missing",
    ),
    "events file missing": (lambda f: (f / "events" / "count.up.f64").unlink(), r"count\.up\.f64 is missing"),
    "first state row corrupted": (
        lambda f: _flip(f / "states.bin", at=3),
        r"states\.bin is corrupted: the chunk of checkpoint 0 \(t=0, step 0\) fails its CRC-32; no checkpoint before",
    ),
    "states file missing": (lambda f: (f / "states.bin").unlink(), r"states\.bin is missing"),
    "meta.json truncated": (lambda f: _truncate(f / "meta.json"), r"meta\.json is corrupted \(not JSON"),
    "meta.json with a changed digit": (
        lambda f: (f / "meta.json").write_text((f / "meta.json").read_text().replace('"steps": 400', '"steps": 401')),
        r"meta\.json is corrupted: its content fails its CRC-32",
    ),
    "meta.json of something else": (
        lambda f: (f / "meta.json").write_text('{"name": "a notebook"}'),
        r"meta\.json is not a run's meta: it lacks samples, t, steps, complete, events",
    ),
    "folder without meta.json": (lambda f: (f / "meta.json").unlink(), r"is not a run folder: it has no meta\.json"),
    "a file, not a folder": (
        lambda f: (shutil.rmtree(f), f.write_text("x")),
        r"is not a run folder: not a folder",
    ),
    "no such folder": (lambda f: shutil.rmtree(f), r"is not a run folder: no such folder"),
}


@pytest.mark.parametrize("case", list(DAMAGE))
def test_damaged_run_folder(case, whole, tmp_path):
    damage, message = DAMAGE[case]
    folder = damaged_copy(whole, tmp_path / "run", damage)
    with pytest.raises(RunFolderError, match=message):
        Run.load(folder)
    with pytest.raises(RunFolderError, match=message):
        child.crash_simulator().resume(folder)


def test_events_past_the_last_checkpoint_are_ignored(whole, tmp_path):
    """Rows appended after the meta was written (a crash between the two) are not read."""
    folder = tmp_path / "run"
    shutil.copytree(whole.path, folder)
    with open(folder / "events" / "count.up.f64", "ab") as f:
        f.write(np.ones(7, dtype=np.float64).tobytes())
    assert_same_run(Run.load(folder), whole)


# -- the catalogue ----------------------------------------------------------------------------------


def test_the_catalogue_names_existing_tests():
    """Every test docs/errors.md names exists (a parametrized one with that case), and there are
    at least 30 rows."""
    text = (ROOT / "docs" / "errors.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| ") and "`tests/" in line]
    assert len(rows) >= 30
    for row in rows:
        for file, name, case in re.findall(r"`(tests/[\w/]+\.py)::(\w+)(?:\[([^\]]+)\])?`", row):
            source = (ROOT / file).read_text()
            assert re.search(rf"^(async )?def {name}\(", source, re.MULTILINE), f"{file}::{name}"
            if case:
                assert f'"{case}"' in source or f"'{case}'" in source, f"{file}::{name}[{case}]"
