"""The closed loop's baseline (benchmarks/bench_closed_loop.py) is the physics of the closed loop's
own motion: the replay under the recorded controls moves the body as the closed loop did, and the
closed loop timed over the same window from the same state ends where the recording did."""

import numpy as np
import torch

from benchmarks.bench_closed_loop import ClosedLoop, ReplayedPhysics
from bodies.swimmer import swimmer_body


def test_the_replay_is_the_closed_loops_motion():
    torch.set_num_threads(1)
    loop = ClosedLoop(swimmer_body, 2, stepping="fused", backend="native", piece=0.1)
    replay = ReplayedPhysics(loop, 0.2)
    moved = np.abs(replay.end[:, replay.qpos] - replay.start[:, replay.qpos]).max()
    assert moved > 1e-3  # the fins moved: a replay of a body at rest would show nothing
    assert replay.physics() > 0
    assert replay.difference() < 1e-12
    assert replay.closed_loop() > 0
    np.testing.assert_array_equal(loop.body.get_state(), replay.end)
