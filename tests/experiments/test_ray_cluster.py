"""A real Ray cluster: a head and a second node on this machine's loopback interface
(``ray.cluster_utils.Cluster``, one CPU each), joined by the recipes' ``--ray-address``.

A tiny sweep and a calibration generation give what they give in one process; then the faults a
cluster has: a worker killed with SIGKILL in the middle of a batch (Ray runs the task again, and
the batch finishes the run its first attempt saved) and the second node removed while it runs a
batch (the sweep completes on the head), in one sweep; and the driver killed with SIGKILL after
its first batch (``--resume`` finishes the sweep, reusing that batch). The faults are placed by
progress (a task seen running, a batch's run complete), never by wall time; every wait is bounded
and every process the tests start ends with them. Only loopback addresses are used."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from neurobody.experiments.parallel import Workers, loopback_only, ray_available
from neurobody.experiments.runs import Stepping
from neurobody.experiments.sweep import sweep
from neurobody.recording import read_meta
from tests.helpers import ROOT, TINY, is_loopback, listening_sockets

#: the "ray" group: on one pytest-xdist worker, one test after another, never beside another Ray
pytestmark = [
    pytest.mark.slow,
    pytest.mark.xdist_group("ray"),
    pytest.mark.skipif(not ray_available(), reason="Ray is not installed"),
]

#: the command line of TINY (tests/experiments/test_parallel.py)
SWEEP = [
    "--configs", ",".join(TINY.names), "--grid", "2", "--revolutions", "4", "--wander-runs", "2",
    "--wander-after", "1", "--late", "2", "--dt", "0.05", "--explore", "--explore-periods", "4",
    "--explore-seeds", "1", "--stepping", "eager", "--no-progress",
]  # fmt: skip
CALIBRATE = [
    "--params", "eps_coupling,delta", "--generations", "1", "--population", "4", "--grid", "2",
    "--fig3-runs", "1", "--revolutions", "4", "--dt", "0.05", "--stepping", "eager",
]  # fmt: skip
#: the longest any one recipe run may take here (a bound, not a measurement)
LIMIT = 300.0


@pytest.fixture(scope="module")
def cluster():
    from ray.cluster_utils import Cluster

    with loopback_only():
        made = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
        try:
            made.add_node(num_cpus=1)
            made.wait_for_nodes()
            yield made
        finally:
            made.shutdown()


@pytest.fixture(scope="module")
def one_process(tmp_path_factory) -> dict:
    """The tiny sweep in this process (no Ray), as saved."""
    out = tmp_path_factory.mktemp("one_process")
    return sweep(TINY, out, Stepping(mode="eager", progress=False), workers=Workers("local")).to_json()


def _recipe(name: str, *args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [sys.executable, str(ROOT / "recipes" / name), *args],
        cwd=ROOT,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _finish(proc: subprocess.Popen) -> str:
    out, _ = proc.communicate(timeout=LIMIT)
    assert proc.returncode == 0, out
    return out


def _wait_for(what, description: str):
    """Poll ``what()`` until it gives something (at most LIMIT seconds)."""
    deadline = time.monotonic() + LIMIT
    while time.monotonic() < deadline:
        found = what()
        if found:
            return found
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {description}")


def _running_tasks(parent: int | None = None) -> list[psutil.Process]:
    """The workers of this test's cluster (processes under this one: another Ray on the machine
    is left alone) running a batch now (Ray names a worker after its task), on the node whose
    raylet is ``parent`` (``None``: any)."""
    found = []
    for proc in psutil.Process().children(recursive=True):
        try:
            if proc.cmdline()[:1] and proc.cmdline()[0].startswith("ray::_in_task"):
                if parent is None or proc.ppid() == parent:
                    found.append(proc)
        except psutil.NoSuchProcess:
            continue
    return found


def _raylet(node) -> int:
    return node.all_processes["raylet"][0].process.pid


def _configurations(folder: Path) -> dict:
    return json.loads((folder / "sweep_summary.json").read_text())["configurations"]


def test_a_sweep_and_a_calibration_on_the_cluster_equal_one_process(cluster, one_process, tmp_path):
    proc = _recipe("massspring_sweep.py", "--out", str(tmp_path / "sweep"), "--ray-address", cluster.address, *SWEEP)
    # while the cluster serves the sweep: every socket its processes listen on is on loopback
    _wait_for(_running_tasks, "a batch running on the cluster")
    sockets = listening_sockets()
    assert sockets and [s for s in sockets if not is_loopback(s[1])] == []
    _finish(proc)
    assert _configurations(tmp_path / "sweep") == one_process["configurations"]

    calibrations = {}
    for where, args in {"cluster": ["--ray-address", cluster.address], "local": ["--workers", "local"]}.items():
        _finish(_recipe("massspring_calibrate.py", "--out", str(tmp_path / where), *CALIBRATE, *args))
        saved = json.loads((tmp_path / where / "calibration.json").read_text())
        calibrations[where] = {k: saved[k] for k in ("parameters", "terms", "objective", "history")}
    assert calibrations["cluster"] == calibrations["local"]


def test_a_killed_worker_and_a_removed_node_lose_nothing(cluster, one_process, tmp_path):
    """A worker killed in the landscape batch, then the second node removed while it runs an
    exploration batch: the sweep completes on the head with the one-process table."""
    proc = _recipe("massspring_sweep.py", "--out", str(tmp_path / "sweep"), "--ray-address", cluster.address, *SWEEP)
    try:
        victim = _wait_for(_running_tasks, "a batch running")[0]
        victim.send_signal(signal.SIGKILL)
        node = next(iter(cluster.worker_nodes))
        explore = tmp_path / "sweep" / "runs" / "explore_0"
        _wait_for(lambda: explore.exists() and _running_tasks(parent=_raylet(node)), "a batch on the second node")
        cluster.remove_node(node, allow_graceful=False)
        _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
        if not cluster.worker_nodes:
            with loopback_only():
                cluster.add_node(num_cpus=1)  # for the tests after this one
                cluster.wait_for_nodes()
    assert _configurations(tmp_path / "sweep") == one_process["configurations"]


def test_a_killed_driver_is_resumed_recomputing_no_finished_batch(cluster, one_process, tmp_path):
    out = tmp_path / "sweep"
    proc = _recipe("massspring_sweep.py", "--out", str(out), "--ray-address", cluster.address, *SWEEP)
    landscape = out / "runs" / "landscape_0" / "meta.json"
    try:
        _wait_for(lambda: landscape.exists() and json.loads(landscape.read_text())["complete"], "the first batch")
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=LIMIT)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert not (out / "sweep_summary.json").exists()  # killed mid-sweep
    runs = [p.parent for p in (out / "runs").glob("**/states.bin")]  # the batches' run folders
    finished = sorted(str(folder) for folder in runs if read_meta(folder)["complete"])
    _finish(_recipe("massspring_sweep.py", "--out", str(out), "--ray-address", cluster.address, "--resume", *SWEEP))
    summary = json.loads((out / "sweep_summary.json").read_text())
    assert summary["configurations"] == one_process["configurations"]
    reused = sorted(b["reused"] for b in summary["batches"] if "reused" in b)
    assert finished and reused == finished  # each batch finished before the kill reused, none run again
