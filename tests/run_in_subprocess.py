"""Streamed runs for the crash-safety and determinism tests, made in a process of their own.

    python -m tests.run_in_subprocess crash OUT --kill-at K   # SIGKILL itself at the recorder's K-th write
    python -m tests.run_in_subprocess crash OUT --steps N     # a long run, for a kill from outside
    python -m tests.run_in_subprocess paper OUT --seed S      # a seeded run of the paper's circuit; prints its digest
    python -m tests.run_in_subprocess robot OUT --robot swimmer --kill-at K   # a fused co-simulation, killed
    python -m tests.run_in_subprocess explore OUT --kill-at K   # the swimmer recipe's segmented exploration

The writes counted by ``--kill-at`` are every call of the recorder's file-writing steps (a
sample, an events or state-row write, the meta's atomic replace); at the
K-th one the process writes half of what that call would write, then kills itself, so the folder
is left as a crash in the middle of that write would leave it.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import signal
from pathlib import Path

import torch

from neurobody import Circuit, Simulator
from neurobody import recording as rec
from neurobody.recording import Recorder, Run
from tests.helpers import CrossingCounter, Oscillator

#: the crash test's run: steps, sampled every EVERY, in chunks of CHUNK, a checkpoint after each chunk
STEPS, EVERY, CHUNK, DT = 400, 10, 5, 0.05


def crash_simulator(checkpoint_seconds: float = 0.0) -> Simulator:
    """Three oscillators with crossing counters (events), by default a checkpoint after every chunk."""
    omega = torch.tensor([1.0, 2.0, 7.0], dtype=torch.float64)
    circuit = Circuit(
        {"osc": Oscillator(omega=omega), "count": CrossingCounter()},
        wires=["osc.q -> count.u"],
        constants={"osc.f": 0.0},
    )
    return Simulator(
        circuit,
        dt=DT,
        record=["osc.q", "count.count"],
        every=EVERY,
        chunk=CHUNK,
        checkpoint_seconds=checkpoint_seconds,
        progress=False,
    )


def crash_run(out: Path, steps: int = STEPS) -> Run:
    sim = crash_simulator()
    return sim.run(sim.circuit.initial_state(3), steps * DT, out_dir=out)


def count_writes(kill_at: int | None = None, patch=setattr) -> list[int]:
    """Wrap the recorder's writes (in this process, with ``patch(owner, name, value)``: a test
    passes ``monkeypatch.setattr``) so that the ``kill_at``-th one is cut half way by a SIGKILL;
    returns the running count (one entry) for a caller that only counts."""
    calls = [0]

    def hook(original, partial):
        def wrapped(*args, **kwargs):
            calls[0] += 1
            if calls[0] == kill_at:
                partial(*args, **kwargs)
                os.kill(os.getpid(), signal.SIGKILL)
            return original(*args, **kwargs)

        return wrapped

    write_at, write_atomic, sample, sample_many = (
        rec._write_at,
        rec._write_atomic,
        Recorder.sample,
        Recorder.sample_many,
    )
    patch(rec, "_write_at", hook(write_at, lambda path, offset, data: write_at(path, offset, data[: len(data) // 2])))
    patch(
        rec,
        "_write_atomic",
        hook(
            write_atomic,
            lambda path, text, sync=False: path.with_name(path.name + ".tmp").write_text(text[: len(text) // 2]),
        ),
    )

    def half_sample(self, t, values):
        # one key of the sample written, the others not: a sample cut in the middle
        key, v = next(iter(values.items()))
        self.records[key][:, self.samples] = v

    def half_samples(self, times, values):
        key, v = next(iter(values.items()))
        self.records[key][:, self.samples : self.samples + len(times) // 2 + 1] = v[: len(times) // 2 + 1].transpose(
            0, 1
        )

    patch(Recorder, "sample", hook(sample, half_sample))
    patch(Recorder, "sample_many", hook(sample_many, half_samples))
    return calls


#: the robot resume test's co-simulation: copies, simulated seconds, neural steps per control step
ROBOT_BATCH, ROBOT_SECONDS, ROBOT_CONTROL = 2, 3.0, 2


def robot_simulator(robot: str, fused: bool = True, checkpoint_seconds: float = 0.0) -> Simulator:
    """A co-simulation of ``robot`` ("swimmer" or "quadruped"), fused (the physics inside the C++
    loop) or eager: ROBOT_BATCH copies, one basic and one learning, from seeded phases, its first
    limb weakened half way (a damage schedule), a checkpoint after every call of the stepper by
    default."""
    from bodies.mujoco import MuscleDamage
    from neurobody.architectures import paper_circuit
    from neurobody.body import HeldBody
    from neurobody.experiments.robot_engine import EXPLORATION_KEYS, robot_config
    from neurobody.experiments.robot_registry import load_robot

    spec = load_robot(robot)
    body = spec.make_body(ROBOT_BATCH)
    body.set_damage([MuscleDamage(ROBOT_SECONDS / 2, (body.muscle_map.pairs[0].joint,), 0.3)])
    learning = torch.tensor([0.0, 1.0], dtype=torch.float64)
    config = robot_config(spec.tau, speed_scale=20.0, learning=learning)
    gen = torch.Generator().manual_seed(7)
    phases = (2 * torch.rand(ROBOT_BATCH, body.n_muscles, generator=gen, dtype=torch.float64) - 1) * torch.pi
    circuit = paper_circuit(HeldBody.like(body), config, initial_phase=phases)
    return Simulator(
        circuit,
        config.dt,
        record=EXPLORATION_KEYS,
        every=10,
        control_steps=ROBOT_CONTROL,
        body=body,
        stepping="fused" if fused else "eager",
        checkpoint_seconds=checkpoint_seconds,
        progress=False,
    )


def robot_run(robot: str, out: Path, fused: bool = True, seconds: float = ROBOT_SECONDS) -> Run:
    sim = robot_simulator(robot, fused)
    return sim.run(sim.circuit.initial_state(ROBOT_BATCH), seconds, out_dir=out)


def recipe_exploration(folder: Path | None):
    """The swimmer recipe's exploration (``explore``: 2 systems, 3 s in segments of 1 s),
    streamed to segment run folders in ``folder`` (``None``: in memory)."""
    from neurobody.experiments.robot_engine import RobotSettings, explore, robot_config
    from neurobody.experiments.robot_registry import load_robot

    swimmer = load_robot("swimmer")
    settings = RobotSettings(seeds=2, duration=3.0, checkpoint=1.0, speed_scale=20.0, video=False)
    config = robot_config(swimmer.tau, speed_scale=20.0, learning=torch.tensor([0.0, 1.0], dtype=torch.float64))
    return explore(swimmer, settings, config, folder)


def digest(run: Run) -> str:
    """A SHA-256 of a run's records, events and state (keys, dtypes, values)."""
    h = hashlib.sha256()
    for td in (run.records, run.state):
        for key in sorted(td.keys(include_nested=True, leaves_only=True), key=str):
            h.update(f"{key}:{td[key].dtype}".encode())
            h.update(td[key].contiguous().numpy().tobytes())
    for name in sorted(run.events):
        for part in (run.events[name].batch, run.events[name].time, run.events[name].values):
            h.update(name.encode())
            h.update(part.contiguous().numpy().tobytes())
    return h.hexdigest()


