"""A muscle body's physics and sensing in C, for :class:`~bodies.mujoco.MujocoBody`'s
``"native"`` backend and the fused co-simulation (:class:`~neurobody.body.CompiledBody`).

The backend keeps one ``MjData`` per copy (as the ``"loop"`` backend) and does in C what the
body does between two control steps: read the muscle lengths, velocities, the Ib signal and the
centre of mass (:meth:`~bodies.mujoco.muscles.MuscleIndex.outputs`), set ``ctrl = tanh(command)``
on the muscle actuators (eq 16), and advance the physics (``mj_step`` then ``mj_step1``, so that
the sensors describe the new state). The fused step calls the same C functions for each system inside its own loop, so a
run gives the same numbers whether the Python side or the fused loop drives the body.

The library is compiled once per machine against the headers and ``libmujoco`` that the
``mujoco`` package ships (:func:`neurobody.fused.build_library`).
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco
import numpy as np

from neurobody.fused import FusionError, build_library

from .muscles import MuscleIndex

__all__ = ["NativeMuscles", "native_library"]

_SOURCE = r"""
#include <mujoco/mujoco.h>
#include <cmath>
#include <cstdint>
#include <thread>
#include <vector>

// the context NativeMuscles builds: the model, the copies' data, sizes, then the arrays of the
// body's MuscleIndex (one entry per muscle unless named otherwise)
struct Ctx {
  const mjModel* m; mjData** d; const int64_t* p;  // p: muscles, physics steps per control step, ib = force, Ib joints
  const int64_t *act, *qadr, *dadr, *ib_muscles, *ib_qadr, *com;
  const double *gear, *offset, *rest, *strength, *scale, *damping, *ib_gain, *k0;
};

static inline Ctx ctx_of(void** c) {
  return Ctx{(const mjModel*)c[0], (mjData**)c[1], (const int64_t*)c[2], (const int64_t*)c[3],
             (const int64_t*)c[4], (const int64_t*)c[5], (const int64_t*)c[6], (const int64_t*)c[7],
             (const int64_t*)c[8], (const double*)c[9], (const double*)c[10], (const double*)c[11],
             (const double*)c[12], (const double*)c[13], (const double*)c[14], (const double*)c[15],
             (const double*)c[16]};
}

// the body outputs of copy b, as MuscleIndex.outputs computes them (the same operations in order)
extern "C" void nb_mj_observe(void** c, int64_t b, double* out) {
  const Ctx x = ctx_of(c);
  const mjData* d = x.d[b];
  const int64_t n = x.p[0];
  const double k0 = x.k0[0];
  for (int64_t j = 0; j < n; ++j) {
    const double length = x.gear[j] * d->qpos[x.qadr[j]] + x.offset[j];
    const double velocity = x.gear[j] * d->qvel[x.dadr[j]];
    const double u = d->ctrl[x.act[j]];
    out[j] = length;
    out[n + j] = velocity;
    out[2 * n + j] = x.p[2] ? -x.scale[j] * (k0 + u) * (length - x.rest[j]) - x.damping[j] * velocity
                            : (k0 + u) / k0 * (length - x.rest[j]) / x.rest[j] * x.strength[j];
  }
  for (int64_t k = 0; k < x.p[3]; ++k) out[2 * n + x.ib_muscles[k]] = x.ib_gain[k] * d->qpos[x.ib_qadr[k]];
  for (int k = 0; k < 6; ++k) out[3 * n + k] = d->sensordata[x.com[k]];
}

// ctrl = tanh(command) on the muscles; 2 where the command is not finite (nothing is set)
static inline int64_t command_one(const Ctx& x, int64_t b, const double* u) {
  const int64_t n = x.p[0];
  for (int64_t j = 0; j < n; ++j)
    if (!std::isfinite(u[j])) return 2;
  for (int64_t j = 0; j < n; ++j) x.d[b]->ctrl[x.act[j]] = std::tanh(u[j]);
  return 0;
}

// nstep physics steps, then the position and velocity stages (sensors) at the new state; 1 where
// MuJoCo reset the copy (a divergence warning) or its state is not finite
static inline int64_t step_one(const Ctx& x, int64_t b, int64_t nstep) {
  mjData* d = x.d[b];
  for (int w = mjWARN_BADQPOS; w <= mjWARN_BADQACC; ++w) d->warning[w].number = 0;
  for (int64_t s = 0; s < nstep; ++s) mj_step(x.m, d);
  mj_step1(x.m, d);
  for (int w = mjWARN_BADQPOS; w <= mjWARN_BADQACC; ++w)
    if (d->warning[w].number) return 1;
  for (int i = 0; i < x.m->nq; ++i)
    if (!std::isfinite(d->qpos[i])) return 1;
  for (int i = 0; i < x.m->nv; ++i)
    if (!std::isfinite(d->qvel[i])) return 1;
  return 0;
}

// one control step of copy b under its command (CompiledBody.act)
extern "C" int64_t nb_mj_act(void** c, int64_t b, const double* u) {
  const Ctx x = ctx_of(c);
  const int64_t bad = command_one(x, b, u);
  return bad ? bad : step_one(x, b, x.p[1]);
}

extern "C" void nb_mj_command(void** c, int64_t B, const double* u, int64_t* status) {
  const Ctx x = ctx_of(c);
  for (int64_t b = 0; b < B; ++b) status[b] = command_one(x, b, u + b * x.p[0]);
}

