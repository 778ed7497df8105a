"""The paper's scale: 8 systems (4 basic, 4 learning) x more than 1.2e5 CPG periods each.

The goals, against the hand-written numba loop of the same system
(``benchmarks/numba_paper.py``) measured in the same run: the batch of 8 at >= 1.0x numba's rate
(the paper-scale study, 8 systems x 1.25e5 periods at dt = 0.01, in under 20 minutes), one system
at >= 0.3x, 256 systems at >= 1.0x, and the cold compile of the paper's circuit under 60 s.
Every measurement is the explore recipe's run: RK4, dt = 0.01, float64, half the batch learning,
five keys recorded every 100 steps, one torch thread. Numba and the simulator alternate in
``--rounds`` rounds, so that a shared machine's changing load hits both alike; the printed ratio
is the median over rounds.

Stepping modes of :class:`~neurobody.simulator.Simulator`:

- ``fused`` (the recipes' default): the step lowered to one C++ loop over systems and steps
  (:mod:`neurobody.fused`), chunks of the recipes' 5000 steps (50 samples taken inside each call).
  Its compile is timed cold (an empty cache folder): batch 1 and batch 8 compile different code
  (batch 8 has per-system parameters), larger batches reuse batch 8's;
- ``fused1``: the same with one call per recorded sample (chunks of 100 steps), the fused step
  before samples were taken inside a call;
- ``loop``: inductor's compiled ``while_loop`` of single steps (C++ wrapper), about a minute and a
  half to compile per batch size;
- ``unrolled``: compiled chunks of ``--chunk`` unrolled steps (the engine's first stepper).

What a step costs in generated code is printed beside, so that a regression shows: for ``fused``
the C++ functions per chunk, the heap allocations in the step loop and the statements per step;
for ``loop`` the kernels called and buffers allocated per iteration of inductor's loop.

    python -m benchmarks.bench_paper_scale                       # fused at batch 1, 8, 256
    python -m benchmarks.bench_paper_scale --modes fused,loop --batches 8
    python -m benchmarks.bench_paper_scale --batches 8 --threads 1,2  # the fused loop on 2 threads too
"""

from __future__ import annotations

import argparse
import math
import os
import re
import statistics
import tempfile
import time

import torch

from benchmarks.bench_step import numba_rate
from benchmarks.results import save_results
from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.blocks.constants import PERIOD
from neurobody.experiments.massspring import massspring_circuit
from neurobody.experiments.runs import LOOP_CHUNK

#: the paper's run length per system, and the goals
PAPER_PERIODS = 1.25e5
GOAL_S = 20 * 60
GOAL_RATIO = {1: 0.3, 8: 1.0, 256: 1.0}
GOAL_COMPILE_S = 60
RECORD = ["controller.mu", "controller.E_d", "performance.E", "phase.phi", "plasticity.w"]
DT, EVERY = 0.01, 100


