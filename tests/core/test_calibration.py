"""The calibration tool (neurobody.calibration): CMA-ES over batched candidates recovers known
parameters of a small circuit; bounds, NaN candidates, sensitivity and the saved result."""

import math

import pytest
import torch

from neurobody import Simulator
from neurobody.block import Block, Port, register_parameters
from neurobody.calibration import CalibrationResult, FreeParameter, calibrate, sensitivity
from neurobody.circuit import Circuit


class Relax(Block):
    """dy/dt = rate (level - y), y(0) = 0: y(t) = level (1 - exp(-rate t))."""

    def __init__(self, rate, level):
        super().__init__()
        register_parameters(self, 1, rate=rate, level=level)
        self.state_ports = (Port("y", (1,)),)
        self.input_ports = ()
        self.output_ports = (Port("y", (1,), feedthrough=False),)

    def derivative(self, state, inputs):
        return {"y": self.rate * (self.level - state["y"])}

    def state_output(self, state):
        return {"y": state["y"]}

    def initial_state(self, batch, dtype, device):
        return {"y": torch.zeros(batch, 1, dtype=dtype, device=device)}


TRUE = {"rate": 1.3, "level": 0.7}
TIMES = (0.5, 2.0)


def evaluate(values: torch.Tensor) -> dict[str, torch.Tensor]:
    """All candidates as one batch of the circuit: the squared error of y at TIMES."""
    circuit = Circuit({"relax": Relax(values[:, 0], values[:, 1])})
    sim = Simulator(circuit, 0.05, record=["relax.y"], every=10, progress=False)
    run = sim.run(circuit.initial_state(len(values)), TIMES[-1])
    t = run.records["time"][0]
    y = run.records["relax", "y"][:, :, 0]
    terms = {}
    for k, when in enumerate(TIMES):
        target = TRUE["level"] * (1 - math.exp(-TRUE["rate"] * when))
        i = int(torch.argmin((t - when).abs()))
        terms[f"y{k}"] = (y[:, i] - target) ** 2
    return terms


PARAMS = [FreeParameter("rate", 0.2, 4.0, printed=1.0), FreeParameter("level", 0.1, 2.0)]


def test_recovers_known_parameters_of_a_small_circuit(tmp_path):
    result = calibrate(evaluate, PARAMS, {"y0": 1.0, "y1": 1.0}, generations=40, population=8, seed=1)
    assert result.parameters["rate"] == pytest.approx(TRUE["rate"], abs=0.03)
    assert result.parameters["level"] == pytest.approx(TRUE["level"], abs=0.01)
    assert result.objective < 1e-6
    assert set(result.terms) == {"y0", "y1"}
    assert result.evaluations == 40 * 8
    # the history's best never rises
    best = [h["best"] for h in result.history]
    assert all(b1 <= b0 for b0, b1 in zip(best, best[1:], strict=False))
    # rate leaves its "printed" 1.0: a departure; level has no printed value
    assert set(result.departures) == {"rate"}
    # at the optimum the objective is flat
    assert abs(result.sensitivity["rate"]["objective"]) < 0.02
    assert set(result.sensitivity) == {"rate", "level"}
    result.save(tmp_path / "fit.json")
    assert CalibrationResult.load(tmp_path / "fit.json") == result


def test_sensitivity_of_a_known_function():
    params = [FreeParameter("a", 0.0, 2.0), FreeParameter("b", -1.0, 1.0)]

    def quad(v):
        return {"f": 3 * v[:, 0] + v[:, 1] ** 2}

    s = sensitivity(quad, params, {"a": 1.0, "b": 0.5}, {"f": 1.0}, step=0.05)
    # per unit of the range: d f / d a * 2, d f / d b * 2
    assert s["a"]["f"] == pytest.approx(6.0)
    assert s["b"]["f"] == pytest.approx(2.0)
    assert s["a"]["objective"] == pytest.approx(6.0)


def test_one_parameter_and_nan_candidates():
    params = [FreeParameter("x", -2.0, 2.0, start=1.5)]

    def f(v):
        x = v[:, 0]
        # candidates below -1 fail (NaN): they must not win
        return {"f": torch.where(x < -1, torch.nan, (x - 0.3) ** 2)}

    result = calibrate(f, params, {"f": 1.0}, generations=30, population=6, with_sensitivity=False)
    assert result.parameters["x"] == pytest.approx(0.3, abs=0.01)
    assert result.sensitivity == {}


def test_bad_input_names_what_is_wrong():
    with pytest.raises(ValueError, match="low < high"):
        FreeParameter("x", 1.0, 1.0)
    with pytest.raises(ValueError, match="printed 5"):
        FreeParameter("x", 0.0, 1.0, printed=5)
    with pytest.raises(ValueError, match="unique"):
        calibrate(lambda v: {}, [FreeParameter("x", 0, 1), FreeParameter("x", 0, 1)], {})
    with pytest.raises(KeyError, match="no term"):
        calibrate(lambda v: {"f": v[:, 0]}, [FreeParameter("x", 0, 1)], {"g": 1.0}, generations=1)
