"""Step rate of the paper's circuit on the 3-muscle mass-spring against the hand-written numba loop.

RK4, dt = 0.01, float64, learning on (the working configuration), for one system, a batch of 8 and
one of 256, the numba baseline (``benchmarks/numba_paper.py``) measured in the same run; prints
steps/s and the ratio to numba (the engine's bars: one system >= 1/80 of numba, the batch >= 0.6;
the fused step's goals on one thread: batch 8 >= 2.5, batch 256 >= 3). Beside the fused rate, the
bound of its step on this core (``benchmarks/limit.py``: its statements per system-step over the
core's throughput measured in the same rounds). Numba, the modes and the throughput kernel
alternate in ``--rounds`` rounds; the ratio is the median over rounds, the rates and the throughput
the best. ``--lanes`` lists the fused step's variants, each run in the same rounds: a lane width
(``0``: its default; ``1``: one system at a time, the code before lanes) with ``+mvec`` for glibc's
vector libm or ``+libm`` for libm's scalar functions lane by lane (neither: the default, the vector
libm where the machine has it). Machines here are shared and noisy: compare ratios, not absolute
rates.

    python -m benchmarks.bench_step                      # the fused step, eager too
    python -m benchmarks.bench_step --modes fused --lanes 1+libm,0+libm,0+mvec
    python -m benchmarks.bench_step --modes compiled  # inductor's compiled loop (C++ wrapper)
    python -m benchmarks.bench_step --modes eager --steps 500
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from collections.abc import Callable

import torch

from benchmarks import numba_paper as ref
from benchmarks.limit import limit_lines, throughput
from benchmarks.results import save_results
from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit

BARS = {1: 1 / 80, 256: 0.6}
GOALS = {8: 2.5, 256: 3.0}


def numba_timer(batch: int, steps: int, dt: float) -> Callable[[], float]:
    """The seconds of one run of ``steps`` steps of the numba loop (after its JIT warm-up)."""
    rng = torch.Generator().manual_seed(0)
    phases = (torch.rand(batch, 3, generator=rng, dtype=torch.float64) * 2 - 1) * math.pi
    state = ref.initial_state(phases.numpy())
    args = (ref.make_params(), ref.anchors(3), ref.PAPER_CENTERS, ref.PAPER_HEIGHTS)
    ref.run(state, *args, 1, dt)

    def timed() -> float:
        t0 = time.perf_counter()
        ref.run(state, *args, steps, dt)
        return time.perf_counter() - t0

    return timed


def numba_rate(batch: int, steps: int, dt: float, repeats: int = 3) -> float:
    """System-steps/s of the numba loop (best of ``repeats``, after JIT warm-up)."""
    timed = numba_timer(batch, steps, dt)
    return batch * steps / min(timed() for _ in range(repeats))


def torch_timer(batch: int, steps: int, dt: float, mode: str, chunk: int) -> tuple:
    """The seconds of one run of ``steps`` steps of the circuit (a function), the seconds the first
    (compiling) call took, and the fused stepper (``None`` in other modes)."""
    phases = torch.zeros(batch, 3, dtype=torch.float64)
    phases[:, 1:] = torch.linspace(-3, 3, 2 * batch, dtype=torch.float64).reshape(batch, 2)
    circuit = massspring_circuit(PaperConfig(dt=dt), initial_phase=phases)
    # the fused step runs a chunk of any length in one call: one call per timed run
    chunk = steps if mode == "fused" else chunk
    sim = Simulator(circuit, dt, every=steps, chunk=chunk, stepping=mode, progress=False)
    t0 = time.perf_counter()
    state = [sim.run(circuit.initial_state(batch), chunk * dt).state]
    first = time.perf_counter() - t0

    def timed() -> float:
        t0 = time.perf_counter()
        state[0] = sim.run(state[0], steps * dt).state
        return time.perf_counter() - t0

    # the bound needs the fused stepper's code
    return timed, first, sim.strategy.fused if mode == "fused" else None


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(
        "--modes",
        default="fused,eager",
        help="comma list of stepping modes (neurobody.stepping): eager, loop, unrolled, compiled, fused",
    )
    p.add_argument("--steps", type=int, default=2000, help="steps per timed repeat (compiled modes)")
    p.add_argument("--chunk", type=int, default=4, help="steps per compiled call")
    p.add_argument("--rounds", type=int, default=5, help="rounds of numba and each mode, alternating")
    p.add_argument("--threads", type=int, default=1, help="torch threads (numba runs on one)")
    p.add_argument("--batches", default="1,8,256")
    p.add_argument(
        "--lanes",
        default="0",
        help="comma list of the fused step's lanes ($NEUROBODY_FUSED_LANES; 0: its default), each with +mvec"
        " for glibc's vector libm or +libm for the scalar one ($NEUROBODY_FUSED_LIBMVEC 1 or 0; neither: the default)",
    )
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    dt = 0.01
    results = {"dt": dt, "threads": args.threads, "chunk": args.chunk, "torch": torch.__version__, "rows": []}
    machine = None
    runs = [(m, lanes) for m in args.modes.split(",") for lanes in (args.lanes.split(",") if m == "fused" else [""])]
    for batch in (int(b) for b in args.batches.split(",")):
        numba_steps = max(args.steps * 50 // batch, 200)
        numba = numba_timer(batch, numba_steps, dt)
        timers = []
        for mode, lanes in runs:
            steps = args.steps if mode != "eager" else max(args.steps // 20, 20)
            lanes, _, libm = lanes.partition("+")
            if libm not in ("", "mvec", "libm"):
                p.error(f"--lanes: {libm!r} is not mvec or libm")
            os.environ["NEUROBODY_FUSED_LANES"] = lanes or "0"
            os.environ["NEUROBODY_FUSED_LIBMVEC"] = {"": "", "mvec": "1", "libm": "0"}[libm]
            timers.append((mode, steps, *torch_timer(batch, steps, dt, mode, args.chunk)))
        # numba and the modes alternate, so that a shared machine's changing load hits all alike
        base, rates = [], [[] for _ in timers]
        for _ in range(args.rounds):
            if any(m == "fused" for m, _ in runs):
                machine = throughput(repeats=1).best(machine)
            base.append(batch * numba_steps / numba())
            for k, (_, steps, timed, _, _) in enumerate(timers):
                rates[k].append(batch * steps / timed())
        print(f"B = {batch:4d}  numba            {max(base):12,.0f} system-steps/s (best of {args.rounds})")
        for (mode, _, _, first, stepper), rate in zip(timers, rates, strict=True):
            ratio = statistics.median(r / b for r, b in zip(rate, base, strict=True))
            marks = (("bar", BARS.get(batch)), ("goal", GOALS.get(batch) if mode == "fused" else None))
            bars = [f"{'meets' if ratio >= bar else 'misses'} the {what} {bar:.4g}" for what, bar in marks if bar]
            name = f"{mode}/{stepper.lanes}{'+mvec' if stepper.libmvec else ''}" if stepper is not None else mode
            print(
                f"B = {batch:4d}  torch {name:11s} {max(rate):12,.0f} system-steps/s  median ratio {ratio:.4f}  "
                f"(first call {first:.1f} s)  {', '.join(bars)}"
            )
            if stepper is not None:
                print("\n".join(limit_lines(stepper, max(rate), machine)))
            results["rows"].append(
                {
                    "batch": batch,
                    "mode": name,
                    "rate": max(rate),
                    "numba": max(base),
                    "ratio": ratio,
                    "first_call_s": first,
                }
            )
    return save_results(results, args.json)


if __name__ == "__main__":
    main()
