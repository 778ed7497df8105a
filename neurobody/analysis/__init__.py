"""Analysis of recorded runs: phase space, landscapes and (later) visit statistics."""

from .phase_space import circular_mean, cluster_points, density_map, last_points, phase_grid, torus_distance, wrap

__all__ = ["circular_mean", "cluster_points", "density_map", "last_points", "phase_grid", "torus_distance", "wrap"]
