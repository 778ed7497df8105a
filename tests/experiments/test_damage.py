"""Damage to a MuJoCo body mid-run (:class:`~bodies.mujoco.MuscleDamage`) and the
re-adaptation study around it (:mod:`neurobody.experiments.damage`): the schedule changes the body
at its time and only then, on either backend and through the closed loop; a restored state brings
the gains of its time back; bad input fails clearly; the recovery statistics; the recipes end to end."""

from __future__ import annotations

import importlib
import json
import math

import numpy as np
import pytest
import torch

from bodies.mujoco import MuscleDamage, MuscleMapError
from bodies.quadruped import quadruped_body
from bodies.swimmer import swimmer_body
from neurobody import Simulator
from neurobody.architectures import PaperConfig, paper_circuit
from neurobody.blocks.constants import PERIOD
from neurobody.body import HeldBody
from neurobody.experiments.damage import (
    DamageSettings,
    DamageStudy,
    SystemRecovery,
    held_gait,
    period_average,
    recovery_statistics,
    recovery_time,
)
from tests.helpers import RECIPES

LEG = ("hip_h_front_left", "hip_v_front_left")
CONTROL = 0.02


def _commands(steps: int, batch: int, muscles: int) -> list[torch.Tensor]:
    gen = torch.Generator().manual_seed(7)
    return [torch.randn(batch, muscles, generator=gen, dtype=torch.float64) for _ in range(steps)]


def _drive(body, commands, duration=CONTROL) -> tuple[list, list]:
    """Advance through ``commands``; the joint positions and muscle forces after each."""
    qpos, force = [], []
    for u in commands:
        body.advance(u, duration)
        qpos.append(body._sim.qpos.copy())
        force.append(body.muscle_force())
    return qpos, force


@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_damage_changes_the_body_at_its_time_and_only_then(backend):
    intact = quadruped_body(batch=2, body_kwargs={"backend": backend})
    damaged = quadruped_body(batch=2, body_kwargs={"backend": backend}).set_damage([MuscleDamage(0.1, LEG, 0.0)])
    commands = _commands(10, 2, 16)
    (q0, f0), (q1, f1) = _drive(intact, commands), _drive(damaged, commands)
    for k in range(4):  # up to t = 0.08 s: the same body
        np.testing.assert_array_equal(q0[k], q1[k])
        np.testing.assert_array_equal(f0[k], f1[k])
    legs = [intact.muscle_names.index(f"{j}_{side}") for j in LEG for side in ("flexor", "extensor")]
    assert np.all(f1[5][:, legs] == 0) and np.all(f0[5][:, legs] != 0)  # disabled from t = 0.1 s
    assert not np.allclose(q0[5], q1[5])
    others = np.setdiff1d(np.arange(16), legs)
    np.testing.assert_array_equal(damaged.strength()[legs], 0.0)
    np.testing.assert_array_equal(damaged.strength()[others], 1.0)


