"""Level crossings within one integration step, for the blocks' discrete updates."""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["crossing_fraction"]


def crossing_fraction(before: Tensor, after: Tensor, level: Tensor | float) -> Tensor:
    """Where in a step a linearly interpolated signal meets ``level`` (0 at ``before``, 1 at ``after``).

    Safe where ``before == after`` (returns 0 there); meaningful only where it crosses.
    """
    span = after - before
    safe = torch.where(span == 0, torch.ones_like(span), span)
    return torch.where(span == 0, torch.zeros_like(span), (level - before) / safe)
