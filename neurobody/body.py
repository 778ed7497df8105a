"""The body interface: what a body gives the neural circuit and what it takes from it.

Every body, native or external, provides per muscle its ``length``, its lengthening ``velocity``
and its ``ib`` signal (the Golgi tendon organ, eq 4's S^Ib, or a body's equivalent such as a
fin's bending angle), plus the centre of mass ``com_pos`` and ``com_vel``; it takes per muscle a
stiffness ``command`` (the alpha motor neuron's output; the body maps it to a stiffness
``k = k0 + tanh(command)``, eq 16).

* A :class:`NativeBody` is a :class:`~neurobody.block.Block` integrated in the same RK4 state as
  the neurons (as the paper did for the mass-spring).
* An :class:`ExternalBody` advances itself (e.g. MuJoCo) over a control step while the neural
  circuit integrates with the body's outputs held (explicit co-simulation).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from .block import Block, Port

__all__ = ["BODY_OUTPUTS", "BODY_INPUT", "NativeBody", "ExternalBody", "CompiledBody", "HeldBody", "check_body_ports"]

#: Output ports every body provides; the first three have one value per muscle.
BODY_OUTPUTS = ("length", "velocity", "ib", "com_pos", "com_vel")
#: The per-muscle stiffness command every body takes.
BODY_INPUT = "command"


def check_muscle_count(n_muscles: int) -> None:
    """Reject bodies with fewer than two muscles (the architecture needs phase differences)."""
    if int(n_muscles) < 2:
        raise ValueError(f"a body needs at least 2 muscles, got n_muscles={n_muscles}")


def check_body_ports(block: Block, n_muscles: int) -> None:
    """Check that ``block`` declares the body interface for ``n_muscles`` muscles."""
    outputs = block.ports("output")
    for name in BODY_OUTPUTS:
        if name not in outputs:
            raise TypeError(f"{type(block).__name__} lacks the body output {name!r}")
    for name in BODY_OUTPUTS[:3]:
        if outputs[name].shape != (n_muscles,):
            raise TypeError(f"body output {name!r} has shape {outputs[name].shape}, expected ({n_muscles},)")
    inputs = block.ports("input")
    if BODY_INPUT not in inputs or inputs[BODY_INPUT].shape != (n_muscles,):
        raise TypeError(f"{type(block).__name__} needs the input {BODY_INPUT!r} of shape ({n_muscles},)")


class NativeBody(Block):
    """A body written as an ODE block; subclasses set ``n_muscles`` and the body ports."""

    n_muscles: int
    #: dimension of the centre-of-mass vectors (2 for a planar body)
    com_dim: int


@dataclass(frozen=True)
class CompiledBody:
    """An external body's C entry points, so that the fused step runs the whole co-simulation
    (the neural steps and the physics between them) in one compiled loop per call.

    ``observe(context, b, out)`` (C: ``void (void**, int64_t, double*)``) writes system ``b``'s
    body outputs (:data:`BODY_OUTPUTS` in order, flattened: ``n_outputs`` doubles);
    ``act(context, b, command)`` (C: ``int64_t (void**, int64_t, const double*)``) advances system
    ``b``'s body over one control step under its command (``n_muscles`` doubles) and returns 0, or
    nonzero if the body failed (that system then stops for the rest of the call). The functions
    of different systems may run on different threads at once. After each call the simulator
    calls ``finish(control_steps, failed)`` (``failed [B]``: nonzero where ``act`` failed), which
    brings the body's Python side up to date and raises the body's error for failed systems.

    Args:
        observe, act: the addresses of the two C functions.
        context: the address passed to them.
        n_outputs: doubles ``observe`` writes.
        threads: threads the systems are split over (``None``: the simulator's).
        finish: see above.
        keep: objects that own the memory behind the addresses (kept alive with this).
    """

    observe: int
    act: int
    context: int
    n_outputs: int
    finish: Callable[[int, Tensor], None]
    threads: int | None = None
    keep: tuple = field(default=(), repr=False)


class ExternalBody(ABC):
    """A body that advances itself over a control step (an external physics engine).

    The co-simulation loop calls :meth:`reset` once, then repeatedly reads :meth:`observe`,
    integrates the neural circuit over one control step with those outputs held, and passes the
    circuit's command to :meth:`advance`.
    """

    n_muscles: int
    com_dim: int
    batch_size: int

    @abstractmethod
    def reset(self) -> None:
        """Put every body of the batch in its initial configuration."""

    @abstractmethod
    def observe(self) -> dict[str, Tensor]:
        """The body outputs :data:`BODY_OUTPUTS`, each ``[B, ...]``, at the current time."""

    @abstractmethod
    def advance(self, command: Tensor, duration: float) -> None:
        """Advance every body by ``duration`` seconds under the stiffness ``command`` ``[B, N]``."""

    def compiled(self, duration: float) -> tuple[CompiledBody, int | None] | None:
        """The body's C entry points for control steps of ``duration`` seconds, and how many
        control steps from now they may take in one call (``None``: any; fewer where the body
        changes in between, e.g. a damage schedule); ``None`` where the body has none (the
        default: the simulator then calls :meth:`advance` between fused neural steps). A body
        that provides them must give the same numbers either way."""
        return None


class HeldBody(NativeBody):
    """The circuit's stand-in for an :class:`ExternalBody`: the body outputs held over a control
    step (discrete state the co-simulation writes before each step), and the ``command`` input
    the co-simulation reads after it. Use it under the block name the simulator's ``body_block``
    names (``"body"`` by default), wired like any body."""

    def __init__(self, n_muscles: int, com_dim: int = 3, initial: dict[str, Tensor] | None = None) -> None:
        super().__init__()
        check_muscle_count(n_muscles)
        self.n_muscles, self.com_dim = int(n_muscles), int(com_dim)
        shapes = {"length": (n_muscles,), "velocity": (n_muscles,), "ib": (n_muscles,)}
        shapes |= {"com_pos": (com_dim,), "com_vel": (com_dim,)}
        self.state_ports = tuple(Port(k, s, discrete=True) for k, s in shapes.items())
        self.input_ports = (Port(BODY_INPUT, (n_muscles,)),)
        self.output_ports = tuple(Port(k, s, feedthrough=False) for k, s in shapes.items())
        check_body_ports(self, n_muscles)
        # the body's first observation, so that filters start at their input's initial value
        for k in shapes:
            if initial is not None:
                self.register_per_system(f"initial_{k}", initial[k].to(torch.float64).clone())

    @classmethod
    def like(cls, body: ExternalBody) -> HeldBody:
        """A held body for ``body``, starting from its current observation."""
        return cls(body.n_muscles, body.com_dim, body.observe())

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        if not hasattr(self, "initial_length"):
            return super().initial_state(batch, dtype, device)
        return {p.name: getattr(self, f"initial_{p.name}").to(dtype=dtype, device=device) for p in self.state_ports}

    def state_output(self, state):
        return dict(state)
