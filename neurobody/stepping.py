"""How a simulator steps its circuit: one name for each mode, from the slowest to the fastest.

=============  ==================================================================================
``eager``      torch operations, a chunk of steps unrolled in Python (always works; the only
               mode that autograd follows)
``loop``       the same steps as the body of a loop in Python, with events kept in slots (bit
               for bit ``eager``)
``unrolled``   ``torch.compile`` of the unrolled chunk (compile time grows with the chunk)
``compiled``   ``torch.compile`` (inductor, C++ wrapper) of a ``while_loop`` of single steps
``fused``      the step traced and lowered to one C++ loop over systems and steps
               (:mod:`neurobody.fused`); with an external body that has C entry points, the
               body's physics runs inside the same loop (reported as ``fused_body``)
=============  ==================================================================================

A mode that cannot run falls back along :data:`FALLBACK`: ``fused`` to ``compiled`` (a step the
fusion cannot lower), any compiled mode to ``loop`` or ``eager`` (torch.compile failing, or a
parameter that needs a gradient), each step down with a warning naming why; a run's meta records
the mode that ran (``stepping``) and every step down (``fallbacks``).
"""

from __future__ import annotations

from enum import Enum

__all__ = ["FALLBACK", "MODES", "Mode", "mode_of"]


class Mode(str, Enum):
    """A stepping mode (see the module's table); its value is its name on a command line."""

    EAGER = "eager"
    LOOP = "loop"
    UNROLLED = "unrolled"
    COMPILED = "compiled"
    FUSED = "fused"
    #: reported, not requested: ``fused`` with the body's physics inside the loop
    FUSED_BODY = "fused_body"

    def __str__(self) -> str:
        return self.value

    @property
    def looped(self) -> bool:
        """Whether the mode steps a chunk as a loop of single steps (events in slots)."""
        return self in (Mode.LOOP, Mode.COMPILED, Mode.FUSED, Mode.FUSED_BODY)

    @property
    def compiled(self) -> bool:
        """Whether the mode compiles anything."""
        return self not in (Mode.EAGER, Mode.LOOP)


#: the modes a simulator is asked for
MODES = (Mode.EAGER, Mode.LOOP, Mode.UNROLLED, Mode.COMPILED, Mode.FUSED)

#: where each mode falls back to when it cannot run (eager stepping always can)
FALLBACK = {
    Mode.FUSED_BODY: Mode.FUSED,
    Mode.FUSED: Mode.COMPILED,
    Mode.COMPILED: Mode.LOOP,
    Mode.UNROLLED: Mode.EAGER,
    Mode.LOOP: Mode.EAGER,
}


def mode_of(value: str | Mode) -> Mode:
    """``value`` as a :class:`Mode`.

    Raises:
        ValueError: not one of :data:`MODES`' names.
    """
    try:
        mode = Mode(value)
    except ValueError:
        raise ValueError(f"stepping must be one of {', '.join(m.value for m in MODES)}, got {value!r}") from None
    if mode not in MODES:
        raise ValueError(f"stepping {mode.value!r} is reported, not requested: ask for 'fused'")
    return mode
