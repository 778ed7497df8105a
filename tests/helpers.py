"""What several test modules share: the repository's paths and small blocks."""

import ipaddress
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from bodies.mujoco import MujocoBody
from neurobody import Block, Event, Port
from neurobody.block import register_parameters
from neurobody.experiments.sweep import SweepSettings
from neurobody.recording import Run

#: the repository's root and its recipes
ROOT = Path(__file__).resolve().parents[1]
RECIPES = ROOT / "recipes"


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


class Spring(Block):
    """``q'' = -omega^2 q - damping q'`` with ``omega`` an ``nn.Parameter``, from q = 1, q' = 0."""

    def __init__(self, omega: float, damping: float = 0.0) -> None:
        super().__init__()
        self.omega = nn.Parameter(torch.tensor(omega, dtype=torch.float64))
        self.damping = float(damping)
        self.state_ports = (Port("q", (1,)), Port("p", (1,)))
        self.output_ports = (Port("q", (1,), feedthrough=False),)

    def state_output(self, state):
        return {"q": state["q"]}

    def derivative(self, state, inputs):
        return {"q": state["p"], "p": -(self.omega**2) * state["q"] - self.damping * state["p"]}

    def initial_state(self, batch, dtype, device):
        return {"q": torch.ones(batch, 1, dtype=dtype), "p": torch.zeros(batch, 1, dtype=dtype)}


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

    def update(self, step):
        u0, u1 = step.inputs_before["u"][:, 0], step.inputs_after["u"][:, 0]
        hit = (u0 < 0) & (u1 >= 0)
        frac = -u0 / torch.where(hit, u1 - u0, torch.ones_like(u0))
        count = step.after["count"] + hit[:, None].to(u0.dtype)
        return {"count": count}, {"up": Event(hit, step.t + frac * step.dt, count)}


class Exploder(Block):
    """dy/dt = y^2 from y = 1: infinite at t = 1."""

    def __init__(self) -> None:
        super().__init__()
        self.state_ports = (Port("y", (1,)),)

    def derivative(self, state, inputs):
        return {"y": state["y"] ** 2}

    def initial_state(self, batch, dtype, device):
        return {"y": torch.ones(batch, 1, dtype=dtype, device=device)}


def damaged_copy(run: Run, folder: Path, damage: Callable[[Path], object]) -> Path:
    """A copy of ``run``'s folder at ``folder`` with ``damage`` done to it; returns ``folder``."""
    shutil.copytree(run.path, folder)
    damage(folder)
    return folder


def assert_same_run(a: Run, b: Run) -> None:
    """Two runs are the same bit for bit: time, steps, completeness, state, records and events."""
    assert (a.t, a.steps, a.complete) == (b.t, b.steps, b.complete)
    assert (a.state == b.state).all()
    for key in a.records.keys(True, True):
        assert torch.equal(a.records[key], b.records[key]), key
    for name, ev in a.events.items():
        for part in ("batch", "time", "values"):
            assert torch.equal(getattr(ev, part), getattr(b.events[name], part)), (name, part)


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


#: a fenced block that opens with ```python (or ```py) at the start of a line
_PYTHON_BLOCK = re.compile(r"^```(?:python|py)[ \t]*\n(.*?)^```[ \t]*$", re.MULTILINE | re.DOTALL)


def python_blocks(text: str) -> list[tuple[int, str]]:
    """The ```python blocks of a Markdown text, each with the line its code starts on (1-based)."""
    return [(text.count("\n", 0, m.start(1)) + 1, m.group(1)) for m in _PYTHON_BLOCK.finditer(text)]


# two hinges in a chain: four muscles, a small circuit that compiles in seconds
ARM = """<mujoco>
  <option gravity="0 0 -1" timestep="0.002"/>
  <worldbody>
    <body name="upper">
      <joint name="shoulder" type="hinge" axis="0 1 0" range="-1 1"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.2"/>
      <body name="lower" pos="0.2 0 0">
        <joint name="elbow" type="hinge" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="0.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def arm(batch: int = 2, **kwargs) -> MujocoBody:
    return MujocoBody(ARM, ["shoulder", "elbow"], batch_size=batch, stiffness_scale=0.5, damping=0.05, **kwargs)


class Matsuoka(Block):
    """Matsuoka's half-centre units, inhibiting each other through a constant matrix held with
    ``register_buffer`` as in any ``nn.Module``: ``tau u' = -u - beta v - y W + s + k f``,
    ``tau_a v' = -v + y``, ``y = relu(u)`` (``@``: ``mm``)."""

    def __init__(self, n: int) -> None:
        super().__init__()
        register_parameters(self, n, tau=0.5, tau_a=2.0, beta=2.0, drive=1.0, k=0.3)
        self.register_buffer("W", 1.5 * (1 - torch.eye(n, dtype=torch.float64)))
        self.state_ports = (Port("u", (n,)), Port("v", (n,)))
        self.input_ports = (Port("feedback", (n,)),)
        self.output_ports = (Port("y", (n,), feedthrough=False),)

    def state_output(self, state):
        return {"y": torch.relu(state["u"])}

    def derivative(self, state, inputs):
        u, v = state["u"], state["v"]
        y = torch.relu(u)
        du = (-u - self.beta * v - y @ self.W + self.drive + self.k * inputs["feedback"]) / self.tau
        return {"u": du, "v": (-v + torch.relu(u)) / self.tau_a}

    def initial_state(self, batch, dtype, device):
        u = torch.linspace(0.1, 0.9, batch * self.W.shape[0], dtype=dtype).reshape(batch, -1)
        return {"u": u, "v": torch.zeros_like(u)}


TINY = SweepSettings(
    names=("default", "prestretch_3", "ed_printed"),
    grid=2,
    revolutions=4,
    wander_runs=2,
    wander_after=1,
    late=2,
    dt=0.05,
    explore=True,
    explore_periods=4,
    explore_seeds=1,
)


def listening_sockets() -> list[tuple[str, str, int]]:
    """``(process name, address, port)`` of every socket listening in this process and the
    processes under it (a local Ray's servers, agents and workers)."""
    import psutil

    me = psutil.Process()
    found = []
    for proc in [me, *me.children(recursive=True)]:
        try:
            found += [
                (proc.name(), c.laddr.ip, c.laddr.port)
                for c in proc.net_connections(kind="inet")
                if c.status == psutil.CONN_LISTEN
            ]
        except psutil.NoSuchProcess:
            continue  # a worker that ended meanwhile
    return found


def is_loopback(ip: str) -> bool:
    address = ipaddress.ip_address(ip)
    mapped = getattr(address, "ipv4_mapped", None)  # ::ffff:127.0.0.1, a dual-stack socket's form
    return (mapped or address).is_loopback
