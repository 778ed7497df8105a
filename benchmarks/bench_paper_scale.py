"""The paper's scale: 8 systems (4 basic, 4 learning) x more than 1.2e5 CPG periods each.

Issue 3's goal: the batch of 8 for about 1e8 RK4 steps (dt = 0.01) in under 20 minutes on this
2-core machine, i.e. about 12 us per batch step, with the explore recipe's recording (every 100
steps, streamed) and progress. The numba loop of the same system (``benchmarks/numba_paper.py``)
is measured in the same run, so the printed ratio holds on a noisy, shared machine.

Stepping modes of :class:`~neurobody.simulator.Simulator` (float64, RK4, 1 torch thread):

- ``loop``: the compiled ``while_loop`` of single steps (inductor, C++ wrapper), one call per
  recorded sample (the recipes' default);
- ``unrolled``: the engine's first stepper, compiled chunks of ``--chunk`` unrolled steps (each
  call also pays the Python work between chunks).

With ``--profile`` the loop is also timed at batch 1 and 64: a line through the three per-step
times splits them into a fixed cost per step (the compiled loop's own per-iteration work:
inductor's C++ wrapper allocates each intermediate buffer of the step body anew every
iteration) and a cost per system (the arithmetic).

    python -m benchmarks.bench_paper_scale                   # loop and unrolled, batch 8
    python -m benchmarks.bench_paper_scale --modes loop --profile
"""

from __future__ import annotations

import argparse
import json
import math
import time

import torch

from benchmarks.bench_step import numba_rate
from neurobody.architectures import PaperConfig
from neurobody.blocks.constants import PERIOD
from neurobody.experiments.massspring import massspring_circuit
from neurobody.simulator import Simulator

#: the paper's run length per system, and the goal for the batch of 8 (issue 3)
PAPER_PERIODS = 1.2e5
GOAL_S = 20 * 60
RECORD = ["controller.mu", "controller.E_d", "performance.E", "phase.phi", "plasticity.w"]


def torch_us_per_step(batch: int, steps: int, mode: str, chunk: int, every: int, dt: float) -> tuple[float, float]:
    """Microseconds per batch step of the explore recipe's batch (half basic, half learning)
    recorded every ``every`` steps, and the seconds the first (compiling) call took."""
    half = max(batch // 2, 1)
    learning = torch.tensor([0.0] * (batch - half) + [1.0] * half, dtype=torch.float64)
    phases = torch.zeros(batch, 3, dtype=torch.float64)
    phases[:, 1:] = torch.linspace(-3, 3, 2 * batch, dtype=torch.float64).reshape(batch, 2)
    circuit = massspring_circuit(PaperConfig(dt=dt, learning=learning), initial_phase=phases)
    loop = mode == "loop"
    sim = Simulator(
        circuit,
        dt,
        record=RECORD,
        every=every,
        chunk=every if loop else chunk,
        compile="cpp_wrapper",
        loop=loop,
        progress=False,
    )
    state = circuit.initial_state(batch)
    start = time.perf_counter()
    state = sim.run(state, sim.chunk * dt).state
    first = time.perf_counter() - start
    start = time.perf_counter()
    sim.run(state, steps * dt)
    return 1e6 * (time.perf_counter() - start) / steps, first


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--modes", default="loop,unrolled", help="comma list of loop, unrolled")
    p.add_argument("--batch", type=int, default=8)
    p.add_argument("--steps", type=int, default=20000, help="timed steps per mode")
    p.add_argument("--every", type=int, default=100, help="record every this many steps (the paper-scale preset)")
    p.add_argument("--chunk", type=int, default=2, help="steps per call of the unrolled mode")
    p.add_argument("--profile", action="store_true", help="also time the loop at batch 1 and 64 (two more compiles)")
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    dt = 0.01
    total_steps = math.ceil(PAPER_PERIODS * PERIOD / dt)
    numba = numba_rate(args.batch, max(200000 // args.batch, 1000), dt)
    numba_us = 1e6 * args.batch / numba
    print(f"paper scale: {args.batch} systems x {total_steps:.3g} steps (dt {dt}); goal {GOAL_S / 60:.0f} min")
    print(f"numba          {numba_us:8.2f} us per batch step -> {total_steps * numba_us * 1e-6 / 60:7.1f} min")
    results = {"batch": args.batch, "steps_per_system": total_steps, "numba_us": numba_us, "rows": []}
    for mode in args.modes.split(","):
        us, first = torch_us_per_step(args.batch, args.steps, mode, args.chunk, args.every, dt)
        minutes = total_steps * us * 1e-6 / 60
        verdict = "meets" if minutes * 60 <= GOAL_S else "misses"
        print(
            f"torch {mode:8s} {us:8.2f} us per batch step -> {minutes:7.1f} min  ratio to numba {numba_us / us:.3f}"
            f"  ({verdict} the goal; first call {first:.0f} s)"
        )
        results["rows"].append({"mode": mode, "us": us, "minutes": minutes, "ratio": numba_us / us, "first_s": first})
    if args.profile:
        sizes = sorted({1, args.batch, 64})
        times = {b: torch_us_per_step(b, args.steps // 4, "loop", args.chunk, args.every, dt)[0] for b in sizes}
        slope = (times[sizes[-1]] - times[sizes[0]]) / (sizes[-1] - sizes[0])
        fixed = times[sizes[0]] - slope * sizes[0]
        print("loop us per batch step: " + ", ".join(f"B={b}: {t:.1f}" for b, t in times.items()))
        print(
            f"profile: {fixed:.1f} us fixed per step (the compiled loop's per-iteration work) + {slope:.2f} us"
            f" per system (numba: {1e6 / numba:.2f}); at B={args.batch} the fixed part is"
            f" {fixed / times[args.batch]:.0%} of the step"
        )
        results["profile"] = {"us_by_batch": times, "fixed_us": fixed, "per_system_us": slope}
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return results


if __name__ == "__main__":
    main()
