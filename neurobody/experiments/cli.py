"""The recipes' one command-line layer: options built from the settings dataclasses, a
``--config`` file that loads the same settings, and the stepping options the mass-spring recipes
share (the recipes import this, never each other).

A settings dataclass is the single source of a study's options (:func:`add_settings_arguments`):
each field becomes ``--field-name`` with the field's type and default, and its help is the
field's entry under ``Attributes:`` in the class docstring. :func:`settings_from` builds the
settings back from the parsed options. :func:`parse` and :func:`parse_study` add ``--config
FILE``: a JSON file of settings by field name (``{"seeds": 4, "duration": 300}``), a run's
``summary.json`` (its ``settings``) or a study's ``arguments.json`` (the command line it was
started with), so that a run can be repeated; options given on the command line override the file.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import re
import sys
import types
import typing
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch

from ..architectures import PaperConfig
from ..architectures.paper import PRESETS, with_settings
from ..stepping import MODES, Mode
from .exploration.settings import DEFAULT_PRESET
from .parallel import BACKENDS, Workers
from .runs import LOOP_CHUNK, UNROLLED_CHUNK, Stepping, new_out_folder, parse_resumable

__all__ = [
    "VIDEO_SIZE",
    "add_config_argument",
    "add_preset_arguments",
    "add_settings_arguments",
    "add_stepping_arguments",
    "add_worker_arguments",
    "checked_settings",
    "config_defaults",
    "field_help",
    "parse",
    "parse_study",
    "preset_config",
    "recipe_parser",
    "settings_from",
    "start_study",
    "stepping_of",
    "video_size",
    "workers_of",
]

Parser = argparse.ArgumentParser | argparse._ArgumentGroup


def add_stepping_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup, threads: int = 1) -> None:
    """``--stepping``, ``--chunk``, ``--threads`` (default ``threads``), ``--no-progress`` (every
    mass-spring recipe's)."""
    p.add_argument(
        "--stepping",
        choices=[mode.value for mode in MODES],
        default=Mode.FUSED.value,
        help="how the circuit is stepped (neurobody.stepping): fused into one C++ loop (the default, seconds to"
        " compile), eager (no compile wait, slower), loop, unrolled or compiled (torch.compile)",
    )
    p.add_argument(
        "--chunk",
        type=int,
        help=f"steps per call (default {LOOP_CHUNK}; {UNROLLED_CHUNK} with --stepping unrolled, whose compiled"
        " graph grows with it)",
    )
    p.add_argument(
        "--threads",
        type=int,
        default=threads,
        help=f"torch threads, and the fused step's threads over systems (default {threads}; more than the"
        " idle cores oversubscribe a busy machine)",
    )
    p.add_argument("--no-progress", action="store_true")


def stepping_of(args: argparse.Namespace) -> Stepping:
    """The :class:`Stepping` of :func:`add_stepping_arguments`' options."""
    return Stepping(mode=args.stepping, chunk=args.chunk, progress=not args.no_progress)


def field_help(cls: type) -> dict[str, str]:
    """The entries under ``Attributes:`` in ``cls``'s docstring, by field name (an entry may name
    several fields, ``a, b: ...``; its continuation lines are joined)."""
    lines = (cls.__doc__ or "").splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip() == "Attributes:"]
    if not starts:
        return {}
    entries: list[tuple[list[str], list[str]]] = []
    indent = None
    for line in lines[starts[0] + 1 :]:
        if not line.strip():
            if entries:
                break
            continue
        depth = len(line) - len(line.lstrip())
        indent = depth if indent is None else indent
        if depth < indent:
            break
        match = re.match(r"\s*([\w, ]+):\s*(.*)", line) if depth == indent else None
        if match:
            entries.append(([n.strip() for n in match.group(1).split(",")], [match.group(2)]))
        elif entries:
            entries[-1][1].append(line.strip())
    return {name: " ".join(text) for names, text in entries for name in names}


