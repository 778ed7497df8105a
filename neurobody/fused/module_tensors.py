"""A module's tensors as a fused step reads them: by name, where each lives, and swapped for
others while the step is traced (:class:`~neurobody.fused.stepper.FusedStepper` reads them by
address at every call, so it keeps where they live rather than the tensors)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

__all__ = ["named_tensors", "swapped_tensors", "tensor_slots"]


class swapped_tensors:
    """Temporarily replace a module's tensors (in :func:`named_tensors` order) by others."""

    def __init__(self, module: torch.nn.Module, values: Sequence[Tensor]) -> None:
        self.module, self.values = module, values

    def __enter__(self):
        self.saved = []
        for (owner, table, leaf), new in zip(tensor_slots(self.module), self.values, strict=True):
            self.saved.append((owner, table, leaf, getattr(owner, table)[leaf]))
            getattr(owner, table)[leaf] = new

    def __exit__(self, *exc):
        for owner, table, leaf, old in self.saved:
            getattr(owner, table)[leaf] = old


def named_tensors(module: torch.nn.Module) -> list[tuple[str, Tensor]]:
    """The tensors a step reads from the module: its buffers, then its parameters (a tensor
    registered twice is replaced under both names)."""
    return list(module.named_buffers(remove_duplicate=False)) + list(module.named_parameters(remove_duplicate=False))


def tensor_slots(module: torch.nn.Module) -> list[tuple[torch.nn.Module, str, str]]:
    """Where each of :func:`named_tensors` lives: its owner, its table, its name there."""
    slots = []
    for table, named in (("_buffers", module.named_buffers), ("_parameters", module.named_parameters)):
        for name, _ in named(remove_duplicate=False):
            owner, _, leaf = name.rpartition(".")
            slots.append((module.get_submodule(owner) if owner else module, table, leaf))
    return slots
