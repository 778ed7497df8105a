"""Analysis of recorded runs: phase space and landscapes, stable-regime visits and their
statistics, and the largest Lyapunov exponent."""

from .lyapunov import largest_lyapunov, lyapunov_of_circuit
from .phase_space import circular_mean, cluster_points, density_map, last_points, phase_grid, torus_distance, wrap
from .visits import (
    PERFORMANCE_BINS,
    REGIONS,
    SCHEMES,
    PerformanceHistogram,
    RegionStats,
    Residence,
    Visit,
    find_visits,
    performance_histograms,
    region_index,
    region_of,
    region_statistics,
    residence,
    stable_points,
    stable_stretches,
    visits_of_run,
)

__all__ = [
    "circular_mean",
    "cluster_points",
    "density_map",
    "last_points",
    "phase_grid",
    "torus_distance",
    "wrap",
    "largest_lyapunov",
    "lyapunov_of_circuit",
    "PERFORMANCE_BINS",
    "REGIONS",
    "SCHEMES",
    "PerformanceHistogram",
    "RegionStats",
    "Residence",
    "Visit",
    "find_visits",
    "performance_histograms",
    "region_index",
    "region_of",
    "region_statistics",
    "residence",
    "stable_points",
    "stable_stretches",
    "visits_of_run",
]
