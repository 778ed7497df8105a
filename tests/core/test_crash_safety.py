"""Crash-safe run folders: a streamed run killed with SIGKILL at any moment loads as a consistent
run (records, events and state at one checkpoint), and resuming it gives the uninterrupted run
bit for bit (CPU), a fused MuJoCo co-simulation too; a byte changed in, or a cut through, any
record, event or state file is found by its chunk's CRC-32, named, and the run loads at the last
good checkpoint and resumes from it. The kills are placed by progress, never by wall time: the
child process kills itself at its recorder's K-th write (K drawn at random from the writes such
a run makes), or the parent kills it once the run's meta reports a given step."""

from __future__ import annotations

import os
import random
import re
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from neurobody.recording import Run, RunDamagedWarning, RunFolderError, read_meta
from tests import run_in_subprocess as child
from tests.helpers import ROOT, assert_same_run, damaged_copy

#: the seed of the kill points (printed by a failure, so a failing draw can be replayed)
SEED = 20151


def _start(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "tests.run_in_subprocess", *args], cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True
    )


def _assert_consistent(saved: Run) -> None:
    """Records, events and state belong to one time: the checkpoint's."""
    assert not saved.complete
    assert saved.t == saved.meta["t0"] + saved.steps * child.DT
    assert saved.records.shape[1] == saved.steps // child.EVERY + 1
    assert torch.equal(
        saved.records["time"][0], torch.arange(saved.records.shape[1], dtype=torch.float64) * child.EVERY * child.DT
    )
    # the counters' state counts exactly the events logged up to the checkpoint, and the last
    # sample (at or before it) no more
    count = saved.state["count", "count"][:, 0]
    for b in range(3):
        ev = saved.events["count.up"].of(b)
        assert len(ev) == int(count[b])
        assert bool((ev.time <= saved.t).all())
        assert float(saved.records["count", "count"][b, -1, 0]) <= int(count[b])


def _resume_and_compare(folder: Path, whole: Run) -> None:
    saved = Run.load(folder)
    _assert_consistent(saved)
    resumed = child.crash_simulator().resume(folder)
    assert_same_run(resumed, whole)
    assert_same_run(Run.load(folder), whole)


def _writes_of_a_run(tmp_path: Path) -> int:
    with pytest.MonkeyPatch.context() as m:
        calls = child.count_writes(patch=m.setattr)
        child.crash_run(tmp_path / "counted")
    return calls[0]


@pytest.mark.slow
def test_sigkill_at_random_writes_loses_at_most_a_checkpoint_and_resumes_exactly(whole, tmp_path):
    """Writes 1 and 2 (sample 0, the first meta) come before the folder is a run: a kill in the
    middle of write 2 leaves a folder that says it is not a run yet (no meta.json)."""
    total = _writes_of_a_run(tmp_path)
    draws = sorted(random.Random(SEED).sample(range(3, total + 1), 3))
    procs = {k: _start("crash", str(tmp_path / f"kill{k}"), "--kill-at", str(k)) for k in [2, *draws]}
    for k, proc in procs.items():
        _, err = proc.communicate(timeout=120)
        assert proc.returncode == -signal.SIGKILL, f"kill at write {k} of {total}: rc {proc.returncode}\n{err}"
    with pytest.raises(RunFolderError, match="has no meta.json"):
        Run.load(tmp_path / "kill2")
    for k in draws:
        _resume_and_compare(tmp_path / f"kill{k}", whole)


@pytest.mark.slow
def test_sigkill_from_outside_at_a_given_step(tmp_path):
    """The parent kills the child at whatever instruction it is at once its meta reports step
    ``target``: a long run, so that the kill lands well before its end even on a busy machine."""
    steps, target = 20 * child.STEPS, 2 * child.STEPS
    folder = tmp_path / "run"
    proc = _start("crash", str(folder), "--steps", str(steps))
    try:
        while proc.poll() is None:
            if (folder / "meta.json").exists() and read_meta(folder)["steps"] >= target:
                proc.kill()
                break
            time.sleep(0.02)
    finally:
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == -signal.SIGKILL, err
    saved = Run.load(folder)
    _assert_consistent(saved)
    assert target <= saved.steps < steps
    # checkpoints do not change the result: the resumed run and the reference save none until their end
    sim = child.crash_simulator(checkpoint_seconds=3600.0)
    resumed = sim.resume(folder)
    again = sim.run(sim.circuit.initial_state(3), steps * child.DT, out_dir=tmp_path / "whole")
    assert_same_run(resumed, again)


def _flip_late(path: Path, back: int) -> None:
    """Change one byte ``back`` bytes before the end of ``path`` (in a late checkpoint's chunk)."""
    data = bytearray(path.read_bytes())
    data[len(data) - back] ^= 0x01
    path.write_bytes(bytes(data))


