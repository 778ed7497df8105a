"""The paper's architecture (Figure 1) around its minimal biomechanical model, the mass-spring of
eqs (13)-(16) (section 4.1): the circuit every mass-spring experiment runs."""

from __future__ import annotations

from torch import Tensor

from bodies.massspring import MassSpring

from ..architectures import PaperConfig, paper_circuit
from ..circuit import Circuit

__all__ = ["massspring_circuit"]


def massspring_circuit(
    config: PaperConfig | None = None, initial_phase: float | Tensor = 0.0, n_muscles: int = 3, **body_kwargs
) -> Circuit:
    """The paper's architecture on an N-muscle mass-spring (Figure 1).

    The anchors sit at ``config.prestretch`` rest lengths from the centre (2 by default, 1 in
    :meth:`PaperConfig.printed`) and the muscles' damping is ``config.damping``; ``body_kwargs`` go
    to :class:`bodies.massspring.MassSpring`.
    """
    config = config or PaperConfig()
    rest = body_kwargs.pop("rest_length", 1.0)
    body_kwargs.setdefault("damping", config.damping)
    body = MassSpring(n_muscles, rest_length=rest, anchor_distance=config.prestretch * rest, **body_kwargs)
    return paper_circuit(body, config, initial_phase=initial_phase)
