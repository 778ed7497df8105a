"""Determinism: the same seed gives a bit-identical run of the paper's circuit in two separate
processes (records, events and state, hashed), and another seed gives another run."""

from __future__ import annotations

import os
import subprocess
import sys

from tests import run_in_subprocess as child
from tests.helpers import ROOT


def test_same_seed_same_run_in_two_processes(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "tests.run_in_subprocess", "paper", str(tmp_path / f"run{i}"), "--seed", "3"],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    digests = []
    for proc in procs:
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        digests.append(out.strip())
    assert len(digests[0]) == 64 and digests[0] == digests[1]
    other = child.digest(child.paper_run(tmp_path / "other", seed=4))
    assert other != digests[0]
