"""The closed loop against raw physics: the paper's full architecture (Figure 1, with the speed
performance of eqs 24-25 and reflex learning on) co-simulated with the three-fin swimmer (section
4.5.1) and the quadruped (section 4.6), batch 1 and batch 32, against raw MuJoCo stepping of the
same model and batch measured in the same run.

Both count physics steps per second over all batch elements. Raw stepping is what the body does
without the neural circuit: :class:`mujoco.batch.Batch` stepping the model (its muscles included)
one control step at a time with constant controls, positions and velocities computed after each
call, on one thread per core. The closed loop is :class:`~neurobody.simulator.Simulator` with a
control step of 20 ms (two RK4 neural steps of 10 ms) and the exploration recipes' records
(``neurobody/experiments/robots.py``), run on in pieces of ``--piece`` simulated seconds (one
``Simulator.run`` each; the robot recipes run 5 s pieces). The two alternate in short rounds,
so that a shared machine's changing load hits both alike; the ratio is the median over rounds.
Goal: the default closed loop >= 0.8 of raw physics at batch 32.

    python benchmarks/bench_closed_loop.py [--rounds 5] [--seconds 1] [--piece 1] [--compile] [--profile]

The closed loop runs in these modes:

- ``eager``: the neural steps in torch, the body (its default, ``"native"`` backend) advanced
  from Python between control steps;
- ``fused`` (the robot recipes' default): ``Simulator(stepping="fused")`` with the native backend,
  the neural steps and the physics of many control steps in one call of one C++ loop
  (:class:`~neurobody.fused.Coupling`), the systems split over the body's threads;
- ``fused-batch``: the fused neural step with the ``"batch"`` backend, so that the body advances
  from Python after each control step's call (the default before the co-simulation was fused);
- ``compiled`` (``--compile``): ``Simulator(stepping="unrolled")``, torch.compile of the neural chunk.

Each compiled mode is printed with its compile time (the first simulated second). ``--profile``
prints where the default closed loop's time goes at batch 32 (cProfile). Torch runs with one
intra-op thread: its OpenMP workers otherwise spin against MuJoCo's threads (the closed loop ran
4x slower with two torch threads on the 2-core machine).
"""

from __future__ import annotations

import argparse
import cProfile
import io
import math
import os
import pstats
import statistics
import time
from pathlib import Path

import mujoco
import torch
from mujoco.batch import Batch

from bodies.quadruped import quadruped_body
from bodies.swimmer import swimmer_body
from neurobody import Simulator
from neurobody.architectures import PaperConfig, paper_circuit
from neurobody.blocks.constants import PERIOD
from neurobody.body import HeldBody

TAU, DT, CONTROL_STEPS = 0.2, 0.01, 2
RECORD = ["performance.E", "controller.mu", "controller.E_d", "phase.phi", "body.com_pos"]


class RawStepping:
    """``batch`` copies of ``model`` stepped a control step at a time, as a MujocoBody steps them."""

    def __init__(self, model: mujoco.MjModel, batch: int, nstep: int):
        self.sims = Batch(model, nsim=batch, nthread=min(os.cpu_count() or 1, batch))
        self.sims.bind("ctrl")[:] = 0.5
        self.batch, self.nstep = batch, nstep

    def rate(self, seconds: float) -> float:
        """Physics steps per second over about ``seconds``."""
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            self.sims.step(nstep=self.nstep, stage=mujoco.mjtStage.mjSTAGE_VEL)
            n += self.nstep * self.batch
        return n / (time.perf_counter() - start)


class ClosedLoop:
    """The full architecture around ``make(batch)``, run on from where it stopped."""

    def __init__(self, make, batch: int, stepping: str = "eager", backend: str = "native", piece: float = 1.0):
        body = make(batch=batch, body_kwargs={"backend": backend})
        self.piece = piece
        learning = torch.ones(batch, dtype=torch.float64)
        config = PaperConfig(performance="speed", tau=TAU, period=PERIOD * TAU, speed_scale=10.0, learning=learning)
        gen = torch.Generator().manual_seed(0)
        phases = (2 * torch.rand(batch, body.n_muscles, generator=gen, dtype=torch.float64) - 1) * math.pi
        circuit = paper_circuit(HeldBody.like(body), config, initial_phase=phases)
        self.sim = Simulator(
            circuit,
            DT,
            record=RECORD,
            every=10,
            control_steps=CONTROL_STEPS,
            body=body,
            progress=False,
            stepping=stepping,
        )
        self.body = body
        start = time.perf_counter()
        self.run = self.sim.run(circuit.initial_state(batch), 1.0)
        self.first_second = time.perf_counter() - start  # compiled: mostly compiling

    def rate(self, seconds: float) -> float:
        """Physics steps per second over about ``seconds`` (whole pieces of simulated time)."""
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds:
            self.run = self.sim.run(self.run.state, self.piece, t0=self.run.t)
            n += round(self.piece / self.body.physics_dt) * self.body.batch_size
        return n / (time.perf_counter() - start)


