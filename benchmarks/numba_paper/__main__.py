"""The numba reference's step rate at batch 1 and 256: ``python -m benchmarks.numba_paper``."""

from .start import benchmark

for batch, steps in ((1, 200_000), (256, 2_000)):
    print(f"B = {batch:4d}: {benchmark(batch, steps):,.0f} system-steps/s (N = 3, dt = 1e-3, RK4, one thread)")