def test_damage_inside_a_control_step_takes_effect_at_its_physics_step():
    """A damage time between control steps splits the step: the same as stepping physics step by step."""
    schedule = [MuscleDamage(0.031, ("arm_0_flexor",), 0.5), MuscleDamage(0.05, ("arm_0", "arm_2"), 0.2)]
    coarse, fine = (swimmer_body(batch=2).set_damage(schedule) for _ in range(2))
    commands = _commands(5, 2, 6)
    q_coarse, _ = _drive(coarse, commands)
    per = round(CONTROL / fine.physics_dt)
    q_fine = [_drive(fine, [u] * per, fine.physics_dt)[0][-1] for u in commands]
    for a, b in zip(q_coarse, q_fine, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(coarse.strength(), [0.1, 0.2, 1, 1, 0.2, 0.2])  # factors multiply


def test_set_state_restores_the_gains_of_its_time():
    body = quadruped_body(batch=2).set_damage([MuscleDamage(0.1, LEG, 0.25)])
    intact_gain = body.model.actuator_gainprm.copy()
    commands = _commands(10, 2, 16)
    states = []
    for u in commands:
        states.append(body.get_state())
        body.advance(u, CONTROL)
    after = body._sim.qpos.copy()
    damaged_gain = body.model.actuator_gainprm.copy()
    body.set_state(states[2])  # t = 0.04 s, before the damage: intact again
    np.testing.assert_array_equal(body.strength(), 1.0)
    np.testing.assert_array_equal(body.model.actuator_gainprm, intact_gain)
    for u in commands[2:]:  # through the damage again: the same run
        body.advance(u, CONTROL)
    np.testing.assert_array_equal(body._sim.qpos, after)
    body.set_state(states[7])  # t = 0.14 s, after it
    np.testing.assert_array_equal(body.model.actuator_gainprm, damaged_gain)
    for u in commands[7:]:
        body.advance(u, CONTROL)
    np.testing.assert_array_equal(body._sim.qpos, after)
    body.reset()
    np.testing.assert_array_equal(body.strength(), 1.0)


def _closed_loop(body, learning, phases):
    cfg = PaperConfig(performance="speed", tau=0.2, period=PERIOD * 0.2, speed_scale=27.0, learning=learning)
    circuit = paper_circuit(HeldBody.like(body), cfg, initial_phase=phases)
    keys = ["performance.E", "controller.mu", "cpg.x", "body.com_pos", "body.ib"]
    return Simulator(circuit, 0.01, record=keys, every=2, control_steps=2, body=body, progress=False), keys


def test_batch_equals_singles_across_the_damage():
    schedule = [MuscleDamage(0.5, ("arm_1",), 0.0)]
    phases = (2 * torch.rand(2, 6, generator=torch.Generator().manual_seed(1), dtype=torch.float64) - 1) * math.pi
    learning = torch.tensor([0.0, 1.0], dtype=torch.float64)
    sim, keys = _closed_loop(swimmer_body(batch=2).set_damage(schedule), learning, phases)
    batched = sim.run(sim.circuit.initial_state(2), 1.0)
    intact_sim, _ = _closed_loop(swimmer_body(batch=2), learning, phases)
    intact = intact_sim.run(intact_sim.circuit.initial_state(2), 1.0)
    t = batched.records["time"][0]
    before, after = t <= 0.5 + 1e-9, t > 0.5 + 1e-9
    x, x0 = batched.records["cpg", "x"], intact.records["cpg", "x"]
    torch.testing.assert_close(x[:, before], x0[:, before], rtol=0, atol=0)
    assert (x[:, after] - x0[:, after]).abs().max() > 1e-6  # the damage shows in the loop
    for b in range(2):
        single_sim, _ = _closed_loop(swimmer_body(batch=1).set_damage(schedule), float(learning[b]), phases[b : b + 1])
        single = single_sim.run(single_sim.circuit.initial_state(1), 1.0)
        for key in keys:
            block, port = key.split(".")
            torch.testing.assert_close(
                batched.records[block, port][b : b + 1], single.records[block, port], rtol=0, atol=1e-10
            )


def test_bad_damage_is_refused_clearly():
    body = quadruped_body(batch=1)
    with pytest.raises(MuscleMapError, match="'knee'.*neither a muscle"):
        body.set_damage([MuscleDamage(1.0, ("knee",), 0.5)])
    with pytest.raises(ValueError, match="factor must be finite and >= 0"):
        MuscleDamage(1.0, LEG, -0.1)
    with pytest.raises(ValueError, match="factor must be finite"):
        MuscleDamage(1.0, LEG, math.nan)
    with pytest.raises(ValueError, match="time must be finite and >= 0"):
        MuscleDamage(-1.0, LEG, 0.5)
    with pytest.raises(ValueError, match="names no muscle"):
        MuscleDamage(1.0, (), 0.5)
    with pytest.raises(TypeError, match="MuscleDamage events"):
        body.set_damage([(1.0, LEG, 0.5)])
    assert body.damage == ()  # a refused schedule leaves the body intact
    with pytest.raises(ValueError, match="fraction"):
        DamageSettings(LEG, fraction=1.5)
    with pytest.raises(ValueError, match="baseline"):
        DamageSettings(LEG, time=50.0, baseline=100.0)
    with pytest.raises(ValueError, match="locking"):
        DamageSettings(LEG, locking=0.0)


def test_recovery_time_counts_from_the_fall_to_a_lasting_return():
    t = np.arange(0, 100, 0.5)
    e = np.where(t < 40, 1.0, 0.2) + np.where((t >= 60) & (t < 62), 0.8, 0) + np.where(t >= 70, 0.7, 0)
    # falls at 40 s; back above 0.8 for 2 s at 60 s (shorter than the hold) and for good at 70 s
    assert recovery_time(t, e, 40.0, 0.8, hold=5.0) == pytest.approx(30.0)
    assert recovery_time(t, e, 40.0, 0.8, hold=1.0) == pytest.approx(20.0)
    assert recovery_time(t, np.ones_like(t), 40.0, 0.8, hold=5.0) == 0.0  # never impaired
    assert recovery_time(t, np.where(t < 40, 1.0, 0.1), 40.0, 0.8, hold=5.0) is None
    e = np.arange(10.0)
    np.testing.assert_allclose(period_average(e, 3), [0, 0.5, 1, 2, 3, 4, 5, 6, 7, 8])


def test_a_held_gait_is_a_locked_pattern():
    gen = torch.Generator().manual_seed(0)
    locked = torch.tensor([3.0, -1.0]) + 0.1 * torch.randn(200, 2, generator=gen, dtype=torch.float64)
    gait = held_gait(locked, 0.9)
    assert gait is not None and gait[0] == pytest.approx(3.0, abs=0.05) and gait[1] == pytest.approx(-1.0, abs=0.05)
    drifting = torch.stack([torch.linspace(-math.pi, math.pi, 200, dtype=torch.float64), locked[:, 1]], dim=1)
    assert held_gait(drifting, 0.9) is None  # one limb's phase wanders: no gait


def _recipe(name: str, monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    return importlib.import_module(name)


@pytest.mark.slow
@pytest.mark.parametrize("recipe, limb", [("quadruped_damage", "back_right"), ("swimmer_damage", "arm_2")])
def test_damage_recipe_smoke(recipe, limb, tmp_path, monkeypatch):
    out = tmp_path / recipe
    args = ["--out", str(out), "--seeds", "2", "--duration", "5", "--damage-time", "2", "--baseline", "1"]
    args += ["--checkpoint", "1", "--window", "1", "--speed-scale", "9", "--video-size", "160x128"]
    summary = _recipe(recipe, monkeypatch).main(args + ["--stepping", "eager", "--limb", limb, "--factor", "0.3"])
    for name in ("damage_time_courses.png", "damage_limb_phases.png"):
        assert (out / name).stat().st_size > 0, name
    saved = json.loads((out / "summary.json").read_text())
    assert DamageStudy.load(out / "summary.json").to_json() == saved == summary
    assert saved["simulated_time_s"] == pytest.approx(5.0)
    assert saved["damage"]["factor"] == 0.3 and limb in saved["damage"]["joints"][0]
    assert saved["replay_max_abs_E_difference"] == 0.0  # replays from before and after the damage
    assert [s["learning"] for s in saved["systems"]] == [False, True]
    assert saved["statistics"]["all"]["systems"] == 2
    with pytest.raises(SystemExit):
        _recipe(recipe, monkeypatch).main(args + ["--out", str(tmp_path / "bad"), "--damage-time", "4.5"])


def test_recovery_statistics_of_known_systems():
    def system(b, rec, impaired=True, differs=None):
        return SystemRecovery(b, b, False, 1.0, 0.3, impaired, rec, 0.9, 0.9, None, None, None, differs)

    st = recovery_statistics([system(0, 10.0, differs=True), system(1, 30.0, differs=False), system(2, None)])
    assert (st["impaired"], st["recovered"], st["gaits_compared"], st["new_gaits"]) == (3, 2, 2, 1)
    assert st["recovery_time_s"] == {"median": 20.0, "min": 10.0, "max": 30.0}