class Stepper:
    """The explore recipe's batch (half basic, half learning) in one stepping mode, compiled by
    the first call, then run on from where it stopped."""

    def __init__(self, batch: int, mode: str, chunk: int, threads: int = 1) -> None:
        half = max(batch // 2, 1)
        learning = torch.tensor([0.0] * (batch - half) + [1.0] * half, dtype=torch.float64)
        phases = torch.zeros(batch, 3, dtype=torch.float64)
        phases[:, 1:] = torch.linspace(-3, 3, 2 * batch, dtype=torch.float64).reshape(batch, 2)
        circuit = massspring_circuit(PaperConfig(dt=DT, learning=learning), initial_phase=phases)
        # the benchmark's modes: fused (and fused1, one thread), loop (inductor's compiled
        # while_loop) and unrolled (torch.compile'd unrolled chunks)
        stepping = {"loop": "compiled", "unrolled": "unrolled"}.get(mode, "fused")
        self.sim = Simulator(
            circuit,
            DT,
            record=RECORD,
            every=EVERY,
            chunk={"unrolled": chunk, "fused": LOOP_CHUNK}.get(mode, EVERY),
            stepping=stepping,
            progress=False,
            threads=threads,
        )
        self.batch = batch
        state = circuit.initial_state(batch)
        start = time.perf_counter()
        if mode == "loop":
            from torch._inductor.utils import run_and_get_code

            run, codes = run_and_get_code(lambda: self.sim.run(state, self.sim.chunk * DT))
            self.code = inductor_loop_counts(max(codes, key=len))
        else:
            run = self.sim.run(state, self.sim.chunk * DT)
            self.code = fused_counts(self.sim.strategy.fused.source) if mode.startswith("fused") else ""
        self.first_s = time.perf_counter() - start
        self.run = run

    def rate(self, steps: int) -> float:
        """System-steps per second over ``steps`` more steps."""
        start = time.perf_counter()
        self.run = self.sim.run(self.run.state, steps * DT, t0=self.run.t)
        return self.batch * steps / (time.perf_counter() - start)


def fused_counts(source: str) -> str:
    """The generated C++'s functions, the allocations in its step loop and its statements per step."""
    loop = source[source.index("for (int64_t i = 0; i < n; ++i) {") :]
    loop = loop[: loop.index("\n    }\n")]
    allocations = len(re.findall(r"\bnew\b|\bmalloc\(|\bcalloc\(", loop))
    statements = loop.count(";")
    functions = source.count('extern "C"')
    return f"{functions} C++ function per chunk, {allocations} allocations and {statements} statements per step"


def inductor_loop_counts(code: str) -> str:
    """Kernels called and buffers allocated in one iteration of inductor's while_loop."""
    body = code[code.index("// subgraph: while_loop_body_graph") :]
    body = body[: body.index("while_loop_cond_graph") if "while_loop_cond_graph" in body else len(body)]
    kernels = len(re.findall(r"^\s*cpp_fused_\w+\(", body, flags=re.MULTILINE))
    buffers = body.count("aoti_torch_empty_strided(")
    aliases = body.count("reinterpret_tensor_wrapper(")
    return f"{kernels} kernels, {buffers} buffers allocated, {aliases} tensor views per iteration"


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--modes", default="fused,fused1", help="comma list of fused, fused1, loop, unrolled")
    p.add_argument("--batches", default="1,8,256")
    p.add_argument("--system-steps", type=float, default=4e5, help="system-steps per timed round and side")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--chunk", type=int, default=2, help="steps per call of the unrolled mode")
    p.add_argument(
        "--threads", default="1", help="comma list: threads the fused modes split the systems over (numba: 1)"
    )
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    # a cold compile: the fused step's compiled code is cached on disk, here in an empty folder
    os.environ["NEUROBODY_CACHE"] = tempfile.mkdtemp(prefix="bench_paper_scale_")
    total_steps = math.ceil(PAPER_PERIODS * PERIOD / DT)
    print(
        f"paper scale: 8 systems x {total_steps:.3g} steps (dt {DT}, {PAPER_PERIODS:.3g} periods);"
        f" goal {GOAL_S / 60:.0f} min; torch {torch.__version__}, 1 thread, load {os.getloadavg()[0]:.1f}"
    )
    results: dict = {"steps_per_system": total_steps, "rows": []}
    for batch in (int(b) for b in args.batches.split(",")):
        steps = max(int(args.system_steps // batch), 2 * EVERY) // EVERY * EVERY
        runs = [(m, t) for m in args.modes.split(",") for t in (args.threads.split(",") if "fused" in m else ["1"])]
        for mode, threads in runs:
            stepper = Stepper(batch, mode, args.chunk, int(threads))
            label = mode if threads == "1" else f"{mode}x{threads}"
            pairs = []
            for _ in range(args.rounds):
                base = numba_rate(batch, steps, DT, repeats=1)
                pairs.append((base, stepper.rate(steps)))
            ratio = statistics.median(r / b for b, r in pairs)
            rate, base = max(r for _, r in pairs), max(b for b, _ in pairs)
            goal = GOAL_RATIO.get(batch) if threads == "1" else None  # the goals are for one thread
            verdict = "" if goal is None else f" ({'meets' if ratio >= goal else 'misses'} {goal:g}x)"
            print(
                f"B={batch:<4d} {label:8s} {rate:12,.0f} system-steps/s  numba {base:12,.0f}"
                f"  ratio {ratio:.3f}{verdict}  first call {stepper.first_s:.1f} s"
            )
            row = {"batch": batch, "mode": mode, "threads": int(threads), "rate": rate, "numba": base, "ratio": ratio}
            row |= {"first_s": stepper.first_s, "code": stepper.code}
            if stepper.code:
                print(f"       generated code: {stepper.code}")
            if batch == 8:
                minutes = total_steps * batch / rate / 60
                print(
                    f"       the paper-scale study at this rate: {minutes:.1f} min"
                    f" ({'meets' if minutes * 60 <= GOAL_S else 'misses'} {GOAL_S / 60:.0f} min)"
                )
                row["minutes"] = minutes
            results["rows"].append(row)
    fused = [r["first_s"] for r in results["rows"] if r["mode"].startswith("fused")]
    if fused:
        ok = "meets" if max(fused) <= GOAL_COMPILE_S else "misses"
        print(f"fused: slowest first call (a cold compile) {max(fused):.1f} s ({ok} the goal of {GOAL_COMPILE_S} s)")
    return save_results(results, args.json)


if __name__ == "__main__":
    main()
