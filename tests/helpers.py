"""Small blocks used by the core tests."""

import torch

from neurobody import Block, Event, Port
from neurobody.block import register_parameters


class Oscillator(Block):
    """A harmonic oscillator q'' = -omega^2 q + f, with q(0) = 1, p(0) = 0."""

    def __init__(self, n: int = 1, omega: float | torch.Tensor = 1.0) -> None:
        super().__init__()
        register_parameters(self, n, omega=omega)
        self.state_ports = (Port("q", (n,)), Port("p", (n,)))
        self.input_ports = (Port("f", (n,)),)
        self.output_ports = (Port("q", (n,), feedthrough=False),)

    def state_output(self, state):
        return {"q": state["q"]}

    def derivative(self, state, inputs):
        return {"q": state["p"], "p": -(self.omega**2) * state["q"] + inputs["f"]}

    def initial_state(self, batch, dtype, device):
        return {
            "q": torch.ones(batch, *self.state_ports[0].shape, dtype=dtype, device=device),
            "p": torch.zeros(batch, *self.state_ports[1].shape, dtype=dtype, device=device),
        }


class Gain(Block):
    """y = k * u (feedthrough)."""

    def __init__(self, n: int = 1, k: float = 1.0) -> None:
        super().__init__()
        register_parameters(self, n, k=k)
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("y", (n,)),)

    def output(self, state, inputs):
        return {"y": self.k * inputs["u"]}


class CrossingCounter(Block):
    """Counts upward zero crossings of its input and logs each as an event (a discrete update)."""

    has_update = True

    def __init__(self, n: int = 1) -> None:
        super().__init__()
        self.state_ports = (Port("count", (n,), discrete=True),)
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("count", (n,), feedthrough=False),)

    def state_output(self, state):
        return {"count": state["count"]}

    def update(self, before, after, inputs_before, inputs_after, t, dt):
        u0, u1 = inputs_before["u"][:, 0], inputs_after["u"][:, 0]
        hit = (u0 < 0) & (u1 >= 0)
        frac = -u0 / torch.where(hit, u1 - u0, torch.ones_like(u0))
        count = after["count"] + hit[:, None].to(u0.dtype)
        return {"count": count}, {"up": Event(hit, t + frac * dt, count)}


class Exploder(Block):
    """dy/dt = y^2 from y = 1: infinite at t = 1."""

    def __init__(self) -> None:
        super().__init__()
        self.state_ports = (Port("y", (1,)),)

    def derivative(self, state, inputs):
        return {"y": state["y"] ** 2}

    def initial_state(self, batch, dtype, device):
        return {"y": torch.ones(batch, 1, dtype=dtype, device=device)}


def assert_runs_close(eager, fused, atol: float = 1e-12) -> None:
    """Two runs' records, final states and events agree to ``atol`` (the events exactly in batch)."""
    for key in eager.records.keys(True, True):
        torch.testing.assert_close(fused.records[key], eager.records[key], rtol=0, atol=atol, msg=str(key))
    for key in eager.state.keys(True, True):
        torch.testing.assert_close(fused.state[key], eager.state[key], rtol=0, atol=atol, msg=str(key))
    assert fused.events.keys() == eager.events.keys()
    for name, ev in eager.events.items():
        assert torch.equal(torch.as_tensor(fused.events[name].batch), torch.as_tensor(ev.batch)), name
        for field in ("time", "values"):
            got, want = (torch.as_tensor(getattr(e, field)) for e in (fused.events[name], ev))
            torch.testing.assert_close(got, want, rtol=0, atol=atol, msg=f"{name}.{field}")
