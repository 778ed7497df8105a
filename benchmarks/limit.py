"""An estimate of the machine's limit for a fused step: its statements per system-step (counted
in the generated code, :attr:`neurobody.fused.FusedStepper.step_code`) over this core's measured
throughput, by a small kernel compiled with the fused step's own options and run in the same
process: independent chains of a product and a sum (no fused multiply-adds, as the step), on
scalars and on lanes of 4 float64, and calls of libm's exp on independent arguments.

Most of a step's statements are such products and sums; its mathematical functions are libm
calls, one per lane. So the bound of a step in lanes is ``statements / lane throughput + calls x
(a call's time)``: no code that computes the same numbers runs faster than the arithmetic, and no
code that keeps libm's numbers avoids the calls. Selects, conversions and spills to memory are
counted as arithmetic; the libm functions are priced as exp (tanh, pow and atan2 cost more), so
the bound is optimistic."""

from __future__ import annotations

import ctypes
import re
import time
from dataclasses import dataclass

from neurobody.fused import FusedStepper, build_library
from neurobody.fused.lanes import preamble

#: the libm functions of the generated code (per lane)
CALLS = re.compile(
    r"\bnb_(exp|expm1|log|log1p|sin|cos|tan|tanh|sinh|cosh|atan|atan2|hypot|asin|acos|erf|log2|"
    r"log10|exp2|pow|fmod|remainder|sigmoid)\("
)

_KERNEL = r"""
template <class V> static V nb_chains(int64_t n, V x) {
  V a[12];
  for (int j = 0; j < 12; ++j) a[j] = x + (double)j;
  for (int64_t i = 0; i < n; ++i)
    for (int j = 0; j < 12; ++j) a[j] = a[j] * 0.999999 + 1e-7;
  V s = a[0];
  for (int j = 1; j < 12; ++j) s = s + a[j];
  return s;
}
// 24 n operations (12 products, 12 sums per iteration), on scalars or lanes of 4
extern "C" double nb_scalar_ops(int64_t n, double x) { return nb_chains<double>(n, x); }
extern "C" double nb_lane_ops(int64_t n, double x) { return nb_chains<nb_vf64>(n, nb_put<double>(x))[1]; }
// n calls of exp on arguments that do not wait for the previous call
extern "C" double nb_exp_calls(int64_t n, double x) {
  double s = 0;
  for (int64_t i = 0; i < n; ++i) s += std::exp(x + 1e-9 * (double)i);
  return s;
}
"""


@dataclass(frozen=True)
class Throughput:
    """This core's measured rates: scalar and lane-element operations per ns, ns per exp call."""

    scalar_per_ns: float
    lane_per_ns: float
    call_ns: float

    def best(self, other: Throughput | None) -> Throughput:
        """The better of two measurements, rate by rate (a shared machine's load only slows one)."""
        if other is None:
            return self
        return Throughput(
            max(self.scalar_per_ns, other.scalar_per_ns),
            max(self.lane_per_ns, other.lane_per_ns),
            min(self.call_ns, other.call_ns),
        )


def throughput(repeats: int = 5) -> Throughput:
    """The kernel's rates, best of ``repeats`` (a shared machine's load only slows a repeat)."""
    lib = build_library(preamble(4) + _KERNEL)
    rates = []
    for name, n, work in (
        ("nb_scalar_ops", 2_000_000, 24),
        ("nb_lane_ops", 2_000_000, 96),
        ("nb_exp_calls", 2_000_000, 1),
    ):
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = ctypes.c_double, [ctypes.c_int64, ctypes.c_double]
        best = float("inf")
        for _ in range(repeats):
            t0 = time.perf_counter()
            fn(n, 0.5)
            best = min(best, time.perf_counter() - t0)
        rates.append(work * n / (best * 1e9))
    return Throughput(rates[0], rates[1], 1 / rates[2])


def limit_lines(stepper: FusedStepper, measured: float, machine: Throughput) -> list[str]:
    """Lines that set the measured rate (system-steps/s) beside the bounds of this step on this core."""
    statements = len(stepper.step_code)
    calls = sum(len(CALLS.findall(line)) for line in stepper.step_code)
    scalar = 1e9 / (statements / machine.scalar_per_ns + calls * machine.call_ns)
    lanes = 1e9 / (statements / machine.lane_per_ns + calls * machine.call_ns)
    mine = lanes if stepper.lanes > 1 else scalar
    return [
        f"  limit: {statements} statements per system-step ({calls} libm calls); this core:"
        f" {machine.scalar_per_ns:.2f} scalar ops/ns, {machine.lane_per_ns:.2f} lane ops/ns (4 lanes),"
        f" exp {machine.call_ns:.1f} ns",
        f"  bound: scalar {scalar:12,.0f}  lanes of 4 with libm per lane {lanes:12,.0f} system-steps/s;"
        f" measured {measured:12,.0f} = {measured / mine:.2f} of the bound of its lanes ({stepper.lanes})",
    ]