def video_size(text: str) -> tuple[int, int]:
    """A frame size ``WxH`` (e.g. ``512x384``) as ``(width, height)``."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be WxH, got {text!r}") from None
    return width, height


#: the options of a ``video_size`` field: ``--video-size WxH``
VIDEO_SIZE = {"type": video_size, "metavar": "WxH", "nargs": None}


def _items(kind: Callable[[str], Any]) -> Callable[[str], tuple]:
    """A parser of comma-separated values of ``kind`` (a ``tuple[kind, ...]`` field's option)."""

    def parse_items(text: str) -> tuple:
        return tuple(kind(v.strip()) for v in text.split(",") if v.strip())

    parse_items.__name__ = f"comma-separated {kind.__name__}"
    return parse_items


def _option(annotation: Any, default: Any) -> dict[str, Any]:
    """The ``add_argument`` keywords of a field of type ``annotation`` and default ``default``."""
    if annotation is bool:
        return {"action": "store_false" if default else "store_true"}
    args = typing.get_args(annotation)
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        (annotation,) = [a for a in args if a is not type(None)]  # X | None: None is the default's
        args = typing.get_args(annotation)
    if typing.get_origin(annotation) is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return {"type": _items(args[0]), "metavar": "V1,V2,..."}
        return {"type": args[0], "nargs": len(args)}
    return {"type": annotation}


def add_settings_arguments(
    p: Parser,
    cls: type,
    *,
    only: Iterable[str] | None = None,
    skip: Iterable[str] = (),
    defaults: Mapping[str, Any] | None = None,
    prefix: str = "",
    options: Mapping[str, Mapping[str, Any]] | None = None,
) -> None:
    """An option per field of the settings dataclass ``cls`` (those in ``only``, if given, less
    ``skip``): ``--field-name`` (``--prefix-field-name`` with ``prefix``; its destination
    ``prefix_field_name``) with the field's type, its default (or ``defaults[name]``) and as help
    its ``Attributes:`` entry. A bool field is a flag: ``--name`` where it defaults to false,
    ``--no-name`` where it defaults to true; ``X | None`` takes an X; ``tuple[X, ...]``
    comma-separated values, ``tuple[X, X]`` two values. ``options[name]`` overrides any
    ``add_argument`` keyword, ``flag`` the option's name."""
    helps, hints = field_help(cls), typing.get_type_hints(cls)
    defaults, options = dict(defaults or {}), dict(options or {})
    chosen = None if only is None else set(only)
    for f in dataclasses.fields(cls):
        if (chosen is not None and f.name not in chosen) or f.name in skip:
            continue
        default = defaults.get(f.name, f.default)
        dest = f"{prefix}_{f.name}" if prefix else f.name
        kwargs = _option(hints[f.name], default) | {"dest": dest, "default": default}
        text = helps.get(f.name, "")
        if default not in (None, ()) and "action" not in kwargs:
            text += f" (default {','.join(map(str, default)) if isinstance(default, tuple) else default})"
        kwargs["help"] = text.replace("%", "%%")  # argparse formats the help with %
        kwargs |= options.get(f.name, {})
        flag = kwargs.pop("flag", None)
        if flag is None:
            name = dest.replace("_", "-")
            flag = f"--no-{name}" if kwargs.get("action") == "store_false" else f"--{name}"
        p.add_argument(flag, **kwargs)


def settings_from(args: argparse.Namespace, cls: type, *, prefix: str = "", **given: Any) -> Any:
    """The ``cls`` settings of the options :func:`add_settings_arguments` added (fields without an
    option keep their defaults; ``given`` fields are set as given). A list (from a ``--config``
    file) is taken as a tuple. Raises what ``cls`` raises for bad values (``ValueError``)."""
    values = {}
    for f in dataclasses.fields(cls):
        dest = f"{prefix}_{f.name}" if prefix else f.name
        if f.name not in given and hasattr(args, dest):
            value = getattr(args, dest)
            values[f.name] = tuple(value) if isinstance(value, list) else value
    return cls(**values, **given)


def checked_settings(p: argparse.ArgumentParser, args: argparse.Namespace, cls: type, **given: Any) -> Any:
    """:func:`settings_from`, a bad value refused through ``p.error`` (``SystemExit``, the
    settings' message)."""
    try:
        return settings_from(args, cls, **given)
    except ValueError as err:
        p.error(str(err))


def start_study(p: argparse.ArgumentParser, argv: Sequence[str] | None, cls: type) -> tuple[argparse.Namespace, Any]:
    """A recipe's start: ``argv`` parsed (:func:`parse`), its settings ``cls`` from the options
    (:func:`checked_settings`), torch's threads set to ``--threads`` (:func:`add_stepping_arguments`)
    and ``--out`` made, new (:func:`~neurobody.experiments.runs.new_out_folder`). Returns the
    options and the settings."""
    args = parse(p, argv)
    settings = checked_settings(p, args, cls)
    torch.set_num_threads(args.threads)
    new_out_folder(args.out)
    return args, settings


def recipe_parser(doc: str, out: str | Path | None = None, epilog: str | None = None) -> argparse.ArgumentParser:
    """A recipe's parser, its docstring as description and ``epilog`` (what the recipes of one
    study share) after the options; with ``out``, ``--out`` (default ``out``)."""
    p = argparse.ArgumentParser(description=doc, epilog=epilog, formatter_class=argparse.RawDescriptionHelpFormatter)
    if out is not None:
        p.add_argument("--out", type=Path, default=Path(out), help="output folder (new)")
    return p


def add_config_argument(p: argparse.ArgumentParser) -> None:
    """``--config FILE``: the options' values from a JSON file (:func:`config_defaults`)."""
    p.add_argument(
        "--config",
        type=Path,
        metavar="FILE",
        help="take the options from a JSON file: settings by field name, a run's summary.json (its settings) or a"
        " study's arguments.json (its command line); the options given here override it",
    )


def config_defaults(p: argparse.ArgumentParser, path: Path) -> dict[str, Any]:
    """The option values ``--config path`` gives ``p``: a JSON object's keys by option
    destination (a run's summary: its ``settings`` object, whose other fields are its results),
    or a JSON list, a saved command line, parsed by ``p``. A settings file's key that names no
    option is refused (``SystemExit`` through ``p.error``)."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        p.error(f"--config {path}: {err}")
    if isinstance(data, list):
        return {k: v for k, v in vars(p.parse_args([str(a) for a in data])).items() if k != "config"}
    if not isinstance(data, dict):
        p.error(f"--config {path}: a JSON object of settings or a list of options, got {type(data).__name__}")
    summary = isinstance(data.get("settings"), dict)
    values = data["settings"] if summary else data
    # argparse keeps its options' destinations in its (private) action list only
    dests = {a.dest for a in p._actions}
    unknown = sorted(set(values) - dests)
    if unknown and not summary:
        p.error(f"--config {path}: {', '.join(unknown)} name no option of this command")
    return {k: v for k, v in values.items() if k in dests}


def log_to_console() -> None:
    """Show the library's messages (the ``neurobody`` logger, INFO and above) on standard output,
    as a recipe's output; calling it again replaces the handler (standard output may have
    changed)."""
    logger = logging.getLogger("neurobody")
    for handler in [h for h in logger.handlers if getattr(h, "neurobody_console", False)]:
        logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(message)s"))
    handler.neurobody_console = True
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)


def parse(p: argparse.ArgumentParser, argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse ``argv`` with ``p`` and ``--config`` (:func:`add_config_argument`): the file's values
    under the options given; the library's messages go to standard output (:func:`log_to_console`)."""
    log_to_console()
    add_config_argument(p)
    args = p.parse_args(argv)
    if args.config is None:
        return args
    p.set_defaults(**config_defaults(p, args.config))
    return p.parse_args(argv)