def paper_run(out: Path, seed: int, steps: int = 200) -> Run:
    """The paper's circuit (2 basic and 2 learning systems from seeded random phases)."""
    from neurobody.analysis.phase_space import random_phases
    from neurobody.architectures import PaperConfig
    from neurobody.experiments.massspring import massspring_circuit

    learning = torch.tensor([0.0, 0.0, 1.0, 1.0], dtype=torch.float64)
    circuit = massspring_circuit(PaperConfig(learning=learning), initial_phase=random_phases(4, seed))
    record = ["controller.mu", "performance.E", "phase.phi", "plasticity.w", "body.com_pos"]
    sim = Simulator(circuit, dt=0.05, record=record, every=10, chunk=10, progress=False)
    return sim.run(circuit.initial_state(4), steps * 0.05, out_dir=out)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("what", choices=["crash", "paper", "robot", "explore"])
    p.add_argument("out", type=Path)
    p.add_argument("--kill-at", type=int)
    p.add_argument("--steps", type=int, default=STEPS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robot", choices=["swimmer", "quadruped"], default="swimmer")
    p.add_argument("--eager", action="store_true", help="the robot run stepped eagerly (not fused)")
    args = p.parse_args()
    torch.set_num_threads(1)
    if args.what == "crash":
        if args.kill_at is not None:
            count_writes(args.kill_at)
        crash_run(args.out, args.steps)
    elif args.what == "robot":
        if args.kill_at is not None:
            count_writes(args.kill_at)
        robot_run(args.robot, args.out, fused=not args.eager)
    elif args.what == "explore":
        if args.kill_at is not None:
            count_writes(args.kill_at)
        recipe_exploration(args.out)
    else:
        print(digest(paper_run(args.out, args.seed)))


if __name__ == "__main__":
    main()
