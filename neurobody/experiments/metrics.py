"""Scalar time series of a run to the loggers users have (TorchRL's: CSV by default, TensorBoard or
Weights & Biases when installed), beside the memory-mapped TensorDict logs, which stay the
primary record (:mod:`neurobody.recording`).

Each series is logged per system as ``<series>/<system label>`` (``E/basic_0``) at the
integration step it was sampled at, thinned to at most ``most`` points per series; the visits to
the stable regime are logged as a running count and the highest E of each visit, at the step the
visit began.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from torch import Tensor
from torchrl.record.loggers import Logger
from torchrl.record.loggers.utils import get_logger

from ..analysis import Visit
from .exploration import KINDS, ExplorationStudy

__all__ = ["LOGGERS", "log_exploration", "log_series", "log_visits", "make_logger", "read_csv_series"]

#: the logger kinds :func:`make_logger` knows ("none": no logger)
LOGGERS = ("csv", "tensorboard", "wandb", "none")


def make_logger(kind: str, folder: Path, name: str) -> Logger | None:
    """A TorchRL logger of ``kind`` (one of :data:`LOGGERS`) writing under ``folder`` as experiment
    ``name``; ``None`` for ``"none"``. TensorBoard and W&B need their packages installed."""
    if kind not in LOGGERS:
        raise ValueError(f"unknown logger {kind!r}; choose from {', '.join(LOGGERS)}")
    if kind == "none":
        return None
    return get_logger(kind, logger_name=str(folder), experiment_name=name)


def _steps(time: Tensor, dt: float) -> list[int]:
    return [round(float(t) / dt) for t in time]


def log_series(
    logger: Logger,
    time: Tensor,
    series: Mapping[str, Tensor],
    labels: Sequence[str],
    dt: float,
    most: int = 2000,
) -> int:
    """Log each ``series[name]`` ``[B, T]`` (sampled at ``time`` ``[T]``, s) as ``name/labels[b]``
    at step ``round(time / dt)``, every ``ceil(T / most)``-th sample. Returns the samples logged
    per series."""
    for name, values in series.items():
        if values.shape != (len(labels), len(time)):
            raise ValueError(f"series {name!r} has shape {tuple(values.shape)}, expected [{len(labels)}, {len(time)}]")
    stride = max(1, -(-len(time) // most))
    picks = range(0, len(time), stride)
    steps = _steps(time[::stride], dt)
    for i, step in zip(picks, steps, strict=True):
        logger.log_metrics(
            {f"{name}/{label}": float(v[b, i]) for name, v in series.items() for b, label in enumerate(labels)},
            step=step,
        )
    return len(steps)


def log_visits(logger: Logger, visits: Sequence[Sequence[Visit]], labels: Sequence[str], dt: float) -> None:
    """Per system, ``visits/<label>`` (the visits so far) and ``visit_max_E/<label>`` at the step
    each visit to the stable regime began."""
    for label, per in zip(labels, visits, strict=True):
        for count, v in enumerate(per, start=1):
            step = round(v.start / dt)
            logger.log_metrics({f"visits/{label}": count, f"visit_max_E/{label}": v.max_e}, step=step)


def log_exploration(study: ExplorationStudy, logger: Logger, dt: float, most: int = 2000) -> None:
    """E, mu and E_d of every system of an exploration computed in this process (after the
    warm-up) and its visits, labelled ``basic_<seed>`` and ``learning_<seed>``."""
    if study.data is None:
        raise ValueError("a loaded ExplorationStudy holds no records: log one computed in this process")
    labels = [f"{kind}_{seed}" for kind in KINDS for seed in range(study.seeds)]
    data = study.data
    series = {name: data[name] for name in ("E", "mu", "E_d")}
    log_series(logger, data["time"][0], series, labels, dt, most)
    log_visits(logger, study.visits, labels, dt)


def read_csv_series(folder: Path, name: str) -> tuple[list[int], list[float]]:
    """The steps and values a CSV logger wrote for the scalar ``name`` under ``folder`` (the
    logger's experiment folder)."""
    rows = [line.split(",") for line in (Path(folder) / "scalars" / f"{name}.csv").read_text().splitlines()]
    return [int(s) for s, _ in rows], [float(v) for _, v in rows]
