"""The paper's minimal biomechanical model: a planar point mass pulled by N spring-damper muscles.

Eqs (13)-(16) of Shim & Husbands (2015), section 4.1. Muscle ``i`` joins the mass at ``x`` to a
fixed anchor ``p_i``; the anchors sit at equidistant angles on a circle of radius
``anchor_distance`` around the centre, where the mass starts at rest.

Geometry gap: the paper gives the rest length ``r = 1`` and says "the initial muscle length at the
equilibrium position of the mass is 1". Taken literally (``anchor_distance == rest_length``),
every muscle is at its rest length when the mass is at the centre, so eq (15) gives ``F_i = 0``
there whatever the stiffness ``k_i``: a mass starting at rest at the centre never moves, the
muscles send constant afferents and the CPGs stay uncoupled (no embodied coupling, no modes).
The paper's robots pre-stretch their muscles to twice their rest length at the neutral position
(Figure 10's caption), and with pre-stretch a stiffness change does move the mass; hence the
default ``anchor_distance = 2 * rest_length``. Pass ``anchor_distance=1.0`` for the literal reading.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from neurobody.block import Port, TensorMap, check_positive, register_parameters
from neurobody.body import NativeBody, check_body_ports, check_muscle_count

__all__ = ["MassSpring"]


class MassSpring(NativeBody):
    """A 2-D point mass driven by ``n_muscles`` spring-damper muscles, eqs (13)-(16).

    State: ``pos`` (2,) and ``vel`` (2,), the mass's position and velocity (initially at rest at
    the centre). Input: ``command`` (N,), the alpha motor neurons' outputs ``alpha_i``.

    * eq (16): the stiffness ``k_i = k0 + tanh(command_i)``;
    * eq (15): ``F_i = (-k_i (l_i - r) - c ldot_i) e_i`` with ``l_i = |x - p_i|``,
      ``e_i = (x - p_i) / l_i`` and ``ldot_i = e_i . v``;
    * eqs (13)-(14): ``dx/dt = v`` and ``dv/dt = (1/m) sum_i F_i + F_e``. The external term is
      written as the paper prints it, outside the ``1/m`` (so ``external_force`` is really an
      acceleration; the two readings agree for the paper's ``m = 1``).

    Outputs: ``length`` (N,) ``l_i``, ``velocity`` (N,) ``ldot_i``, ``com_pos`` and ``com_vel``
    (2,) (functions of the state alone), and ``ib`` (N,) ``S^Ib = (k/k0)((l - r)/r)``, the Golgi
    tendon organ's normalised tension of section 3.2 (feedthrough: it depends on the command).

    Args:
        n_muscles: N >= 2.
        mass: ``m`` > 0 (a float or ``[B]``).
        k0: the reference stiffness ``k0`` of eq (16) (float, ``[B]`` or ``[B, N]``).
        damping: ``c`` >= 0 of eq (15) (float, ``[B]`` or ``[B, N]``).
        rest_length: ``r`` > 0 (float, ``[B]`` or ``[B, N]``).
        anchor_distance: the anchors' distance from the centre > 0 (float, ``[B]`` or
            ``[B, N]``); the default 2 pre-stretches the muscles to twice their rest length (see
            the module docstring for why the paper's literal value 1 leaves the mass at rest).
        anchor_angle: the angle of anchor 0; anchor ``i`` is at
            ``anchor_distance * (cos(a_i), sin(a_i))`` with ``a_i = anchor_angle + 2 pi i / N``
            (a float or ``[B]``).
        external_force: the constant ``F_e`` of eq (14), a pair or ``[B, 2]``.
    """

    com_dim = 2

    def __init__(
        self,
        n_muscles: int = 3,
        mass: float | Tensor = 1.0,
        k0: float | Tensor = 1.0,
        damping: float | Tensor = 2.0,
        rest_length: float | Tensor = 1.0,
        anchor_distance: float | Tensor = 2.0,
        anchor_angle: float | Tensor = math.pi / 2,
        external_force: tuple[float, float] | Tensor = (0.0, 0.0),
    ) -> None:
        super().__init__()
        check_muscle_count(n_muscles)
        n = int(n_muscles)
        self.n_muscles = n
        check_positive(mass=mass, rest_length=rest_length, anchor_distance=anchor_distance)
        if bool(torch.any(torch.as_tensor(damping) < 0)):
            raise ValueError(f"damping must be >= 0, got {damping}")
        force = torch.as_tensor(external_force, dtype=torch.float64)
        if force.shape[-1:] != (2,) or force.dim() > 2:
            raise ValueError(f"external_force must be a pair or [B, 2], got shape {tuple(force.shape)}")
        register_parameters(self, None, mass=mass, anchor_angle=anchor_angle)
        register_parameters(self, n, k0=k0, damping=damping, rest_length=rest_length, anchor_distance=anchor_distance)
        register_parameters(self, 2, external_force=force.reshape(-1, 2))
        # the anchors' angular offsets 2 pi i / N, shared by the batch ([1, N])
        register_parameters(self, n, anchor_offsets=(2 * math.pi / n) * torch.arange(n, dtype=torch.float64)[None])

        self.state_ports = (Port("pos", (2,)), Port("vel", (2,)))
        self.input_ports = (Port("command", (n,)),)
        self.output_ports = (
            Port("length", (n,), feedthrough=False),
            Port("velocity", (n,), feedthrough=False),
            Port("com_pos", (2,), feedthrough=False),
            Port("com_vel", (2,), feedthrough=False),
            Port("ib", (n,), feedthrough=True),
        )
        check_body_ports(self, n)

    @property
    def equilibrium_length(self) -> Tensor:
        """The muscle length with the mass at the centre (= ``anchor_distance``)."""
        return self.anchor_distance

    def anchors(self) -> Tensor:
        """The anchor positions ``p_i``, ``[1 or B, N, 2]``."""
        angle = self.anchor_angle + self.anchor_offsets
        return self.anchor_distance.unsqueeze(-1) * torch.stack((torch.cos(angle), torch.sin(angle)), dim=-1)

    def geometry(self, state: TensorMap) -> tuple[Tensor, Tensor, Tensor]:
        """``(l, e, ldot)``: the muscle lengths ``[B, N]``, unit vectors ``e_i`` ``[B, N, 2]`` and
        lengthening velocities ``ldot_i = e_i . v`` ``[B, N]`` (eq 15)."""
        diff = state["pos"].unsqueeze(-2) - self.anchors()
        length = torch.linalg.vector_norm(diff, dim=-1)
        e = diff / length.unsqueeze(-1)
        ldot = (e * state["vel"].unsqueeze(-2)).sum(-1)
        return length, e, ldot

    def stiffness(self, command: Tensor) -> Tensor:
        """Eq (16): ``k = k0 + tanh(command)``."""
        return self.k0 + torch.tanh(command)

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        """Eqs (13)-(15)."""
        length, e, ldot = self.geometry(state)
        k = self.stiffness(inputs["command"])
        magnitude = -k * (length - self.rest_length) - self.damping * ldot
        force = (magnitude.unsqueeze(-1) * e).sum(-2)
        return {"pos": state["vel"], "vel": force / self.mass + self.external_force}

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        length, _, ldot = self.geometry(state)
        return {"length": length, "velocity": ldot, "com_pos": state["pos"], "com_vel": state["vel"]}

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        """``S^Ib = (k/k0)((l - r)/r)`` (section 3.2)."""
        length, _, _ = self.geometry(state)
        k = self.stiffness(inputs["command"])
        return {"ib": (k / self.k0) * ((length - self.rest_length) / self.rest_length)}
