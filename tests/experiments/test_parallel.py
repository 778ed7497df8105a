"""Batches as Ray tasks (neurobody.experiments.parallel): a tiny sweep on a local Ray gives what the
same sweep gives in one process, a resumed one reuses the complete runs whichever ran them, and a
calibration's candidates split into tasks get the terms of one batch; the local Ray listens on the
loopback interface only."""

from __future__ import annotations

import pytest
import torch

from neurobody.experiments.parallel import (
    Workers,
    loopback_address,
    loopback_only,
    map_batches,
    ray_available,
    ray_session,
    split_evaluate,
)
from neurobody.experiments.runs import Stepping
from neurobody.experiments.sweep import sweep
from tests.helpers import TINY, is_loopback, listening_sockets

EAGER = Stepping(mode="eager", progress=False)
#: what the batch descriptions hold besides timings
SAME = ("stage", "units", "systems", "steps")


def _pow(x: int, p: int) -> int:
    return x**p


def _terms(values: torch.Tensor) -> dict[str, torch.Tensor]:
    """A stand-in for a batched objective: each candidate's terms from its own row alone."""
    return {"sum": values.sum(-1), "first": values[:, 0] ** 2}


def test_local_batches_run_in_order_and_bad_workers_are_refused():
    assert map_batches(_pow, [(2, 3), (3, 2)], Workers("local")) == [8, 9]
    with pytest.raises(ValueError, match="backend must be one of"):
        Workers("threads")
    with pytest.raises(ValueError, match="num_cpus and threads"):
        Workers("local", num_cpus=0)
    values = torch.arange(10.0).reshape(5, 2)
    split = split_evaluate(_terms, Workers("local"), parts=3)(values)
    assert {k: v.tolist() for k, v in split.items()} == {k: v.tolist() for k, v in _terms(values).items()}


def test_loopback_addresses():
    assert loopback_address(None) and loopback_address("127.0.0.1:6379") and loopback_address("localhost:1")
    assert loopback_address("[::1]:6379") and loopback_address("ray://127.0.0.2:10001")
    assert not loopback_address("10.0.0.5:6379") and not loopback_address("head.example:6379")


@pytest.mark.skipif(not ray_available(), reason="Ray is not installed (the ray extra)")
def test_a_ray_without_its_loopback_switch_is_refused(monkeypatch):
    from ray._private import ray_constants

    monkeypatch.delattr(ray_constants, "ENABLE_RAY_CLUSTER")
    with pytest.raises(RuntimeError, match="cannot be kept on the loopback interface"), loopback_only():
        pass


@pytest.mark.slow
@pytest.mark.xdist_group("ray")  # with tests/experiments/test_ray_cluster.py: one Ray at a time
@pytest.mark.skipif(not ray_available(), reason="Ray is not installed (the ray extra)")
def test_a_sweep_on_local_ray_equals_the_sweep_in_one_process_and_listens_on_loopback_only(tmp_path):
    ray_workers = Workers("ray", num_cpus=2)
    # one local Ray for both Ray sweeps (map_batches starts one only when none is running)
    with ray_session(ray_workers):
        _compare(tmp_path, ray_workers)
        # the Ray's processes, the workers that ran the sweep's batches among them, still run
        sockets = listening_sockets()
    assert len({name for name, *_ in sockets}) >= 3, sockets  # gcs_server, raylet, workers, this driver
    assert [s for s in sockets if not is_loopback(s[1])] == []


def _compare(tmp_path, ray_workers: Workers) -> None:
    on_ray = sweep(TINY, tmp_path / "ray", EAGER, workers=ray_workers)
    local = sweep(TINY, tmp_path / "local", EAGER, workers=Workers("local"))
    # compared as saved (NaN, where a kind had no visits, as null: NaN != NaN)
    assert on_ray.to_json()["configurations"] == local.to_json()["configurations"]
    strip = [[{k: b[k] for k in SAME if k in b} for b in r.batches] for r in (on_ray, local)]
    assert strip[0] == strip[1] and len(strip[0]) == 3  # 1 landscape batch, 2 exploration batches
    # resumed on Ray from the runs the local sweep wrote: every batch reused
    again = sweep(TINY, tmp_path / "local", EAGER, resume=True, workers=ray_workers)
    assert [b.get("reused") is not None for b in again.batches if b["stage"] == "explore"] == [True, True]
    assert again.to_json()["configurations"] == local.to_json()["configurations"]
    # a calibration's candidates split into Ray tasks get the terms of one batch
    values = torch.rand(7, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64)
    on_tasks = split_evaluate(_terms, ray_workers, parts=2)(values)
    for k, v in _terms(values).items():
        torch.testing.assert_close(on_tasks[k], v, rtol=0, atol=0)
