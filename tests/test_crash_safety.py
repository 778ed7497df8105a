"""Crash-safe run folders: a streamed run killed with SIGKILL at any moment loads as a consistent
run (records, events and state at one checkpoint), and resuming it gives the uninterrupted run
bit for bit (CPU). The kills are placed by progress, never by wall time: the child process kills
itself at its recorder's K-th write (K drawn at random from the writes such a run makes), or the
parent kills it once the run's meta reports a given step."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from neurobody.recording import Run, RunFolderError, read_meta
from tests import run_in_subprocess as child

ROOT = Path(__file__).resolve().parents[1]
#: the seed of the kill points (printed by a failure, so a failing draw can be replayed)
SEED = 20151


def _start(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, "-m", "tests.run_in_subprocess", *args], cwd=ROOT, env=env, stderr=subprocess.PIPE, text=True
    )


@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> Run:
    """The uninterrupted run, made in this process."""
    return child.crash_run(tmp_path_factory.mktemp("whole") / "run")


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


def _assert_same(a: Run, b: Run) -> None:
    assert (a.t, a.steps, a.complete) == (b.t, b.steps, b.complete)
    assert (a.state == b.state).all()
    for key in a.records.keys(True, True):
        assert torch.equal(a.records[key], b.records[key]), key
    for name, ev in a.events.items():
        for part in ("batch", "time", "values"):
            assert torch.equal(getattr(ev, part), getattr(b.events[name], part)), (name, part)


def _resume_and_compare(folder: Path, whole: Run) -> None:
    saved = Run.load(folder)
    _assert_consistent(saved)
    resumed = child.crash_simulator().resume(folder)
    _assert_same(resumed, whole)
    _assert_same(Run.load(folder), whole)


def _writes_of_a_run(tmp_path: Path) -> int:
    with pytest.MonkeyPatch.context() as m:
        calls = child.count_writes(patch=m.setattr)
        child.crash_run(tmp_path / "counted")
    return calls[0]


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
    _assert_same(resumed, again)