def parse_study(p: argparse.ArgumentParser, argv: Sequence[str] | None) -> tuple[argparse.Namespace, bool]:
    """:func:`~neurobody.experiments.runs.parse_resumable` (``--resume RUN``) with ``--config``:
    a study started with ``--config FILE`` keeps it in its command line, so it resumes with FILE's
    values. Returns the options and whether they resume; the library's messages go to standard
    output (:func:`log_to_console`)."""
    log_to_console()
    add_config_argument(p)
    args, resume = parse_resumable(p, argv)
    if args.config is None:
        return args, resume
    p.set_defaults(**config_defaults(p, args.config))
    again = p.parse_args(args.argv)
    again.argv = args.argv
    return again, resume


def add_preset_arguments(p: Parser, help: str | None = None) -> None:
    """``--preset`` (a name of :data:`~neurobody.architectures.paper.PRESETS`, default
    :data:`~neurobody.experiments.exploration.DEFAULT_PRESET`), ``--printed`` and ``--set
    FIELD=JSON`` (repeatable): the mass-spring recipes' configuration (:func:`preset_config`)."""
    p.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default=DEFAULT_PRESET,
        help=help or f"the configuration (PaperConfig presets; default {DEFAULT_PRESET})",
    )
    p.add_argument("--printed", action="store_true", help="the same as --preset printed (it does not work)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=JSON",
        help="set any PaperConfig field, e.g. --set g=0.1 --set 'centers=[[-1.4,-1.3],[-1.9,1.5],[1.5,-1.9],[1.8,1.8]]'"
        " (repeatable; applied after the preset and before the other readings)",
    )


def preset_config(args: argparse.Namespace) -> tuple[str, PaperConfig]:
    """The name and the configuration of :func:`add_preset_arguments`' options."""
    name = "printed" if args.printed else args.preset
    return name, with_settings(PRESETS[name](), args.set)


def add_worker_arguments(p: Parser) -> None:
    """``--workers``, ``--ray-address``, ``--ray-cpus``: where a study's batches run
    (:class:`~neurobody.experiments.parallel.Workers`, :func:`workers_of`)."""
    p.add_argument(
        "--workers",
        choices=BACKENDS,
        default="auto",
        help="auto: Ray tasks when Ray is installed (the ray extra), else one process (default auto)",
    )
    p.add_argument("--ray-address", help="a running Ray cluster's address (default: a local Ray on this machine)")
    p.add_argument("--ray-cpus", type=int, help="CPUs of the local Ray (default: all; each task takes one)")


def workers_of(args: argparse.Namespace) -> Workers:
    """The :class:`~neurobody.experiments.parallel.Workers` of :func:`add_worker_arguments`'
    options (and ``--threads``, each task's). Raises ``ValueError`` for bad ones."""
    return Workers(args.workers, args.ray_address, args.ray_cpus, args.threads)
