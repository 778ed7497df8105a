"""Step rate of the paper's circuit on the 3-muscle mass-spring against the hand-written numba loop.

RK4, dt = 0.01, float64, learning on (the working configuration), for one system and for a batch
of 256, the numba baseline (``benchmarks/numba_paper.py``) measured in the same run; prints
steps/s and the ratio to numba (the engine's bars: one system >= 1/80 of numba, the batch
>= 0.6). Machines here are shared and noisy: compare ratios, not absolute rates.

    python benchmarks/bench_step.py                      # the fused step, eager too
    python benchmarks/bench_step.py --modes compiled  # inductor's compiled loop (C++ wrapper)
    python benchmarks/bench_step.py --modes eager --steps 500
"""

from __future__ import annotations

import argparse
import json
import math
import time

import torch

from benchmarks import numba_paper as ref
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit
from neurobody.simulator import Simulator

BARS = {1: 1 / 80, 256: 0.6}


def numba_rate(batch: int, steps: int, dt: float, repeats: int = 3) -> float:
    """System-steps/s of the numba loop (best of ``repeats``, after JIT warm-up)."""
    rng = torch.Generator().manual_seed(0)
    phases = (torch.rand(batch, 3, generator=rng, dtype=torch.float64) * 2 - 1) * math.pi
    state = ref.initial_state(phases.numpy())
    args = (ref.make_params(), ref.anchors(3), ref.PAPER_CENTERS, ref.PAPER_HEIGHTS)
    ref.run(state, *args, 1, dt)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        ref.run(state, *args, steps, dt)
        best = min(best, time.perf_counter() - t0)
    return batch * steps / best


def torch_rate(batch: int, steps: int, dt: float, mode: str, chunk: int, repeats: int = 3) -> tuple[float, float]:
    """System-steps/s of the circuit, and the seconds the first (compiling) call took."""
    phases = torch.zeros(batch, 3, dtype=torch.float64)
    phases[:, 1:] = torch.linspace(-3, 3, 2 * batch, dtype=torch.float64).reshape(batch, 2)
    circuit = massspring_circuit(PaperConfig(dt=dt), initial_phase=phases)
    # the fused step runs a chunk of any length in one call: one call per timed repeat
    chunk = steps if mode == "fused" else chunk
    sim = Simulator(circuit, dt, every=steps, chunk=chunk, stepping=mode, progress=False)
    state = circuit.initial_state(batch)
    t0 = time.perf_counter()
    state = sim.run(state, chunk * dt).state
    first = time.perf_counter() - t0
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        state = sim.run(state, steps * dt).state
        best = min(best, time.perf_counter() - t0)
    return batch * steps / best, first


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--modes",
        default="fused,eager",
        help="comma list of stepping modes (neurobody.stepping): eager, loop, unrolled, compiled, fused",
    )
    p.add_argument("--steps", type=int, default=2000, help="steps per timed repeat (compiled modes)")
    p.add_argument("--chunk", type=int, default=4, help="steps per compiled call")
    p.add_argument("--threads", type=int, default=1, help="torch threads (numba runs on one)")
    p.add_argument("--batches", default="1,256")
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    dt = 0.01
    results = {"dt": dt, "threads": args.threads, "chunk": args.chunk, "torch": torch.__version__, "rows": []}
    for batch in (int(b) for b in args.batches.split(",")):
        base = numba_rate(batch, max(args.steps * 50 // batch, 200), dt)
        print(f"B = {batch:4d}  numba            {base:12,.0f} system-steps/s")
        for mode in args.modes.split(","):
            steps = args.steps if mode != "eager" else max(args.steps // 20, 20)
            rate, first = torch_rate(batch, steps, dt, mode, args.chunk)
            ratio = rate / base
            bar = BARS.get(batch)
            verdict = "" if bar is None else ("meets" if ratio >= bar else "misses") + f" the bar {bar:.4g}"
            print(
                f"B = {batch:4d}  torch {mode:11s} {rate:12,.0f} system-steps/s  ratio {ratio:.4f}  "
                f"(first call {first:.1f} s)  {verdict}"
            )
            results["rows"].append(
                {"batch": batch, "mode": mode, "rate": rate, "numba": base, "ratio": ratio, "first_call_s": first}
            )
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return results


if __name__ == "__main__":
    main()
