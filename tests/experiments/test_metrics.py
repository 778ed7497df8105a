"""Scalar series and visits go to a TorchRL logger (CSV here) at their integration steps."""

from __future__ import annotations

import pytest
import torch

from neurobody.analysis import Visit
from neurobody.experiments.metrics import log_series, log_visits, make_logger, read_csv_series

DT = 0.01


def test_series_are_logged_per_system_at_their_steps_and_thinned(tmp_path):
    logger = make_logger("csv", tmp_path, "run")
    time = torch.arange(10, dtype=torch.float64) * 0.2  # sampled every 20 steps
    values = torch.stack([torch.arange(10.0), -torch.arange(10.0)]).double()
    assert log_series(logger, time, {"E": values}, ["basic_0", "learning_0"], DT) == 10
    steps, logged = read_csv_series(tmp_path / "run", "E/learning_0")
    assert steps == list(range(0, 200, 20)) and logged == [-float(v) for v in range(10)]
    other = make_logger("csv", tmp_path, "thin")
    assert log_series(other, time, {"E": values}, ["basic_0", "learning_0"], DT, most=4) == 4
    assert read_csv_series(tmp_path / "thin", "E/basic_0") == ([0, 60, 120, 180], [0.0, 3.0, 6.0, 9.0])
    with pytest.raises(ValueError, match="series 'E' has shape"):
        log_series(logger, time, {"E": values[:1]}, ["basic_0", "learning_0"], DT)


def test_visits_are_logged_as_a_running_count(tmp_path):
    logger = make_logger("csv", tmp_path, "run")
    visit = Visit(0, 1.5, 2.0, 0.5, "A", (-2.0, -2.0), 0.7, 0.5, (-2.0, -2.0), False, 3, 4)
    log_visits(logger, [[visit, visit], []], ["basic_0", "basic_1"], DT)
    assert read_csv_series(tmp_path / "run", "visits/basic_0") == ([150, 150], [1.0, 2.0])
    assert read_csv_series(tmp_path / "run", "visit_max_E/basic_0")[1] == [0.7, 0.7]


def test_unknown_logger_is_refused(tmp_path):
    assert make_logger("none", tmp_path, "run") is None
    with pytest.raises(ValueError, match="unknown logger 'nope'"):
        make_logger("nope", tmp_path, "run")
