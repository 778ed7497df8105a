"""Constructor argument checks shared by the blocks (each error names the argument)."""

from __future__ import annotations

import numbers
from collections.abc import Sequence


def check_count(minimum: int = 1, **values: int) -> None:
    """Raise ``ValueError`` naming the first value that is not an integer >= ``minimum``."""
    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < minimum:
            raise ValueError(f"{name} must be an integer >= {minimum}, got {v!r}")


def check_choice(name: str, value: str, choices: Sequence[str]) -> None:
    """Raise ``ValueError`` when ``value`` is not one of ``choices``."""
    if value not in choices:
        raise ValueError(f"unknown {name} {value!r}; choose one of {', '.join(map(repr, choices))}")
