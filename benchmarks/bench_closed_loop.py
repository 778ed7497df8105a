"""The closed loop against its physics alone: the paper's full architecture (Figure 1, with the speed
performance of eqs 24-25 and reflex learning on) co-simulated with the three-fin swimmer (section
4.5.1) and the quadruped (section 4.6), batch 1 and batch 32, against MuJoCo stepping the same
model and batch alone, measured in the same run.

Both count physics steps per second over all batch elements. What a physics step costs depends on
the motion (the solver's iterations, the contacts): the swimmer's physics steps at 0.9 of its rate
at rest once its fins move. So the baseline is the closed loop's own motion replayed: copies of
the model started from the closed loop's physics state and stepped a control step at a time under
the controls it gave them (``ctrl = tanh(command)``, eq 16, recorded over ``--window`` simulated
seconds), by :class:`mujoco.batch.Batch` on one thread per core, positions and velocities
computed after each call; the closed loop is timed over the same window from the same state, and
the largest difference between the two final ``qpos`` is printed as the check that they moved
alike. Beside it, the rate of raw stepping under constant controls (``ctrl = 0.5``: a body at
rest, the baseline before the replay) and the closed loop's rate over it.

The closed loop is :class:`~neurobody.simulator.Simulator` with a control step of 20 ms (two
RK4 neural steps of 10 ms) and the exploration recipes' records
(``neurobody/experiments/robots.py``), run on in pieces of ``--piece`` simulated seconds (one
``Simulator.run`` each; the robot recipes run 5 s pieces). The two sides alternate in short
rounds, so that a shared machine's changing load hits both alike; the ratio is the median over
rounds. Goal: the default closed loop >= 0.9 of its replayed physics at batch 32.

    python -m benchmarks.bench_closed_loop [--rounds 5] [--window 2] [--seconds 1] [--piece 1] [--compile] [--profile]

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
import numpy as np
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

    def span(self, state, t0: float, duration: float) -> float:
        """Physics steps per second of ``duration`` simulated seconds (whole pieces) from the neural
        ``state`` at ``t0`` and the body as it is."""
        pieces, t = round(duration / self.piece), t0
        start = time.perf_counter()
        for _ in range(pieces):
            self.run = self.sim.run(state, self.piece, t0=t)
            state, t = self.run.state, self.run.t
        return pieces * round(self.piece / self.body.physics_dt) * self.body.batch_size / (time.perf_counter() - start)


class ReplayedPhysics:
    """The physics of ``loop``'s next ``window`` simulated seconds without the circuit: its body's
    model from its physics state, a control step at a time under the controls the closed loop
    gives over that window (recorded once, through a second simulator of its circuit)."""

    def __init__(self, loop: ClosedLoop, window: float):
        body = loop.body
        self.loop, self.window, self.start = loop, window, body.get_state()
        self.neural, self.t0 = loop.run.state.clone(), loop.run.t
        recorder = Simulator(
            loop.sim.circuit,
            DT,
            record=["alpha.alpha"],
            every=CONTROL_STEPS,
            control_steps=CONTROL_STEPS,
            body=body,
            progress=False,
            stepping="fused",
        )
        # sample 0 is the start; sample k the command at the end of the neural steps of control
        # step k, which the physics of control step k holds
        commands = recorder.run(self.neural.clone(), window, t0=self.t0).records["alpha", "alpha"]
        self.ctrl = np.tanh(commands[:, 1:].numpy())
        self.end = body.get_state()
        self.muscles = np.array([body.model.actuator(n).id for n in body.muscle_names])
        self.nstep = round(CONTROL_STEPS * DT / body.physics_dt)
        self.sims = Batch(body.model, nsim=body.batch_size, nthread=min(os.cpu_count() or 1, body.batch_size))
        self.qpos = slice(1, 1 + body.model.nq)  # mjSTATE_INTEGRATION: time, then qpos

    def physics(self) -> float:
        """Physics steps per second of the replay (from the start state, the recorded controls)."""
        self.sims.state[:] = self.start
        self.sims.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)
        ctrl = self.sims.bind("ctrl")
        start = time.perf_counter()
        for k in range(self.ctrl.shape[1]):
            ctrl[:, self.muscles] = self.ctrl[:, k]
            self.sims.step(nstep=self.nstep, stage=mujoco.mjtStage.mjSTAGE_VEL)
        return self.ctrl.shape[1] * self.nstep * self.sims.nsim / (time.perf_counter() - start)

    def closed_loop(self) -> float:
        """Physics steps per second of the closed loop over the same window from the same state."""
        self.loop.body.set_state(self.start)
        return self.loop.span(self.neural.clone(), self.t0, self.window)

    def difference(self) -> float:
        """The largest difference of the final ``qpos`` of the replay and of the closed loop."""
        return float(np.abs(self.sims.state[:, self.qpos] - self.end[:, self.qpos]).max())


def compare(raw: RawStepping, loop: ClosedLoop, rounds: int, seconds: float, window: float) -> dict:
    """Alternate ``rounds`` of the replayed physics and the closed loop over the same window, and
    of raw stepping at rest; the best rates and the median ratios."""
    replay = ReplayedPhysics(loop, window)
    pairs, rest = [], []
    for _ in range(rounds):
        pairs.append((replay.physics(), replay.closed_loop()))
        rest.append(raw.rate(seconds))
    return {
        "replay": max(r for r, _ in pairs),
        "loop": max(c for _, c in pairs),
        "ratio": statistics.median(c / r for r, c in pairs),
        "raw": max(rest),
        "raw ratio": statistics.median(c for _, c in pairs) / statistics.median(rest),
        "difference": replay.difference(),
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
    parser.add_argument("--seconds", type=float, default=1.0, help="wall-clock seconds per round of physics at rest")
    parser.add_argument("--compile", action="store_true", help="also time the torch.compile'd closed loop")
    parser.add_argument("--batches", default="1,32")
    parser.add_argument("--bodies", default="swimmer,quadruped")
    parser.add_argument("--profile", action="store_true", help="cProfile the default (fused) closed loop at batch 32")
    parser.add_argument("--piece", type=float, default=1.0, help="simulated seconds per Simulator.run")
    parser.add_argument("--window", type=float, default=2.0, help="simulated seconds replayed (whole pieces)")
    parser.add_argument("--modes", default="eager,fused,fused-batch", help="comma list of the closed loop's modes")
    args = parser.parse_args()
    pieces = args.window / args.piece
    if pieces < 1 or abs(pieces - round(pieces)) > 1e-9:
        parser.error(f"--window {args.window} is not a whole number of --piece {args.piece}")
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
                found = compare(raw, loop, args.rounds, args.seconds, args.window)
                line += (
                    f"  | {mode} {found['loop'] / 1e3:6.1f} k steps/s: ratio {found['ratio']:.2f} to its replayed"
                    f" physics ({found['replay'] / 1e3:.1f} k, qpos apart {found['difference']:.1e}),"
                    f" {found['raw ratio']:.2f} to physics at rest"
                )
                if stepping != "eager":
                    line += f" (first second {loop.first_second:.0f} s)"
                if args.profile and batch == 32 and mode == "fused":
                    profiled = profile(loop, 2.0)
            print(f"{line}  | physics at rest {found['raw'] / 1e3:6.1f} k steps/s", flush=True)
            if args.profile and batch == 32 and "fused" in modes:
                print(profiled, flush=True)


if __name__ == "__main__":
    main()
