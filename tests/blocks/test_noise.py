"""The noise blocks (beyond the paper): the counter-based generator, the Ornstein-Uhlenbeck
process's known statistics over many systems, seeded reproducibility, batch against single
systems, a continued run's stream, and the sensor and motor noise on their signals.

Statistical tolerances: ``N`` independent samples of a unit normal give a mean within
``Z / sqrt(N)`` and a variance within ``Z sqrt(2 / N)`` (relative) with ``Z = 5`` (a false
failure about once in 1.7 million runs, and the streams are fixed by their seeds, so a pass is
reproducible); a correlation ``rho`` estimated from ``N`` pairs has a standard error
``(1 - rho**2) / sqrt(N)``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from neurobody import Circuit, Simulator
from neurobody.blocks.afferents import SensorNoise
from neurobody.blocks.motor import MotorNoise
from neurobody.blocks.noise import OrnsteinUhlenbeck, mix32, normals, uniforms
from neurobody.recording import Run

Z = 5.0
F64 = torch.float64


def lowbias32(x: int) -> int:
    """Chris Wellons' lowbias32 on Python integers, the reference of :func:`mix32`."""
    x ^= x >> 16
    x = (x * 0x7FEB352D) & 0xFFFFFFFF
    x ^= x >> 15
    x = (x * 0x846CA68B) & 0xFFFFFFFF
    return x ^ (x >> 16)


def ou_run(batch: int, duration: float, every: int, theta=2.0, sigma=1.0, dt=0.01, seed=3, method="rk4"):
    circuit = Circuit({"ou": OrnsteinUhlenbeck(1, sigma=sigma, theta=theta, dt=dt, seed=seed)})
    sim = Simulator(circuit, dt, method=method, record=["ou.eta"], every=every, progress=False)
    return sim.run(circuit.initial_state(batch), duration)


def test_mix32_is_lowbias32():
    values = [0, 1, 2, 12345, 2**31 - 1, 2**31, 2**32 - 1, 0xDEADBEEF]
    assert mix32(torch.tensor(values)).tolist() == [lowbias32(v) for v in values]


def test_draws_are_uniform_and_normal():
    key = torch.arange(400, dtype=F64).reshape(-1, 1)
    u = torch.cat([uniforms(key, torch.full_like(key, float(s)), 8) for s in range(25)])  # 80,000
    n = u.numel()
    assert 0 < float(u.min()) and float(u.max()) < 1
    assert abs(float(u.mean()) - 0.5) < Z * math.sqrt(1 / 12 / n)
    hist = torch.histc(u, bins=10, min=0, max=1)  # each bin ~ Binomial(n, 0.1)
    assert float((hist - n / 10).abs().max()) < Z * math.sqrt(n * 0.09)
    z = torch.cat([normals(key, torch.full_like(key, float(s)), 8) for s in range(25)])
    assert abs(float(z.mean())) < Z / math.sqrt(n)
    assert abs(float(z.var()) - 1) < Z * math.sqrt(2 / n)
    assert abs(float((z**4).mean()) - 3) < Z * math.sqrt(96 / n)  # the kurtosis of a normal
    # lanes, neighbouring keys and neighbouring steps are uncorrelated
    lanes = float(torch.corrcoef(z[:, :2].T)[0, 1])
    keys = float(torch.corrcoef(torch.stack([z[:-1, 0], z[1:, 0]]))[0, 1])
    assert max(abs(lanes), abs(keys)) < Z / math.sqrt(n / 8)


def test_increments_mean_and_variance():
    """The held increments dW = z sqrt(dt) over a run: mean 0, variance dt, independent in time."""
    dt, batch, steps = 0.01, 500, 100
    circuit = Circuit({"ou": OrnsteinUhlenbeck(2, sigma=1.0, theta=1.0, dt=dt, seed=11)})
    sim = Simulator(circuit, dt, record=["ou.z"], every=1, progress=False)
    dw = sim.run(circuit.initial_state(batch), steps * dt).records["ou", "z"] * math.sqrt(dt)
    n = dw.numel()
    assert abs(float(dw.mean())) < Z * math.sqrt(dt / n)
    assert abs(float(dw.var()) / dt - 1) < Z * math.sqrt(2 / n)
    lag = float(torch.corrcoef(torch.stack([dw[:, :-1].reshape(-1), dw[:, 1:].reshape(-1)]))[0, 1])
    assert abs(lag) < Z / math.sqrt(n)


def test_ou_stationary_variance_and_autocorrelation():
    """Over 2000 systems: the variance sigma^2 / (2 theta) at each of 8 times 1.5 s apart
    (correlation exp(-3) between them; pooled, 16,000 samples: a relative tolerance of 5.6%, the
    scheme's bias (theta dt)^2 / 12 = 3e-5 is far below it), and the autocorrelation exp(-theta s)
    at lags 0.25, 0.5 and 1 s, each within Z standard errors."""
    theta, sigma, batch = 2.0, 1.0, 2000
    run = ou_run(batch, 12.0, every=25, theta=theta, sigma=sigma)
    eta = run.records["ou", "eta"][:, :, 0]  # samples 0.25 s apart
    times = eta[:, ::6][:, :8]
    n = times.numel()
    assert abs(float(times.pow(2).mean()) / (sigma**2 / (2 * theta)) - 1) < Z * math.sqrt(2 / n)
    for lag in (1, 2, 4):
        rho = math.exp(-theta * 0.25 * lag)
        a, b = eta[:, 4 : 4 + 20 : 4], eta[:, 4 + lag : 4 + lag + 20 : 4]
        got = float(torch.corrcoef(torch.stack([a.reshape(-1), b.reshape(-1)]))[0, 1])
        assert abs(got - rho) < Z * (1 - rho**2) / math.sqrt(a.numel()), (lag, got, rho)


