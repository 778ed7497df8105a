"""The explicit co-simulation of the paper's architecture with MuJoCo bodies (sections 4.5-4.6):
batched runs equal single runs, the scheme is recorded, an unstable body stops the run with its
data saved, and the exploration recipes run end to end (Figures 11-16)."""

from __future__ import annotations

import json
import math
import os

import mujoco
import pytest
import torch

from bodies.mujoco import BodyUnstableError, MujocoBody
from bodies.swimmer import swimmer_body
from neurobody import Simulator
from neurobody.architectures import PaperConfig, paper_circuit
from neurobody.blocks.constants import PERIOD
from neurobody.body import ExternalBody, HeldBody
from neurobody.experiments.robots import RobotExploration
from neurobody.recording import Run
from tests.helpers import RECIPES

TAU = 0.2
KEYS = ["performance.E", "controller.mu", "controller.E_d", "cpg.x", "body.com_pos", "body.ib", "plasticity.weights"]


def closed_loop(body: ExternalBody, learning, phases: torch.Tensor) -> Simulator:
    """The paper's architecture (Figure 1, speed performance of eqs 24-25) around ``body``."""
    cfg = PaperConfig(performance="speed", tau=TAU, period=PERIOD * TAU, speed_scale=27.0, learning=learning)
    circuit = paper_circuit(HeldBody.like(body), cfg, initial_phase=phases)
    return Simulator(circuit, 0.01, record=KEYS, every=2, control_steps=2, body=body, progress=False)


def test_batched_cosimulation_equals_single_runs():
    gen = torch.Generator().manual_seed(3)
    phases = (2 * torch.rand(3, 6, generator=gen, dtype=torch.float64) - 1) * math.pi
    learning = torch.tensor([0.0, 1.0, 1.0], dtype=torch.float64)
    sim = closed_loop(swimmer_body(batch=3), learning, phases)
    batched = sim.run(sim.circuit.initial_state(3), 2.0)
    for b in range(3):
        single_sim = closed_loop(swimmer_body(batch=1), float(learning[b]), phases[b : b + 1])
        single = single_sim.run(single_sim.circuit.initial_state(1), 2.0)
        for key in KEYS:
            block, port = key.split(".")
            torch.testing.assert_close(
                batched.records[block, port][b : b + 1], single.records[block, port], rtol=0, atol=1e-10
            )
    assert float(batched.records["body", "com_pos"][:, -1, :2].norm(dim=-1).min()) > 1e-3  # they did swim


def test_run_records_its_scheme(tmp_path):
    body = swimmer_body(batch=1)
    sim = closed_loop(body, 0.0, torch.zeros(1, 6, dtype=torch.float64))
    run = sim.run(sim.circuit.initial_state(1), 0.1, out_dir=tmp_path / "run")
    for meta in (run.meta, Run.load(tmp_path / "run").meta):
        assert meta["scheme"] == (
            "explicit co-simulation: control step 0.02 s = 2 rk4 neural steps of 0.01 s with the body's"
            " outputs held, then the body advances (physics step 0.001 s)"
        )
    assert body.time == pytest.approx(0.1)


HINGE = """<mujoco>
  <option gravity="0 0 0" timestep="0.002"/>
  <worldbody>
    <body name="arm">
      <joint name="hinge" type="hinge" axis="0 0 1"/>
      <geom type="capsule" size="0.01" fromto="0 0 0 0.2 0 0"/>
    </body>
  </worldbody>
</mujoco>"""


class StiffensAt(ExternalBody):
    """A hinge body whose muscles become a million times too stiff for its step at ``t_bad``."""

    def __init__(self, t_bad: float):
        self.body = MujocoBody(HINGE, ["hinge"], batch_size=2, stiffness_scale=0.01, damping=0.001, backend="loop")
        self.n_muscles, self.com_dim, self.batch_size = 2, 3, 2
        self.physics_dt, self.t_bad = self.body.physics_dt, t_bad

    def reset(self) -> None:
        self.body.reset()

    def observe(self):
        return self.body.observe()

    def advance(self, command, duration):
        if self.body.time >= self.t_bad - 1e-9:  # the loop backend steps the very model it was given
            self.body.model.actuator_gainprm[:, :2] *= 1e6
            self.body.model.actuator_biasprm[:, :3] *= 1e6
            self.t_bad = math.inf
        self.body.advance(command, duration)


def test_unstable_body_stops_the_run_and_keeps_the_records(tmp_path):
    body = StiffensAt(t_bad=0.2)
    sim = closed_loop(body, 0.0, torch.tensor([[0.0, math.pi], [1.0, 2.0]], dtype=torch.float64))
    with pytest.raises(BodyUnstableError, match=r"diverged .* in batch elements \[0, 1\]") as err:
        sim.run(sim.circuit.initial_state(2), 1.0, out_dir=tmp_path / "run")
    assert err.value.indices == (0, 1)
    saved = Run.load(tmp_path / "run")
    assert not saved.complete
    # every control step before the failure was recorded (the samples at 0, 0.02, ..., 0.2 s)
    assert saved.records["time"][0].tolist() == pytest.approx([0.02 * k for k in range(11)])
    assert saved.t == pytest.approx(0.2) and saved.steps == 20
    assert torch.isfinite(saved.records["performance", "E"]).all()
    # the saved state is the last one before the failing control step, where the records end
    torch.testing.assert_close(saved.state["cpg", "x"], saved.records["cpg", "x"][:, -1], rtol=0, atol=0)


def _recipe(name: str, monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    return __import__(name)


def _gl_available() -> str | None:
    try:
        mujoco.Renderer(swimmer_body().model, height=16, width=16).close()
    except Exception as err:  # noqa: BLE001 - any GL failure means no backend on this machine
        return str(err)
    return None


@pytest.mark.slow
@pytest.mark.parametrize(
    "recipe, snapshots, scale",
    [("swimmer_explore", "fig13_best_snapshots.png", 27.0), ("quadruped_explore", "fig16_best_snapshots.png", 9.0)],
)
def test_recipe_smoke(recipe, snapshots, scale, tmp_path, monkeypatch):
    module = _recipe(recipe, monkeypatch)
    out = tmp_path / recipe
    args = ["--out", str(out), "--seeds", "2", "--duration", "3", "--checkpoint", "1", "--window", "1"]
    summary = module.main(args + ["--speed-scale", str(scale), "--video-size", "160x128"])
    for name in ("time_courses.png", "fig11_limb_phases.png", "fig12_visits.png", snapshots, "fig15_oscillations.png"):
        assert (out / name).stat().st_size > 0, name
    saved = json.loads((out / "summary.json").read_text())
    assert RobotExploration.load(out / "summary.json").to_json() == saved
    assert saved["simulated_time_s"] == pytest.approx(3.0)
    assert saved["seeds"] == {"basic": [0], "learning": [1]}
    assert summary["best_behaviour"]["replay_max_abs_E_difference"] == 0.0
    assert 0 < saved["best_behaviour"]["window_path"]["straightness"] <= 1
    with pytest.raises(SystemExit, match="not empty"):
        module.main(["--out", str(out)])
    reason = _gl_available()
    if reason is not None:
        assert saved["video"] is None
        pytest.skip(f"no OpenGL backend (MUJOCO_GL={os.environ.get('MUJOCO_GL')}), no MP4 rendered: {reason}")
    assert saved["render_error"] is None
    assert (out / "best_behaviour.mp4").stat().st_size > 0
