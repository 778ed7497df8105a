"""Command-line options the recipes share (the recipes import this, never each other)."""

from __future__ import annotations

import argparse

from .runs import LOOP_CHUNK, UNROLLED_CHUNK, Stepping

__all__ = ["add_stepping_arguments", "stepping_of"]


def add_stepping_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup, threads: int = 1) -> None:
    """``--eager``, ``--unrolled``, ``--chunk``, ``--threads`` (default ``threads``),
    ``--no-progress`` (every mass-spring recipe's)."""
    p.add_argument("--eager", action="store_true", help="do not compile the stepping (slower; no compile wait)")
    p.add_argument(
        "--unrolled",
        action="store_true",
        help="torch.compile unrolled chunks instead of the fused step (the engine's first stepper; slower)",
    )
    p.add_argument(
        "--chunk",
        type=int,
        help=f"steps per call (default {LOOP_CHUNK}; {UNROLLED_CHUNK} with --unrolled, whose compile grows with it)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=threads,
        help=f"torch threads, and the fused step's threads over systems (default {threads}; more than the"
        " idle cores oversubscribe a busy machine)",
    )
    p.add_argument("--no-progress", action="store_true")


def stepping_of(args: argparse.Namespace) -> Stepping:
    """The :class:`Stepping` of :func:`add_stepping_arguments`' options."""
    return Stepping(eager=args.eager, unrolled=args.unrolled, chunk=args.chunk, progress=not args.no_progress)