def _cut(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


#: id -> (the damage, the file it names); the records' osc.q is [3, 41, 1] float64: 4 bytes
#: before batch 0's end is its last sample, in the last chunk
DAMAGED_CHUNKS = {
    "records byte changed": (lambda f: _flip_late(f / "records/osc/q.memmap", 2 * 41 * 8 + 4), "records/osc/q.memmap"),
    "events byte changed": (lambda f: _flip_late(f / "events/count.up.f64", 4), "events/count.up.f64"),
    "state byte changed": (lambda f: _flip_late(f / "states.bin", 4), "states.bin"),
    "events file cut": (lambda f: _cut(f / "events/count.up.f64"), "events/count.up.f64"),
    "states file cut": (lambda f: _cut(f / "states.bin"), "states.bin"),
}


@pytest.mark.parametrize("case", list(DAMAGED_CHUNKS))
def test_a_damaged_chunk_is_named_and_the_run_resumes_from_the_last_good_checkpoint(case, whole, tmp_path):
    damage, file = DAMAGED_CHUNKS[case]
    folder = damaged_copy(whole, tmp_path / "run", damage)
    named = rf"{re.escape(file)} is (corrupted|truncated): the chunk of checkpoint (\d+) \(t=[0-9.]+, step \d+\)"
    with pytest.warns(RunDamagedWarning, match=named) as caught:
        saved = Run.load(folder)
    bad = int(re.search(named, str(caught[0].message)).group(2))
    assert saved.meta["checkpoint"] == bad - 1 and saved.meta["damaged"]
    _assert_consistent(saved)
    with pytest.warns(RunDamagedWarning, match=named):
        resumed = child.crash_simulator().resume(folder)
    assert_same_run(resumed, whole)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RunDamagedWarning)  # rewritten whole: nothing damaged now
        assert_same_run(Run.load(folder), whole)


def test_a_cut_records_file_is_named(whole, tmp_path):
    """Records are preallocated: a shorter file is refused by its size (mapped, it would read zeros)."""
    folder = tmp_path / "run"
    shutil.copytree(whole.path, folder)
    _cut(folder / "records/osc/q.memmap")
    with pytest.raises(RunFolderError, match=r"records/osc/q\.memmap is truncated or corrupted: \d+ bytes, expected"):
        Run.load(folder)


@pytest.mark.slow
@pytest.mark.parametrize("robot, fused", [("swimmer", True), ("quadruped", False)])
def test_a_robot_run_killed_at_random_resumes_bit_for_bit(robot, fused, tmp_path):
    """A co-simulated robot (ROBOT_BATCH copies; the swimmer with MuJoCo inside the fused loop,
    the quadruped stepped eagerly, the body advanced between chunks; each with a limb weakened
    half way): killed with SIGKILL at random writes, its folder resumes, the body put back from
    the checkpoint's MuJoCo state (the damage schedule following its time), to the records,
    events, neural state and MuJoCo state of the run never interrupted."""
    with pytest.MonkeyPatch.context() as m:
        calls = child.count_writes(patch=m.setattr)
        whole = child.robot_run(robot, tmp_path / "whole", fused)
    draws = sorted(random.Random(SEED).sample(range(3, calls[0] + 1), 2))
    flags = ["--robot", robot] + ([] if fused else ["--eager"])
    procs = {k: _start("robot", str(tmp_path / f"kill{k}"), *flags, "--kill-at", str(k)) for k in draws}
    for k, proc in procs.items():
        _, err = proc.communicate(timeout=300)
        assert proc.returncode == -signal.SIGKILL, f"kill at write {k} of {calls[0]}: rc {proc.returncode}\n{err}"
    for k in draws:
        saved = Run.load(tmp_path / f"kill{k}")
        assert not saved.complete and saved.body_state is not None, k
        sim = child.robot_simulator(robot, fused)
        resumed = sim.resume(tmp_path / f"kill{k}")
        assert_same_run(resumed, whole)
        assert torch.equal(resumed.body_state, whole.body_state), k
        np.testing.assert_array_equal(sim.body.get_state(), whole.body_state.numpy())


@pytest.mark.slow
def test_a_killed_robot_exploration_goes_on_where_it_stopped(tmp_path):
    """The robot recipes' exploration (in segments, each its own run folder, as ``--resume RUN``
    finds them): killed with SIGKILL at a random write and called again on its folder, it gives
    the records and the replay checkpoints (neural and MuJoCo state) of the exploration never
    interrupted."""
    _, records, checkpoints = child.recipe_exploration(None)
    with pytest.MonkeyPatch.context() as m:
        calls = child.count_writes(patch=m.setattr)
        child.recipe_exploration(tmp_path / "counted")
    k = random.Random(SEED).randrange(3, calls[0] + 1)
    proc = _start("explore", str(tmp_path / "killed"), "--kill-at", str(k))
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == -signal.SIGKILL, f"kill at write {k} of {calls[0]}: rc {proc.returncode}\n{err}"
    _, again, resumed = child.recipe_exploration(tmp_path / "killed")
    assert sorted(records.keys(True, True), key=str) == sorted(again.keys(True, True), key=str)
    for key in records.keys(True, True):
        assert torch.equal(records[key], again[key]), key
    assert [c.step for c in resumed] == [c.step for c in checkpoints]
    for a, b in zip(checkpoints, resumed, strict=True):
        assert (a.state == b.state).all() and np.array_equal(a.physics, b.physics), a.step
