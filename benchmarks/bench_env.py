"""The TorchRL environment against the simulator, and a short run against a long one.

The paper's mass-spring circuit (Figure 1, learning on) at batch 64 as
:class:`~neurobody.envs.CircuitEnv` with the CPGs' ``z`` as the action and 10 RK4 steps per
environment step (a policy's loop, and ``env.rollout`` with its bookkeeping), against
:class:`~neurobody.simulator.Simulator` (``stepping="fused"``) on the same circuit and batch, both
in system-steps per second; and at batch 8, 100 steps continued in memory
(:class:`~neurobody.live.LiveRun`, one call of the fused step) and a 100-step ``Simulator.run``
(which checks and packs a state TensorDict, logs events, records samples and returns a
:class:`~neurobody.recording.Run`), each against a 100,000-step run: a call's fixed cost; and a
Lyapunov exponent renormalised every 100 steps (two live runs). The sides of each ratio
alternate in short rounds, so that a shared machine's load hits them alike; the ratio is the
median. Goals: the environment >= 0.5 of the simulator; 100 steps at a time >= 0.8 of a long
run.

    python -m benchmarks.bench_env [--rounds 5] [--batch 64] [--control-steps 10] [--eager]

``--eager`` adds the environment stepping eagerly (``fused=False``), the path it had before.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from neurobody import LiveRun, Simulator
from neurobody.analysis import lyapunov_of_circuit
from neurobody.architectures import PaperConfig
from neurobody.envs import CircuitEnv
from neurobody.experiments.massspring import massspring_circuit

DT = 0.01
OBSERVED = ["phase.phi", "performance.E", "controller.mu"]


def circuit(batch: int):
    phases = (2 * torch.rand(batch, 3, generator=torch.Generator().manual_seed(0), dtype=torch.float64) - 1) * 3.14
    return massspring_circuit(PaperConfig(learning=1.0), initial_phase=phases)


def env_rate(env: CircuitEnv, steps: int, rollout: bool = False) -> float:
    """System-steps per second of ``steps`` environment steps with a constant action: a policy's
    loop (the action set on the last step's ``"next"``, which is stepped), or ``env.rollout``."""
    action = torch.full((env.batch_size[0], 1), 0.6, dtype=torch.float64)
    td = env.reset()
    start = time.perf_counter()
    if rollout:
        env.rollout(steps, lambda td: td.set("action", action), break_when_any_done=False)
    else:
        for _ in range(steps):
            td = env.step(td.set("action", action))["next"]
    return env.batch_size[0] * env.control_steps * steps / (time.perf_counter() - start)


def run_rate(sim: Simulator, state, steps: int, repeats: int) -> float:
    """System-steps per second of ``repeats`` runs of ``steps`` steps."""
    start = time.perf_counter()
    for _ in range(repeats):
        sim.run(state, steps * DT)
    return state.batch_size[0] * steps * repeats / (time.perf_counter() - start)


def live_rate(live: LiveRun, steps: int, repeats: int) -> float:
    """System-steps per second of ``repeats`` calls of ``steps`` steps of a live run."""
    start = time.perf_counter()
    for _ in range(repeats):
        live.advance(steps)
    return live.yc.shape[-1] * steps * repeats / (time.perf_counter() - start)


def lyapunov_rate(sim: Simulator, state, intervals: int) -> float:
    """System-steps per second of a Lyapunov exponent (a reference and a displaced copy)
    renormalised every 100 steps."""
    start = time.perf_counter()
    lyapunov_of_circuit(sim, state, intervals * 100 * DT, 100 * DT)
    return 2 * state.batch_size[0] * 100 * intervals / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--batch", type=int, default=64)
    parser.add_argument("--control-steps", type=int, default=10)
    parser.add_argument("--eager", action="store_true", help="also time the environment stepping eagerly")
    args = parser.parse_args()
    torch.set_num_threads(1)
    b, k = args.batch, args.control_steps
    envs = {"fused": CircuitEnv(circuit(b), "cpg.z", OBSERVED, "performance.E", batch=b, dt=DT, control_steps=k)}
    if args.eager:
        envs["eager"] = CircuitEnv(
            circuit(b), "cpg.z", OBSERVED, "performance.E", batch=b, dt=DT, control_steps=k, fused=False
        )
    c = circuit(b)
    sim = Simulator(c, DT, record=["performance.E"], every=100, chunk=5000, stepping="fused", progress=False)
    state = c.initial_state(b)
    small = circuit(8)
    short_sim = Simulator(small, DT, record=["performance.E"], every=100, chunk=5000, stepping="fused", progress=False)
    short_state = small.initial_state(8)
    # compile and warm up every path
    for env in envs.values():
        env_rate(env, 3)
    env_rate(envs["fused"], 3, rollout=True)
    run_rate(sim, state, 1000, 1)
    run_rate(short_sim, short_state, 100, 3)
    live = LiveRun(short_sim, short_state, read=["performance.E"])
    live_rate(live, 100, 3)
    lyapunov_rate(short_sim, short_state, 2)
    names = [*(f"env {n}" for n in envs), "rollout", "simulator", "live", "lyapunov", "short", "long"]
    rates: dict[str, list[float]] = {name: [] for name in names}
    for _ in range(args.rounds):
        for name, env in envs.items():
            rates[f"env {name}"].append(env_rate(env, 200))
        rates["rollout"].append(env_rate(envs["fused"], 200, rollout=True))
        rates["simulator"].append(run_rate(sim, state, 20_000, 1))
        rates["live"].append(live_rate(live, 100, 200))
        rates["lyapunov"].append(lyapunov_rate(short_sim, short_state, 100))
        rates["short"].append(run_rate(short_sim, short_state, 100, 50))
        rates["long"].append(run_rate(short_sim, short_state, 100_000, 1))
    median = {name: statistics.median(r) for name, r in rates.items()}
    print(f"batch {b}, {k} RK4 steps per environment step, one thread, {args.rounds} rounds (medians):")
    for name in envs:
        ratio = median[f"env {name}"] / median["simulator"]
        print(
            f"  env ({name}), a policy's loop: {median[f'env {name}']:.3g} system-steps/s = {ratio:.2f} x the simulator"
        )
    ratio = median["rollout"] / median["simulator"]
    print(f"  env (fused) through env.rollout: {median['rollout']:.3g} = {ratio:.2f} x")
    print(f"  simulator (fused, runs of 20,000 steps): {median['simulator']:.3g} system-steps/s")
    long = median["long"]
    print(f"batch 8, a 100,000-step Simulator.run: {long:.3g} system-steps/s; 100 steps at a time:")
    print(f"  LiveRun.advance(100): {median['live']:.3g} = {median['live'] / long:.2f} x")
    print(f"  Simulator.run of 100 steps: {median['short']:.3g} = {median['short'] / long:.2f} x")
    ratio = median["lyapunov"] / long
    print(f"  lyapunov_of_circuit, renormalised every 100 steps: {median['lyapunov']:.3g} = {ratio:.2f} x")


if __name__ == "__main__":
    main()
