"""Typed experiment results that save to and load from JSON.

A result is a dataclass deriving from :class:`Result`. Its fields hold plain numbers, strings,
lists, dicts and nested result dataclasses; :meth:`Result.save` writes them as strict JSON (NaN
and infinities as ``null``) and :meth:`Result.load` rebuilds the dataclasses from the type hints.
A field declared with :func:`unsaved` holds in-memory data for the figures (runs, visits,
landscapes): it is left out of the file and is ``None`` after loading.
"""

from __future__ import annotations

import dataclasses
import json
import math
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

__all__ = ["ConfigurationResult", "Result", "strict_json", "unsaved"]

R = TypeVar("R", bound="Result")


def unsaved() -> Any:
    """A dataclass field for in-memory data that :meth:`Result.save` leaves out (``None`` after
    :meth:`Result.load`)."""
    return dataclasses.field(default=None, repr=False, compare=False, metadata={"saved": False})


def strict_json(x: Any) -> Any:
    """``x`` with NaN and infinities as ``None`` and tuples as lists, so that it is strict JSON."""
    if isinstance(x, dict):
        return {k: strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [strict_json(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def _saved_fields(cls_or_obj) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls_or_obj) if f.metadata.get("saved", True)]


def _to_json(x: Any) -> Any:
    if isinstance(x, Result):
        return {f.name: _to_json(getattr(x, f.name)) for f in _saved_fields(x)}
    if isinstance(x, dict):
        return {k: _to_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_to_json(v) for v in x]
    return x


def _from_json(hint: Any, value: Any) -> Any:
    """``value`` (parsed JSON) as the type ``hint``: result dataclasses rebuilt, tuples restored."""
    if value is None:
        return None
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return _from_json(inner[0], value) if len(inner) == 1 else value
    if isinstance(hint, type) and issubclass(hint, Result):
        return hint.from_json(value)
    expected = {list: list, tuple: list, dict: dict}.get(origin)
    if expected is not None and not isinstance(value, expected):
        raise TypeError(f"expected a JSON {expected.__name__} for {hint}, got {type(value).__name__}")
    if origin is list and args:
        return [_from_json(args[0], v) for v in value]
    if origin is tuple and args:
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_from_json(args[0], v) for v in value)
        return tuple(_from_json(a, v) for a, v in zip(args, value, strict=True))
    if origin is dict and len(args) == 2:
        return {k: _from_json(args[1], v) for k, v in value.items()}
    return value


class Result:
    """Base of the experiments' result dataclasses: :meth:`to_json`, :meth:`save`, :meth:`load`."""

    def to_json(self) -> dict[str, Any]:
        """The saved fields as strict JSON data (nested results as dicts)."""
        return strict_json(_to_json(self))

    def save(self, path: str | Path) -> Path:
        """Write :meth:`to_json` to ``path`` (indented JSON); returns the path."""
        path = Path(path)
        path.write_text(json.dumps(self.to_json(), indent=1, default=float))
        return path

    @classmethod
    def from_json(cls: type[R], data: dict[str, Any]) -> R:
        """The result ``data`` (from :meth:`to_json`) describes; unknown keys are an error."""
        if not isinstance(data, dict):
            raise TypeError(f"{cls.__name__}: expected a JSON object, got {type(data).__name__}")
        hints = typing.get_type_hints(cls)
        fields = {f.name for f in _saved_fields(cls)}
        unknown = sorted(set(data) - fields)
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown field(s) {', '.join(unknown)}")
        required = [f.name for f in _saved_fields(cls) if dataclasses.MISSING is f.default is f.default_factory]
        missing = sorted(set(required) - set(data))
        if missing:
            raise ValueError(f"{cls.__name__}: missing field(s) {', '.join(missing)}")
        return cls(**{k: _from_json(hints[k], v) for k, v in data.items()})

    @classmethod
    def load(cls: type[R], path: str | Path) -> R:
        """The result saved at ``path`` by :meth:`save`."""
        return cls.from_json(json.loads(Path(path).read_text()))


@dataclasses.dataclass
class ConfigurationResult(Result):
    """Base of the results of a study of one configuration of the paper's circuit; its fields
    come first in the saved file.

    Attributes:
        configuration: the configuration's name (a preset of
            :data:`~neurobody.architectures.paper.PRESETS`, or the caller's).
        config: its parameters (:meth:`~neurobody.architectures.PaperConfig.summary`).
        departures: its departures from the printed model
            (:meth:`~neurobody.architectures.PaperConfig.departures`).
    """

    configuration: str
    config: dict[str, Any]
    departures: dict[str, dict[str, Any]]
