"""Noise beyond the paper: a seeded, counter-based generator per system and the
Ornstein-Uhlenbeck process it drives (the paper's sections 5-6 ask that the method "cope with
noise"; its own model, eqs (1)-(25), is noiseless).

**The generator.** A draw is a hash of the system's key (its seed), the step counter and a
lane, so a system's stream is a pure function of ``(key, step)``: both are circuit state, so a
batch gives each system its own stream, equals the same systems run one by one, and a saved run
resumes on the same stream. The hash is Chris Wellons' ``lowbias32`` finaliser, computed on
32-bit values held in int64 with every product in range (its second multiplier
``0x846ca68b`` taken as ``0x846ca68b - 2**32``, equal modulo ``2**32``), so that torch and the
fused step's C++ compute the same integers without an overflow. Two 32-bit uniforms
``(h + 0.5) 2**-32`` give a standard normal by Box-Muller (tails cut at 6.7 standard
deviations).

**The process.** :class:`OrnsteinUhlenbeck` is ``d eta = -theta eta dt + sigma dW`` per
channel, whose stationary variance is ``sigma**2 / (2 theta)`` and autocorrelation
``exp(-theta |s|)``. Its Wiener increment over a step is held as the discrete state ``z``
(``dW = z sqrt(dt)``): ``eta``'s derivative ``-theta eta + sigma z / sqrt(dt)`` is constant in
the noise over the step, and the discrete update draws the next ``z`` after each step. So the
integrators of :mod:`neurobody.integrators` need no change: ``"euler"`` is then Euler-Maruyama,
and ``"rk4"`` is RK4 with the increment ``dW/dt`` held over the step; their orders are in
:mod:`neurobody.integrators`. The rest of the circuit sees ``eta``, a continuous coloured
noise, so the noise reaches nonlinear blocks (the muscles' ``tanh``) through a process that is
well defined as the step shrinks, and the whole system is an SDE with additive noise (the noise
enters ``eta``'s equation alone, with a coefficient independent of the state).

The sensor and motor noise of :class:`~neurobody.blocks.afferents.SensorNoise` and
:class:`~neurobody.blocks.motor.MotorNoise` are this process added to a signal.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..block import Block, Event, Port, TensorMap, Transition, check_positive, register_parameters
from ._checks import check_count

__all__ = ["OrnsteinUhlenbeck", "mix32", "normals", "uniforms"]

_MASK = 0xFFFFFFFF
#: lowbias32's multipliers, the second as its residue in (-2**31, 0) so products fit in int64
_M1, _M2 = 0x7FEB352D, 0x846CA68B - 2**32
#: seeds are integers in [0, 2**32); the step counter (float64) is exact up to 2**53
SEED_LIMIT = 2**32


def mix32(x: Tensor) -> Tensor:
    """``lowbias32`` of int64 values in ``[0, 2**32)``: a bijection of 32-bit integers whose output
    bits each depend on every input bit; the result is in ``[0, 2**32)``."""
    x = x ^ (x >> 16)
    x = (x * _M1) & _MASK
    x = x ^ (x >> 15)
    x = (x * _M2) & _MASK
    return x ^ (x >> 16)


def uniforms(key: Tensor, step: Tensor, lanes: int) -> Tensor:
    """``lanes`` uniforms in ``(0, 1)`` per system ``[B, lanes]`` for the keys ``key`` and step
    counters ``step`` (``[B, 1]``, integer-valued floats or integers), a pure function of both."""
    k = key.to(torch.int64)
    s = step.to(torch.int64)
    base = mix32(mix32(mix32(k & _MASK) ^ (s >> 32)) ^ (s & _MASK))
    lane = torch.arange(lanes, dtype=torch.int64, device=key.device)
    h = mix32(mix32(base ^ lane))
    return (h.to(torch.float64) + 0.5) * 2.0**-32


def normals(key: Tensor, step: Tensor, count: int) -> Tensor:
    """``count`` standard normals per system ``[B, count]`` by Box-Muller on
    :func:`uniforms` (lanes ``2i`` and ``2i + 1`` give normal ``i``)."""
    u = uniforms(key, step, 2 * count)
    u1, u2 = u[..., 0::2], u[..., 1::2]
    return torch.sqrt(-2.0 * torch.log(u1)) * torch.cos((2.0 * math.pi) * u2)


class OrnsteinUhlenbeck(Block):
    """``n`` independent Ornstein-Uhlenbeck processes per system, ``d eta = -theta eta dt +
    sigma dW``, started from their stationary law ``N(0, sigma**2 / (2 theta))``.

    Args:
        n: number of channels.
        sigma: the noise intensity (float, ``[B]`` or ``[B, n]``; 0 gives ``eta = 0`` exactly).
        theta: the relaxation rate (1/s; float, ``[B]`` or ``[B, n]``): ``1 / theta`` is the
            correlation time.
        dt: the step the circuit is stepped with (s): the held increment is ``dW / dt``, so the
            block must know it; :meth:`update` refuses another step.
        seed: an integer in ``[0, 2**32 - B]`` (system ``b`` of a batch gets the stream
            ``seed + b``, so a batch equals its systems run one by one with seeds ``seed + b``)
            or a ``[B]`` tensor of per-system seeds.

    State: ``eta`` (n,) continuous; discrete ``z`` (n,) (the current step's ``dW / sqrt(dt)``),
    ``key`` (1,) (the system's seed) and ``step`` (1,) (the counter: the draw ``z`` is
    ``normals(key, step)``). Output ``noise`` (n,) = ``eta`` (state only).

    Raises:
        ValueError: a bad count, a non-positive theta or dt, a negative sigma, a seed out of
            range or not an integer, or ``theta dt >= 1`` (the correlation time must span
            several steps).
    """

    has_update = True

    def __init__(self, n: int, sigma: float | Tensor, theta: float | Tensor, dt: float, seed: int | Tensor = 0) -> None:
        super().__init__()
        check_count(n=n)
        check_positive(theta=theta, dt=dt)
        if not bool((torch.as_tensor(sigma, dtype=torch.float64) >= 0).all()):
            raise ValueError(f"sigma must be >= 0, got {sigma!r}")
        if float(torch.as_tensor(theta, dtype=torch.float64).max()) * dt >= 1.0:
            raise ValueError(f"theta * dt must be < 1 (theta {theta!r}, dt {dt!r}): the noise must be resolved")
        self.n, self.dt, self.rate = n, float(dt), 1.0 / math.sqrt(dt)
        register_parameters(self, n, sigma=sigma, theta=theta)
        seeds = torch.as_tensor(seed)
        if seeds.is_floating_point() and not bool((seeds == seeds.round()).all()):
            raise ValueError(f"seed must be an integer or a tensor of integers, got {seed!r}")
        if seeds.dim() > 1 or not bool(((seeds >= 0) & (seeds < SEED_LIMIT)).all()):
            raise ValueError(f"seed must be an integer in [0, 2**32) or a [B] tensor of them, got {seed!r}")
        if seeds.dim() == 1:
            self.register_per_system("seeds", seeds.reshape(-1, 1).to(torch.float64))
        else:
            self.first_seed = int(seeds)
        self.state_ports = (
            Port("eta", (n,)),
            Port("z", (n,), discrete=True),
            Port("key", (1,), discrete=True),
            Port("step", (1,), discrete=True),
        )
        self.output_ports = (Port("noise", (n,), feedthrough=False),)

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        if dtype != torch.float64:
            raise ValueError(f"a noise block's counter and key need a float64 state to stay exact, got {dtype}")
        if hasattr(self, "seeds"):
            key = self.seeds.to(device=device).expand(batch, 1).clone()
        else:
            if self.first_seed + batch > SEED_LIMIT:
                raise ValueError(f"seed {self.first_seed} + batch {batch} exceeds 2**32")
            key = torch.arange(batch, dtype=dtype, device=device).reshape(batch, 1) + self.first_seed
        start = torch.zeros(batch, 1, dtype=dtype, device=device)
        std = self.sigma / torch.sqrt(2.0 * self.theta)
        eta = (std * normals(key, start, self.n)).expand(batch, self.n).clone()
        return {"eta": eta, "z": normals(key, start + 1, self.n), "key": key, "step": start + 1}

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        return {"eta": -self.theta * state["eta"] + (self.sigma * self.rate) * state["z"]}

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"noise": state["eta"]}

    def update(self, step: Transition) -> tuple[dict[str, Tensor], dict[str, Event]]:
        if not math.isclose(step.dt, self.dt, rel_tol=1e-12):
            raise ValueError(f"this noise block was built for dt = {self.dt!r} but is stepped with dt = {step.dt!r}")
        count = step.after["step"] + 1
        return {"step": count, "z": normals(step.after["key"], count, self.n)}, {}
