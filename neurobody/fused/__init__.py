"""The fused stepper: a circuit's step lowered to one C++ loop over systems and steps.

Inductor compiles a step well, but its wrapper allocates every intermediate buffer of the step
anew each iteration of a ``while_loop``; on the paper's circuit at batch 8 that overhead was 87%
of a step (the profile in ``docs/reproduction.md``). Here the step is traced once (``make_fx``,
one system, every buffer of the circuit an input) into aten operations, and each tensor of the
trace is expanded into its elements: the per-unit sizes are tiny (3 muscles, 6 afferents), so a
step becomes straight-line scalar code, and a sum over units an unrolled sum. That code is emitted as the body of

    for each lane of systems b..b+W-1:  load their state into locals
        for each step i:  the step (the integrator's stages, the discrete updates, the events)
        store their state; evaluate the recorded ports

compiled with the system's C++ compiler and called through ``ctypes``: nothing is allocated per
step and the state stays in local variables. Each local is a lane of ``W`` systems, a vector of
the CPU's vector instructions (:mod:`~neurobody.fused.lanes`: 4 float64 or 8 float32 with AVX2; a
batch of one system is scalar code), with each system's arithmetic unchanged: a batch equals its
systems run alone, to the bit. The lanes of a call may be split over threads (``threads``).

Any circuit of blocks takes this path, a user's own blocks included, as long as its step uses the
aten operations in :data:`ELEMENTWISE` and the shape operations below (an unsupported one raises
:class:`FusionError`, naming it); nothing in it knows the paper's circuit. Requirements that
tracing imposes: blocks never mix systems (the trace is of one), a step's Python control flow does
not depend on tensor values, and what a block holds per system is declared
(:meth:`~neurobody.block.Block.register_per_system`): every other tensor it holds (a buffer, an
``nn.Parameter``, a plain attribute) is shared by the systems. Integers shared by the systems (an
index permutation) are compiled in, so that they can index. A tensor that requires a gradient is
refused: autograd follows eager stepping only.

Events are kept as :meth:`~neurobody.simulator.Simulator.advance_loop` keeps them: the first
``slots`` of each kind per system and chunk, with their step index, and the count.

A co-simulation with an external body that has C entry points (a
:class:`~neurobody.body.CompiledBody`, e.g. a MuJoCo body) runs inside the same loop
(:class:`Coupling`): before each control step the body's outputs are written into the held body's
state, after it the command goes to the body, which advances its physics there, so that a call
covers many control steps with no Python between them.

The compiled libraries are kept by the hash of their source in ``$NEUROBODY_CACHE/fused`` (by
default in the temporary folder), so a circuit compiles once per machine; ``$CXX`` and
``$NEUROBODY_CXXFLAGS`` choose the compiler and its options,
``$NEUROBODY_FUSED_LANES`` the systems of a lane (1: one at a time) and ``$NEUROBODY_FUSED_LIBMVEC``
whether float64 lanes call glibc's vector libm (1, the default where it is there) or its scalar
functions lane by lane (0; :mod:`~neurobody.fused.lanes`).
"""

from .build import CXXFLAGS, build_library, compiler
from .lanes import lanes_for
from .lowering import RULES
from .scalar import ELEMENTWISE, FusionError
from .stepper import MIN_WORK_PER_THREAD, Coupling, FusedStepper

__all__ = [
    "CXXFLAGS",
    "ELEMENTWISE",
    "MIN_WORK_PER_THREAD",
    "RULES",
    "Coupling",
    "FusedStepper",
    "FusionError",
    "build_library",
    "compiler",
    "lanes_for",
]