def test_seeded_reproducibility():
    a, b = ou_run(4, 1.0, every=10, seed=5), ou_run(4, 1.0, every=10, seed=5)
    assert torch.equal(a.records["ou", "eta"], b.records["ou", "eta"])
    c = ou_run(4, 1.0, every=10, seed=6)
    # seed 6 is seed 5's stream shifted by one system
    assert torch.equal(c.records["ou", "eta"][:3], a.records["ou", "eta"][1:])
    assert not torch.equal(c.records["ou", "eta"][0], a.records["ou", "eta"][0])


def test_batch_equals_single_systems():
    dt = 0.01
    seeds = torch.tensor([17.0, 3.0, 40.0])
    sigma = torch.tensor([0.5, 1.0, 2.0])

    def run(block, batch):
        circuit = Circuit({"ou": block})
        sim = Simulator(circuit, dt, record=["ou.eta"], every=5, progress=False)
        return sim.run(circuit.initial_state(batch), 0.5).records["ou", "eta"]

    batched = run(OrnsteinUhlenbeck(2, sigma=sigma, theta=1.0, dt=dt, seed=seeds), 3)
    for b in range(3):
        single = run(OrnsteinUhlenbeck(2, sigma=float(sigma[b]), theta=1.0, dt=dt, seed=int(seeds[b])), 1)
        torch.testing.assert_close(batched[b : b + 1], single, rtol=1e-14, atol=1e-15)
    # an integer seed gives system b the stream seed + b
    by_int = run(OrnsteinUhlenbeck(2, sigma=1.0, theta=1.0, dt=dt, seed=3), 2)
    torch.testing.assert_close(by_int[1:], run(OrnsteinUhlenbeck(2, sigma=1.0, theta=1.0, dt=dt, seed=4), 1))


def test_a_continued_run_continues_the_stream(tmp_path):
    """Run 1 s, save, load and run 1 s more: the same as a 2 s run, bit for bit."""
    dt = 0.01
    circuit = Circuit({"ou": OrnsteinUhlenbeck(3, sigma=1.0, theta=1.0, dt=dt, seed=9)})
    sim = Simulator(circuit, dt, record=["ou.eta"], every=10, progress=False)
    whole = sim.run(circuit.initial_state(4), 2.0)
    sim.run(circuit.initial_state(4), 1.0, out_dir=tmp_path / "first")
    first = Run.load(tmp_path / "first")
    second = sim.run(first.state, 1.0, t0=first.t)
    assert torch.equal(second.records["ou", "eta"], whole.records["ou", "eta"][:, 10:])
    assert torch.equal(second.state["ou", "step"], whole.state["ou", "step"])


def test_zero_level_is_exactly_zero():
    run = ou_run(3, 0.5, every=5, sigma=0.0)
    assert float(run.records["ou", "eta"].abs().max()) == 0.0


def test_sensor_and_motor_noise_add_the_process():
    n, dt = 3, 0.01
    sensor = SensorNoise(n, sigma=1.0, theta=1.0, dt=dt, seed=1)
    motor = MotorNoise(n, sigma=1.0, theta=1.0, dt=dt, seed=2)
    s0 = sensor.initial_state(2, F64, torch.device("cpu"))
    signal = torch.randn(2, 2 * n, dtype=F64)
    out = sensor.output(s0, {"afferents": signal})
    torch.testing.assert_close(out["afferents"], signal + s0["eta"])
    torch.testing.assert_close(out["ia"], (signal + s0["eta"])[:, 0::2])
    torch.testing.assert_close(out["ii"], (signal + s0["eta"])[:, 1::2])
    m0 = motor.initial_state(2, F64, torch.device("cpu"))
    alpha = torch.randn(2, n, dtype=F64)
    torch.testing.assert_close(motor.output(m0, {"alpha": alpha})["alpha"], alpha + m0["eta"])


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sigma": -1.0}, "sigma must be >= 0"),
        ({"theta": 0.0}, "theta must be > 0"),
        ({"theta": 200.0}, "theta \\* dt must be < 1"),
        ({"seed": -1}, "seed must be an integer in"),
        ({"seed": 1.5}, "seed must be an integer"),
        ({"seed": torch.zeros(2, 2)}, "seed must be an integer in"),
    ],
)
def test_bad_arguments_are_named(kwargs, message):
    args = {"n": 2, "sigma": 1.0, "theta": 1.0, "dt": 0.01} | kwargs
    with pytest.raises(ValueError, match=message):
        OrnsteinUhlenbeck(**args)


def test_another_step_or_dtype_is_refused():
    block = OrnsteinUhlenbeck(1, sigma=1.0, theta=1.0, dt=0.01)
    circuit = Circuit({"ou": block})
    with pytest.raises(ValueError, match="built for dt = 0.01 but is stepped with dt = 0.02"):
        Simulator(circuit, 0.02, progress=False).run(circuit.initial_state(1), 0.1)
    with pytest.raises(ValueError, match="need a float64 state"):
        circuit.initial_state(1, dtype=torch.float32)


def test_numpy_reference_of_the_uniform():
    """The first uniform of key 0 at step 1, from the hash chain by hand."""
    base = lowbias32(lowbias32(lowbias32(0) ^ 0) ^ 1)
    want = (lowbias32(lowbias32(base ^ 0)) + 0.5) * 2.0**-32
    got = uniforms(torch.zeros(1, 1, dtype=F64), torch.ones(1, 1, dtype=F64), 1)
    assert float(got) == np.float64(want)
