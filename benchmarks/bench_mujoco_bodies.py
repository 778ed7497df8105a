"""Physics steps per second of the MuJoCo bodies (sections 4.5-4.6) against raw ``mj_step``.

Run: ``python benchmarks/bench_mujoco_bodies.py [--seconds 2]``. For each body it times raw
``mj_step`` on one ``MjData`` with constant controls, then :meth:`MujocoBody.advance` over 20 ms
control steps (the neural loop's rhythm) for ``B = 1`` and ``B = 32``, counting physics steps of
all batch elements.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch

from bodies.quadruped import quadruped_body
from bodies.swimmer import swimmer_body


def raw_rate(model: mujoco.MjModel, seconds: float) -> float:
    data = mujoco.MjData(model)
    data.ctrl[:] = 0.5
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        mujoco.mj_step(model, data, 200)
        n += 200
    return n / (time.perf_counter() - start)


def body_rate(make, batch: int, seconds: float, control_dt: float = 0.02) -> float:
    body = make(batch=batch)
    rng = np.random.default_rng(0)
    phase = torch.from_numpy(rng.uniform(0, 2 * np.pi, (batch, body.n_muscles)))
    per_call = round(control_dt / body.physics_dt) * batch
    n, k, start = 0, 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        body.advance(2.0 * torch.sin(2 * np.pi * k * control_dt + phase), control_dt)
        body.observe()
        n, k = n + per_call, k + 1
    return n / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="timing window per measurement")
    args = parser.parse_args()
    for name, make in (("swimmer", swimmer_body), ("quadruped", quadruped_body)):
        model = make().model
        raw = raw_rate(model, args.seconds)
        rates = {b: body_rate(make, b, args.seconds) for b in (1, 32)}
        print(
            f"{name:10s} dt={model.opt.timestep * 1e3:.0f} ms  raw mj_step {raw / 1e3:6.1f} k/s  "
            + "  ".join(f"B={b}: {r / 1e3:6.1f} k/s" for b, r in rates.items())
        )


if __name__ == "__main__":
    main()