def compare(raw: RawStepping, loop: ClosedLoop, rounds: int, seconds: float) -> dict:
    """Alternate ``rounds`` of raw and closed-loop timing; the best rates and the median ratio."""
    pairs = [(raw.rate(seconds), loop.rate(seconds)) for _ in range(rounds)]
    return {
        "raw": max(r for r, _ in pairs),
        "loop": max(c for _, c in pairs),
        "ratio": statistics.median(c / r for r, c in pairs),
    }


def profile(loop: ClosedLoop, duration: float) -> str:
    """Where a closed-loop run's time goes: the compiled calls (the fused loop with the physics
    inside it, or the body's physics and the neural steps apart) and the Python around them."""
    prof = cProfile.Profile()
    prof.enable()
    loop.run = loop.sim.run(loop.run.state, duration, t0=loop.run.t)
    prof.disable()
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out).sort_stats("tottime")
    stats.print_stats(10)
    # keyed by folder and file: bodies/mujoco/body.py and neurobody/body.py both define advance
    cumulative = {("/".join(Path(k[0]).parts[-2:]), k[2]): v[3] for k, v in stats.stats.items()}
    parts = {
        "fused loop with the physics": cumulative.get(("neurobody/strategies.py", "coupled_chunk"), 0.0),
        "physics (MujocoBody.advance)": cumulative.get(("mujoco/body.py", "advance"), 0.0),
        "neural (SteppingStrategy.advance_chunk)": cumulative.get(("neurobody/strategies.py", "advance_chunk"), 0.0),
    }
    total = stats.total_tt
    listed = ", ".join(f"{k} {v:.2f} s" for k, v in parts.items() if v)
    return (
        f"  {duration:g} s simulated in {total:.2f} s: {listed}, the rest {total - sum(parts.values()):.2f} s\n"
        + out.getvalue()
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5, help="alternating rounds per measurement")
    parser.add_argument("--seconds", type=float, default=1.0, help="wall-clock seconds per round and side")
    parser.add_argument("--compile", action="store_true", help="also time the torch.compile'd closed loop")
    parser.add_argument("--batches", default="1,32")
    parser.add_argument("--bodies", default="swimmer,quadruped")
    parser.add_argument("--profile", action="store_true", help="cProfile the default (fused) closed loop at batch 32")
    parser.add_argument("--piece", type=float, default=1.0, help="simulated seconds per Simulator.run")
    parser.add_argument("--modes", default="eager,fused,fused-batch", help="comma list of the closed loop's modes")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, mujoco {mujoco.__version__}, 1 torch thread, {os.cpu_count()} CPUs")
    makers = {"swimmer": swimmer_body, "quadruped": quadruped_body}
    settings = {
        "eager": ("eager", "native"),
        "fused": ("fused", "native"),
        "fused-batch": ("fused", "batch"),
        "compiled": ("unrolled", "native"),
    }
    modes = args.modes.split(",") + (["compiled"] if args.compile else [])
    for name, make in ((n, makers[n]) for n in args.bodies.split(",")):
        for batch in (int(b) for b in args.batches.split(",")):
            line, raw = f"{name:9s} B={batch:2d}", None
            for mode in modes:
                stepping, backend = settings[mode]
                loop = ClosedLoop(make, batch, stepping=stepping, backend=backend, piece=args.piece)
                if raw is None:
                    raw = RawStepping(loop.body.model, batch, round(CONTROL_STEPS * DT / loop.body.physics_dt))
                found = compare(raw, loop, args.rounds, args.seconds)
                line += f"  | {mode} {found['loop'] / 1e3:6.1f} k steps/s ratio {found['ratio']:.2f}"
                if stepping != "eager":
                    line += f" (first second {loop.first_second:.0f} s)"
                if args.profile and batch == 32 and mode == "fused":
                    profiled = profile(loop, 2.0)
            print(f"{line}  | raw {found['raw'] / 1e3:6.1f} k steps/s", flush=True)
            if args.profile and batch == 32 and "fused" in modes:
                print(profiled, flush=True)


if __name__ == "__main__":
    main()
