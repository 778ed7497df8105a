"""What a run folder records about what made it, and how a saved run is compared with the present.

A run's meta holds :data:`FORMAT_VERSION` (the layout of the folder), the versions of neurobody
and torch, :func:`circuit_hash` (the circuit's structure and parameters) and the simulator's
configuration. Loading a run checks the format and the package version; resuming one checks
everything, because only the same circuit, configuration and code continue it bit for bit.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable, Mapping

import torch

__all__ = ["FORMAT_VERSION", "RunMismatchError", "circuit_hash", "differences", "package_version"]

#: The layout of a run folder; format 1 (before versioned runs) had no ``format`` key, formats 1 and 2
#: kept the last checkpoint's state in a folder, format 3 every checkpoint's as a row of ``states.bin``
#: with a CRC-32 per checkpoint and file.
FORMAT_VERSION = 3

#: Simple attribute types that configure a block beside its buffers (e.g. ``ed_rule``).
_SETTINGS = (str, int, float, bool, tuple, type(None))


class RunMismatchError(ValueError):
    """A saved run does not match what would continue or read it; the message lists each difference."""


def package_version() -> str:
    """neurobody's version (the one in its ``__init__``, which the package metadata reads)."""
    from . import __version__

    return __version__


def circuit_hash(circuit: torch.nn.Module) -> str:
    """A SHA-256 of a circuit's structure and parameters: each block's class, ports and settings,
    the wiring, and every buffer's name, dtype, shape and bytes (in the dtype the circuit holds)."""
    h = hashlib.sha256()
    structure = {
        "wiring": circuit.describe(),
        "blocks": {
            name: {
                "class": f"{type(block).__module__}.{type(block).__qualname__}",
                "settings": {
                    k: repr(v)
                    for k, v in sorted(vars(block).items())
                    if not k.startswith("_") and k != "training" and isinstance(v, _SETTINGS)
                },
            }
            for name, block in circuit.blocks.items()
        },
    }
    h.update(json.dumps(structure, sort_keys=True).encode())
    for name, buf in circuit.named_buffers():
        h.update(f"{name}:{buf.dtype}:{tuple(buf.shape)}".encode())
        h.update(buf.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def differences(saved: Mapping, current: Mapping, keys: Iterable[str]) -> list[str]:
    """``"key: saved X, now Y"`` for each of ``keys`` whose values differ."""
    return [f"{k}: saved {saved.get(k)!r}, now {current.get(k)!r}" for k in keys if saved.get(k) != current.get(k)]
