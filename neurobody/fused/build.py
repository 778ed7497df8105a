"""Compiling a fused step: the C++ compiler, its options, and the cache of built libraries."""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from .scalar import FusionError

__all__ = ["CXXFLAGS", "LARGE_STEP", "LARGE_STEP_FLAGS", "build_library", "compiler"]

#: the compiler's options ($NEUROBODY_CXXFLAGS replaces them): IEEE arithmetic, with no
#: floating-point traps to preserve (which frees if-conversion). Nothing the compiler may choose
#: by the code around a step: no contraction into fused multiply-adds and no divisions done as
#: products with a shared reciprocal, so that a run's numbers do not depend on what it records or
#: on how its steps are split into calls (a replay recording other ports differed from its
#: exploration by 1e-17 with the first, the co-simulation in one call from a control step per
#: call by 2e-16 with the second). The reciprocals had made the step 8% faster at batch 8
CXXFLAGS = ["-O2", "-march=native", "-fno-math-errno", "-fno-trapping-math", "-ffp-contract=off"]
#: added for a step of more statements than LARGE_STEP: cheaper register allocation and no
#: partial-redundancy elimination, which at -O2 take most of the compile (a quadruped's step of
#: 27,000 statements: 36 s of CPU at -O2, 21 s with these)
LARGE_STEP, LARGE_STEP_FLAGS = 10_000, ["-fno-tree-pre", "-fira-region=one", "-fira-algorithm=priority"]


def compiler() -> str | None:
    """The C++ compiler the fused step uses (``$CXX``, else the first of c++, g++, clang++ found)."""
    return os.environ.get("CXX") or next((c for c in (shutil.which(n) for n in ("c++", "g++", "clang++")) if c), None)


def _cache_dir() -> Path:
    return Path(os.environ.get("NEUROBODY_CACHE", Path(tempfile.gettempdir()) / f"neurobody_{os.getuid()}")) / "fused"


def build_library(source: str, extra_flags: Sequence[str] = ()) -> ctypes.CDLL:
    """Compile C++ ``source`` into a shared library, kept by the hash of the source and flags in
    ``$NEUROBODY_CACHE/fused``; ``extra_flags`` (include and library paths) follow the usual ones.

    Raises:
        FusionError: no C++ compiler, or the source did not compile (with the compiler's message).
    """
    cxx = compiler()
    if cxx is None:
        raise FusionError("the fused step needs a C++ compiler (set $CXX): none of c++, g++, clang++ was found")
    flags = CXXFLAGS + (LARGE_STEP_FLAGS if source.count(";") > LARGE_STEP else [])
    flags = os.environ.get("NEUROBODY_CXXFLAGS", " ".join(flags)).split() + [
        "-std=c++17",
        "-shared",
        "-fPIC",
        "-pthread",
    ]
    extra = list(extra_flags)
    # -march=native: the library is this machine's
    key = hashlib.sha256((platform.node() + cxx + " ".join(flags + extra) + source).encode()).hexdigest()[:24]
    folder = _cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"step_{key}.so"
    if not lib.exists():
        # names of this compile's own (not a pid's: processes of two containers sharing the
        # cache may have the same), since another may be compiling the same step
        fd, name = tempfile.mkstemp(dir=folder, prefix=f"step_{key}.", suffix=".cpp")
        src = Path(name)
        try:
            with os.fdopen(fd, "w") as f:
                f.write(source)
            tmp = src.with_suffix(".so")
            # the extra flags (libraries) after the source, where the linker looks for what it needs
            done = subprocess.run([cxx, *flags, str(src), "-o", str(tmp), *extra], capture_output=True, text=True)
            if done.returncode:
                raise FusionError(f"compiling the fused step failed ({cxx}):\n{done.stderr[-4000:]}")
            os.replace(tmp, lib)
        finally:
            src.unlink(missing_ok=True)
    return ctypes.CDLL(str(lib))
