"""Exploration under noise (:mod:`neurobody.experiments.noise`): the noise is wired where it
belongs, level 0 is the noiseless run bit for bit, and a tiny study writes its tables and figure
(seconds; verdicts without meaning)."""

from __future__ import annotations

import json

import pytest
import torch

from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit
from neurobody.experiments.noise import (
    NoiseSettings,
    NoiseStudy,
    noise_study,
    noisy_circuit,
    plot_noise_study,
    statistics_table,
)
from neurobody.experiments.runs import Stepping

PHASES = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0]], dtype=torch.float64)
CONFIG = PaperConfig(learning=torch.tensor([0.0, 1.0]), dt=0.05)


def test_noise_reaches_every_reader_of_the_afferents_and_the_body():
    wires = noisy_circuit(massspring_circuit(CONFIG, initial_phase=PHASES), 0.05, 0.1, 1.0).describe()["wires"]
    sources = {w.split(" -> ")[1]: w.split(" -> ")[0] for w in wires}
    assert sources["sam.ia"] == "sensor_noise.ia" and sources["sam.ii"] == "sensor_noise.ii"
    assert sources["alpha.afferents"] == sources["plasticity.afferents"] == "sensor_noise.afferents"
    assert sources["body.command"] == "motor_noise.alpha"
    assert sources["plasticity.target"] == "alpha.alpha"  # the neuron's own activity stays clean
    assert sources["sensor_noise.afferents"] == "afferents.afferents"


def test_level_zero_is_the_noiseless_run_bit_for_bit():
    record = ["performance.E", "controller.mu", "body.pos", "plasticity.w", "phase.phi", "alpha.alpha"]
    runs = []
    for circuit in (
        massspring_circuit(CONFIG, initial_phase=PHASES),
        noisy_circuit(massspring_circuit(CONFIG, initial_phase=PHASES), 0.05, 0.0, 1.0),
    ):
        sim = Simulator(circuit, 0.05, record=record, every=20, progress=False)
        runs.append(sim.run(circuit.initial_state(2), 10.0))
    plain, noisy = runs
    for key in plain.records.keys(True, True):
        assert torch.equal(plain.records[key], noisy.records[key]), key
    for name, ev in plain.events.items():
        assert torch.equal(ev.values, noisy.events[name].values), name


@pytest.mark.slow
def test_a_tiny_study_writes_its_tables_and_figure(tmp_path):
    settings = NoiseSettings(
        levels=(0.0, 0.5), periods=3.5, seeds=2, seed_sets=(0, 1), every=50, wave_grid=2, wave_revolutions=2.0
    )
    study = noise_study(settings, tmp_path, Stepping(progress=False))
    assert [c["level"] for c in study.cells] == [0.0, 0.0, 0.5, 0.5]
    assert study.cells[0]["search"] is None and "basic: best E in a visit" in study.cells[2]["search"]
    assert [w["level"] for w in study.waves] == [0.0, 0.5]
    table = statistics_table(study)
    assert table.count("\n| 0.5 | 1 |") == 2  # one row in the claims' table, one in the search's
    study.save(tmp_path / "summary.json")
    again = NoiseStudy.load(tmp_path / "summary.json")
    assert statistics_table(again) == table
    plot_noise_study(again, tmp_path / "noise.png")
    assert (tmp_path / "noise.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "summary.json").read_text())["settings"]["levels"] == [0.0, 0.5]


@pytest.mark.parametrize(
    ("changes", "message"),
    [({"levels": ()}, "levels must be"), ({"tau": 0.0}, "tau must be > 0"), ({"preset": "none"}, "unknown preset")],
)
def test_bad_settings_are_named(changes, message):
    with pytest.raises(ValueError, match=message):
        NoiseSettings(**changes)
