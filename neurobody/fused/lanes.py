"""Lanes: a fused step computes ``lanes`` systems at once, each C++ value a GCC/Clang vector
(``__attribute__((vector_size))``) of one element per system, so that an addition of four
float64 systems is one AVX2 instruction. :func:`preamble` defines the lane types and the ``nb_``
functions the generated code calls (:data:`~neurobody.fused.scalar.ELEMENTWISE`), overloaded for
scalars and lanes alike: with ``lanes = 1`` every value is a C++ scalar, as before lanes.

A lane's arithmetic is its system's: additions, products, divisions, square roots and
conversions are IEEE operations in a vector as in a scalar (and contraction into fused
multiply-adds is off, :data:`~neurobody.fused.build.CXXFLAGS`); a branch (``where``, ``clamp``,
a minimum) is a select of both sides; a mathematical function (exp, tanh, atan2, pow, ...) is
libm's scalar function called on each lane. So a system's numbers do not depend on the lanes it
shares, nor on the batch: a batch equals its systems run one by one, to the bit.

Those calls are most of a lane's time on the paper's circuit (54 per system-step). glibc's vector
libm (libmvec, its AVX2 functions) computes exp, tanh, sin, cos, log and atan2 of four float64
lanes at once, within 4 ulp of libm's scalar results, not equal to them. It is the default where
it is there (x86-64 with glibc's ``libmvec``, :func:`vector_libm`; ``$NEUROBODY_FUSED_LIBMVEC=0``
calls the scalar libm per lane instead, as the builds before it did), and then a single system
runs in a lane of four too (the other three repeat it), so that a system's numbers still do not
depend on its batch: a batch equals its systems run alone to the bit, and a replay its run.
Against the scalar libm, every fused run moves by rounding (a chaotic run's trajectory then
departs from the scalar one's as it would under another rounding of any one step).

In a co-simulation (:class:`~neurobody.fused.Coupling`) the neural step runs in lanes and the
body's C entry points are called system by system (a lane's systems in turn); a system whose body
fails stops alone, its lane computing on for the others.

Booleans are lanes of masks (-1 true, 0 false) of the 64-bit integer type that ``int64_t`` is
not, so that C++ overloads tell them from int64 lanes; every boolean the step computes is made
a mask again (``nb_cvt<bool>``), so that arithmetic on booleans stays as C++ does it on scalars.
"""

from __future__ import annotations

import functools
import os
import platform

import torch

from .build import build_library
from .scalar import FusionError

__all__ = ["LIBMVEC_FLAGS", "lanes_for", "preamble", "vector_libm"]

#: how the step links glibc's vector libm
LIBMVEC_FLAGS = ("-lmvec",)


def vector_libm() -> bool:
    """Whether float64 lanes of 4 call glibc's vector libm: ``$NEUROBODY_FUSED_LIBMVEC`` ``1`` or
    ``0``, else wherever the machine has it (x86-64, and glibc's AVX2 ``libmvec`` links and loads)."""
    chosen = os.environ.get("NEUROBODY_FUSED_LIBMVEC", "")
    if chosen not in ("", "0", "1"):
        raise ValueError(f"$NEUROBODY_FUSED_LIBMVEC must be 0 or 1, got {chosen!r}")
    return chosen == "1" or (not chosen and _has_libmvec())


@functools.cache
def _has_libmvec() -> bool:
    # a probe that calls one function, compiled once per machine (the libraries' cache)
    if platform.machine() not in ("x86_64", "AMD64"):
        return False
    try:
        build_library(_PROBE, LIBMVEC_FLAGS)
    except (FusionError, OSError):
        return False
    return True


_PROBE = r"""
#include <immintrin.h>
extern "C" __m256d _ZGVdN4v_exp(__m256d);
extern "C" double nb_probe(double x) { return _mm256_cvtsd_f64(_ZGVdN4v_exp(_mm256_set1_pd(x))); }
"""


def lanes_for(dtype: torch.dtype, batch: int) -> int:
    """The systems a lane holds by default: a 32-byte vector's worth (AVX2: 4 float64, 8 float32),
    or 1 where the batch is a single system (a lane of one is the scalar code; with the vector
    libm a lane of 4 float64, so that a system's numbers do not depend on its batch)."""
    lanes = 32 // torch.empty((), dtype=dtype).element_size()
    return 1 if batch <= 1 and not (vector_libm() and dtype == torch.float64) else lanes


