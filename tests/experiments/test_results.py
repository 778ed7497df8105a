"""Experiment results save to JSON and load back as the same typed objects."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

import pytest

from neurobody.experiments.landscape import LandscapeSettings
from neurobody.experiments.results import Result, strict_json, unsaved
from neurobody.experiments.runs import LOOP_CHUNK, UNROLLED_CHUNK, Stepping
from neurobody.stepping import Mode


@dataclass
class Inner(Result):
    name: str
    values: tuple[float, ...]


@dataclass
class Outer(Result):
    count: int
    inner: Inner
    many: list[Inner]
    by_name: dict[str, Inner]
    maybe: Inner | None
    pair: tuple[int, str]
    worst: float
    cache: object = unsaved()


def _outer() -> Outer:
    a, b = Inner("a", (1.0, 2.5)), Inner("b", ())
    return Outer(3, a, [a, b], {"b": b}, None, (4, "x"), float("nan"), cache=object())


def test_round_trip_rebuilds_nested_results(tmp_path):
    outer = _outer()
    path = outer.save(tmp_path / "outer.json")
    text = path.read_text()
    assert "NaN" not in text and "cache" not in text  # strict JSON; unsaved fields left out
    loaded = Outer.load(path)
    assert isinstance(loaded.inner, Inner) and isinstance(loaded.by_name["b"], Inner)
    assert loaded.inner.values == (1.0, 2.5) and loaded.pair == (4, "x")
    assert loaded.worst is None and loaded.cache is None
    assert loaded.to_json() == outer.to_json() == json.loads(text)


def test_load_names_unknown_and_missing_fields():
    data = _outer().to_json()
    with pytest.raises(ValueError, match="unknown field.*surprise"):
        Outer.from_json({**data, "surprise": 1})
    del data["count"]
    with pytest.raises(ValueError, match="missing field.*count"):
        Outer.from_json(data)
    with pytest.raises(TypeError, match="expected a JSON object"):
        Inner.from_json([1, 2])
    with pytest.raises(TypeError, match="expected a JSON dict"):
        Outer.from_json({**_outer().to_json(), "by_name": "b"})


def test_strict_json_replaces_non_finite_numbers():
    assert strict_json({"a": [math.inf, (1.0, -math.inf)], "b": math.nan}) == {"a": [None, [1.0, None]], "b": None}


def test_settings_refuse_bad_sizes():
    with pytest.raises(ValueError, match="grid"):
        LandscapeSettings(grid=0)
    with pytest.raises(ValueError, match="chunk"):
        Stepping(chunk=0)
    with pytest.raises(ValueError, match=r"stepping must be one of eager, loop, unrolled, compiled, fused, got 'fast'"):
        Stepping(mode="fast")
    # the fused step by default; torch.compile'd unrolled chunks are short
    assert Stepping().options() == {"stepping": Mode.FUSED, "chunk": LOOP_CHUNK, "progress": True}
    assert Stepping(mode="unrolled").options()["chunk"] == UNROLLED_CHUNK