// every copy nstep physics steps, the copies split over `threads` threads
extern "C" void nb_mj_step(void** c, int64_t B, int64_t nstep, int64_t threads, int64_t* status) {
  const Ctx x = ctx_of(c);
  const int64_t k = threads < 1 ? 1 : (threads > B ? B : threads);
  auto run = [&](int64_t lo, int64_t hi) {
    for (int64_t b = lo; b < hi; ++b) status[b] = step_one(x, b, nstep);
  };
  std::vector<std::thread> pool;
  for (int64_t j = 1; j < k; ++j) pool.emplace_back(run, j * B / k, (j + 1) * B / k);
  run(0, B / k);
  for (auto& t : pool) t.join();
}

extern "C" void nb_mj_observe_all(void** c, int64_t B, int64_t width, double* out) {
  for (int64_t b = 0; b < B; ++b) nb_mj_observe(c, b, out + b * width);
}
"""


@functools.cache
def native_library() -> ctypes.CDLL:
    """The compiled C library (built on first use; needs a C++ compiler).

    Raises:
        neurobody.fused.FusionError: no compiler, or it failed.
    """
    package = Path(mujoco.__file__).parent
    found = sorted(package.glob("libmujoco.so*")) or sorted(package.glob("libmujoco*.dylib"))
    if not found:
        raise FusionError(f"the mujoco package at {package} holds no libmujoco to link the native backend against")
    lib = build_library(
        _SOURCE,
        [f"-I{package / 'include'}", str(found[0]), f"-Wl,-rpath,{package}"],
    )
    void_pp, i64, dbl_p, i64_p = ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p, ctypes.c_void_p
    lib.nb_mj_observe_all.argtypes = [void_pp, i64, i64, dbl_p]
    lib.nb_mj_command.argtypes = [void_pp, i64, dbl_p, i64_p]
    lib.nb_mj_step.argtypes = [void_pp, i64, i64, i64, i64_p]
    for f in (lib.nb_mj_observe_all, lib.nb_mj_command, lib.nb_mj_step):
        f.restype = None
    return lib


class NativeMuscles:
    """The C view of a muscle body's copies: ``datas`` (one ``MjData`` per copy) of ``model``,
    and the arrays of the body's :class:`~bodies.mujoco.muscles.MuscleIndex`, which are read
    through their addresses (so they must be changed in place, as the damage schedule does).
    """

    def __init__(self, model: mujoco.MjModel, datas: list, index: MuscleIndex) -> None:
        self.lib = native_library()
        self.model, self.datas, self.batch = model, datas, len(datas)
        self.n = index.n
        ints = ("act", "qadr", "dadr", "ib_muscles", "ib_qadr", "com_cols")
        reals = ("gear", "offset", "rest", "strength", "scale", "damping", "ib_gain")
        arrays = {name: getattr(index, name) for name in ints + reals}
        for name in ints:
            if arrays[name].dtype != np.int64 or not arrays[name].flags.c_contiguous:
                raise TypeError(f"{name} must be a contiguous int64 array")
        for name in reals:
            if arrays[name].dtype != np.float64 or not arrays[name].flags.c_contiguous:
                raise TypeError(f"{name} must be a contiguous float64 array, changed in place")
        self.params = np.array([self.n, 1, int(index.ib_force), len(index.ib_muscles)], dtype=np.int64)
        self.k0 = np.array([index.k0])
        self._data_pointers = (ctypes.c_void_p * len(datas))(*(d._address for d in datas))
        # the arrays are kept here, so that the addresses stay theirs
        self._arrays = [arrays[k] for k in ints + reals]
        pointers = [model._address, ctypes.addressof(self._data_pointers), self.params.ctypes.data]
        pointers += [a.ctypes.data for a in self._arrays] + [self.k0.ctypes.data]
        self.context = (ctypes.c_void_p * len(pointers))(*pointers)
        self.status = np.zeros(self.batch, dtype=np.int64)
        self.width = 3 * self.n + 6

    @property
    def address(self) -> int:
        """The context's address (what the C functions take)."""
        return ctypes.addressof(self.context)

    def observe(self) -> np.ndarray:
        """The body outputs of every copy, ``[B, 3 n + 6]`` (lengths, velocities, Ib, com_pos, com_vel)."""
        out = np.empty((self.batch, self.width))
        self.lib.nb_mj_observe_all(self.address, self.batch, self.width, out.ctypes.data)
        return out

    def command(self, u: np.ndarray) -> np.ndarray:
        """``ctrl = tanh(u)`` on every copy's muscles (``u [B, n]``); the status per copy (2: not finite)."""
        u = np.ascontiguousarray(u, dtype=np.float64)
        self.lib.nb_mj_command(self.address, self.batch, u.ctypes.data, self.status.ctypes.data)
        return self.status

    def step(self, nstep: int, threads: int) -> np.ndarray:
        """``nstep`` physics steps of every copy on ``threads`` threads; the status per copy (1: diverged)."""
        self.lib.nb_mj_step(self.address, self.batch, int(nstep), int(threads), self.status.ctypes.data)
        return self.status

    def act_address(self, nstep: int) -> tuple[int, int]:
        """The addresses of ``nb_mj_observe`` and ``nb_mj_act``, the latter taking ``nstep``
        physics steps per control step from now on."""
        self.params[1] = int(nstep)
        observe = ctypes.cast(self.lib.nb_mj_observe, ctypes.c_void_p).value
        act = ctypes.cast(self.lib.nb_mj_act, ctypes.c_void_p).value
        return observe, act