def preamble(lanes: int, libmvec: bool = False) -> str:
    """The C++ that the generated step starts with: lanes of ``lanes`` systems (``libmvec``: float64
    lanes of 4 call glibc's vector libm, linked with :data:`LIBMVEC_FLAGS`)."""
    if lanes < 1 or lanes & (lanes - 1):
        raise ValueError(f"lanes must be a power of two, got {lanes}")
    return f"#define NB_W {lanes}\n" + ("#define NB_LIBMVEC 1\n" if libmvec else "") + _PREAMBLE


_PREAMBLE = r"""
#include <cmath>
#include <cstdint>
#include <thread>
#include <type_traits>
#include <vector>
#ifdef __AVX__
#include <immintrin.h>
#endif
// lanes of NB_W systems: a vector type per scalar type (NB_W = 1: the scalar types themselves)
using nb_bool_el = std::conditional_t<std::is_same_v<int64_t, long>, long long, long>;
template <class T> struct nb_vec_s { using type = T; };
template <class X> struct nb_el_s { using type = X; };
#if NB_W > 1
typedef double nb_vf64 __attribute__((vector_size(8 * NB_W)));
typedef float nb_vf32 __attribute__((vector_size(4 * NB_W)));
typedef int64_t nb_vi64 __attribute__((vector_size(8 * NB_W)));
typedef int32_t nb_vi32 __attribute__((vector_size(4 * NB_W)));
typedef nb_bool_el nb_vb __attribute__((vector_size(8 * NB_W)));
#define NB_LANE(T, V) \
  template <> struct nb_vec_s<T> { using type = V; }; \
  template <> struct nb_el_s<V> { using type = T; };
NB_LANE(double, nb_vf64) NB_LANE(float, nb_vf32) NB_LANE(int64_t, nb_vi64)
NB_LANE(int32_t, nb_vi32) NB_LANE(bool, nb_vb)
#else
struct nb_vf64 {};
struct nb_vf32 {};
struct nb_vb {};
#endif
template <class T> using nb_lanes = typename nb_vec_s<T>::type;
template <class X> using nb_el = typename nb_el_s<X>::type;
template <class X> constexpr bool nb_is_vec = !std::is_arithmetic_v<X>;
template <class... X> constexpr bool nb_any_vec = (nb_is_vec<X> || ...);
template <class A, class B> using nb_common = std::common_type_t<nb_el<A>, nb_el<B>>;
// lane l of x (a scalar is every lane)
template <class X> static inline nb_el<X> nb_at(X x, int l) {
  if constexpr (!nb_is_vec<X>) return x;
  else if constexpr (std::is_same_v<X, nb_vb>) return x[l] != 0;
  else return x[l];
}
// x converted to To lane by lane, as C++ converts a scalar (to bool: nonzero, a mask)
template <class To, class X> static inline auto nb_cvt(X x) {
  if constexpr (!nb_is_vec<X>) return (To)x;
  else if constexpr (std::is_same_v<To, bool>) return __builtin_convertvector(x != 0, nb_vb);
  else if constexpr (std::is_same_v<X, nb_vb>) return __builtin_convertvector(x & 1, nb_lanes<To>);
  else return __builtin_convertvector(x, nb_lanes<To>);
}
// x as lanes of To (a scalar in every lane)
template <class To, class X> static inline nb_lanes<To> nb_put(X x) {
  if constexpr (nb_is_vec<X> || NB_W == 1) return nb_cvt<To>(x);
  else if constexpr (std::is_same_v<To, bool>) return nb_lanes<To>{} + (x ? -1 : 0);
  else return nb_lanes<To>{} + (To)x;
}
// the lanes of system idx[l] of an array of `stride` values per system
template <class T> static inline nb_lanes<T> nb_gather(const T* p, int64_t stride, const int64_t* idx) {
  if constexpr (NB_W == 1) return p[idx[0] * stride];
  else {
    nb_lanes<T> r;
    // a bool in memory is 0 or 1, in a lane a mask
    for (int l = 0; l < NB_W; ++l) r[l] = std::is_same_v<T, bool> ? -(int)p[idx[l] * stride] : p[idx[l] * stride];
    return r;
  }
}
// lane l of x set to v (a scalar: x itself)
template <class X, class S> static inline void nb_set(X& x, int l, S v) {
  if constexpr (nb_is_vec<X>) x[l] = v;
  else x = v;
}
template <class X> static inline bool nb_any(X x) {
  if constexpr (!nb_is_vec<X>) return x;
  else {
    bool any = false;
    for (int l = 0; l < NB_W; ++l) any = any || x[l];
    return any;
  }
}
// f of each lane: libm's scalar functions, so that a lane's numbers are its system's alone
template <class F, class... X> static inline auto nb_map(F f, X... x) {
  using R = decltype(f(nb_at(x, 0)...));
  if constexpr (!nb_any_vec<X...>) return f(x...);
  else {
    nb_lanes<R> r;
    for (int l = 0; l < NB_W; ++l) r[l] = f(nb_at(x, l)...);
    return r;
  }
}
#define NB_MAP(name, f) \
  template <class... X> static inline auto name(X... x) { return nb_map([](auto... a) { return f(a...); }, x...); }
NB_MAP(nb_exp, std::exp) NB_MAP(nb_expm1, std::expm1) NB_MAP(nb_log, std::log) NB_MAP(nb_log1p, std::log1p)
NB_MAP(nb_sin, std::sin) NB_MAP(nb_cos, std::cos) NB_MAP(nb_tan, std::tan)
NB_MAP(nb_tanh, std::tanh) NB_MAP(nb_sinh, std::sinh) NB_MAP(nb_cosh, std::cosh) NB_MAP(nb_atan, std::atan)
NB_MAP(nb_atan2, std::atan2) NB_MAP(nb_hypot, std::hypot) NB_MAP(nb_asin, std::asin) NB_MAP(nb_acos, std::acos)
NB_MAP(nb_erf, std::erf) NB_MAP(nb_log2, std::log2) NB_MAP(nb_log10, std::log10) NB_MAP(nb_exp2, std::exp2)
NB_MAP(nb_floor, std::floor) NB_MAP(nb_ceil, std::ceil) NB_MAP(nb_trunc, std::trunc)
NB_MAP(nb_nearbyint, std::nearbyint) NB_MAP(nb_pow, std::pow) NB_MAP(nb_fmod, std::fmod)
#if defined(NB_LIBMVEC) && defined(__AVX2__) && NB_W == 4
// glibc's vector libm (within 4 ulp of its scalar functions): the default where it is there
#define NB_MVEC(name, f, ...) \
  extern "C" __m256d f(__VA_ARGS__); \
  static inline nb_vf64 name(nb_vf64 a) { return (nb_vf64)f((__m256d)a); }
NB_MVEC(nb_exp, _ZGVdN4v_exp, __m256d) NB_MVEC(nb_tanh, _ZGVdN4v_tanh, __m256d)
NB_MVEC(nb_sin, _ZGVdN4v_sin, __m256d) NB_MVEC(nb_cos, _ZGVdN4v_cos, __m256d)
NB_MVEC(nb_log, _ZGVdN4v_log, __m256d)
extern "C" __m256d _ZGVdN4vv_atan2(__m256d, __m256d);
static inline nb_vf64 nb_atan2(nb_vf64 a, nb_vf64 b) { return (nb_vf64)_ZGVdN4vv_atan2((__m256d)a, (__m256d)b); }
static inline nb_vf64 nb_atan2(nb_vf64 a, double b) { return nb_atan2(a, nb_put<double>(b)); }
static inline nb_vf64 nb_atan2(double a, nb_vf64 b) { return nb_atan2(nb_put<double>(a), b); }
#endif
// a square root is exact (IEEE) in a vector instruction as in a scalar one
template <class X> static inline auto nb_sqrt(X x) {
#ifdef __AVX__
  if constexpr (std::is_same_v<X, nb_vf64> && sizeof(X) == 32) return (X)_mm256_sqrt_pd((__m256d)x);
  else if constexpr (std::is_same_v<X, nb_vf32> && sizeof(X) == 32) return (X)_mm256_sqrt_ps((__m256)x);
  else
#endif
  return nb_map([](auto a) { return std::sqrt(a); }, x);
}
// |x| of a float lane: its sign bit cleared, as std::abs (of -0 and NaN too)
template <class X> static inline auto nb_abs(X x) {
  if constexpr (std::is_same_v<X, nb_vf64>) return (X)((nb_lanes<int64_t>)x & INT64_MAX);
  else if constexpr (std::is_same_v<X, nb_vf32>) return (X)((nb_lanes<int32_t>)x & INT32_MAX);
  else return nb_map([](auto a) { return std::abs(a); }, x);
}
// x ** y for a constant y, as torch computes it: a product for 2 and 3 (and -2), a square root for
// 1/2 and -1/2, a reciprocal for -1, else pow
template <class X, class Y> static inline auto nb_pow_scalar(X x, Y y) {
  if constexpr (std::is_floating_point_v<nb_el<X>>) {
    if (y == 2) return x * x;
    if (y == 3) return x * x * x;
    if (y == -2) return 1 / (x * x);
    if (y == 0.5) return nb_sqrt(x);
    if (y == -0.5) return 1 / nb_sqrt(x);
    if (y == -1) return 1 / x;
  }
  return nb_pow(x, y);
}
// c ? a : b, a select of both sides in lanes
template <class C, class A, class B> static inline auto nb_where(C c, A a, B b) {
  if constexpr (!nb_any_vec<C, A, B>) return c ? a : b;
  else {
    using E = nb_common<A, B>;
    if constexpr (!nb_is_vec<C>) return c ? nb_put<E>(a) : nb_put<E>(b);
    // a select's condition has the elements' size
    else if constexpr (sizeof(nb_lanes<E>) == sizeof(nb_vb)) return c ? nb_put<E>(a) : nb_put<E>(b);
    else return __builtin_convertvector(c, nb_lanes<int32_t>) ? nb_put<E>(a) : nb_put<E>(b);
  }
}
// NaN-propagating, as torch.minimum / maximum / clamp
template <class A, class B> static inline auto nb_min(A a, B b) {
  if constexpr (!nb_any_vec<A, B>) return (a < b || a != a) ? a : (decltype(a + b))b;
  else {
    const auto x = nb_put<nb_common<A, B>>(a), y = nb_put<nb_common<A, B>>(b);
    return ((x < y) | (x != x)) ? x : y;
  }
}
template <class A, class B> static inline auto nb_max(A a, B b) {
  if constexpr (!nb_any_vec<A, B>) return (a > b || a != a) ? a : (decltype(a + b))b;
  else {
    const auto x = nb_put<nb_common<A, B>>(a), y = nb_put<nb_common<A, B>>(b);
    return ((x > y) | (x != x)) ? x : y;
  }
}
static inline bool nb_not(bool a) { return !a; }
template <class T> static inline T nb_not(T a) { return ~a; }
template <class A, class B> static inline auto nb_and(A a, B b) {
  if constexpr (!nb_any_vec<A, B>) return (bool)a && (bool)b;
  else return nb_put<bool>(nb_cvt<bool>(a)) & nb_put<bool>(nb_cvt<bool>(b));
}
template <class A, class B> static inline auto nb_or(A a, B b) {
  if constexpr (!nb_any_vec<A, B>) return (bool)a || (bool)b;
  else return nb_put<bool>(nb_cvt<bool>(a)) | nb_put<bool>(nb_cvt<bool>(b));
}
template <class A> static inline auto nb_lnot(A a) {
  if constexpr (!nb_is_vec<A>) return !(bool)a;
  else return ~nb_cvt<bool>(a);
}
template <class T> static inline T nb_sigmoid(T a) { return 1 / (1 + nb_exp(-a)); }
template <class T> static inline auto nb_sign(T a) {
  return nb_map([](auto x) { return (decltype(x))(((decltype(x))0 < x) - (x < (decltype(x))0)); }, a);
}
// Python's modulo, as torch.remainder: the result has the divisor's sign
template <class A, class B> static inline auto nb_remainder(A a, B b) {
  return nb_map([](auto x, auto y) {
    auto m = std::fmod(x, y);
    if (m != 0 && ((y < 0) != (m < 0))) m += y;
    return m;
  }, a, b);
}
"""
