"""The command-line layer (:mod:`neurobody.experiments.cli`): options derived from a settings
dataclass (type, default, help from its docstring), settings built back from them, and ``--config``
from a settings file, a run's summary or a study's saved command line, the command line overriding it."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import pytest

from neurobody.experiments import cli


@dataclass(frozen=True)
class Sizes:
    """Sizes of a toy study.

    Attributes:
        seeds: systems of each kind.
        duration: simulated seconds, a long entry
            that goes on (100%).
        mu, band: the fixed mu values and the band.
        video: render a video.
        extra: a flag off by default.
        scale: a scale (``None``: measured).
    """

    seeds: int = 2
    duration: float = 10.0
    mu: tuple[float, ...] = (0.0, 1.0)
    band: tuple[float, float] = (-1.0, 3.0)
    video: bool = True
    extra: bool = False
    scale: float | None = None

    def __post_init__(self) -> None:
        if self.seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {self.seeds}")


def _parser():
    p = cli.recipe_parser("a toy", "runs/toy")
    cli.add_settings_arguments(p, Sizes)
    return p


def test_field_help_reads_the_attributes_entries():
    helps = cli.field_help(Sizes)
    assert helps["duration"] == "simulated seconds, a long entry that goes on (100%)."
    assert helps["mu"] == helps["band"] == "the fixed mu values and the band."
    assert set(helps) == {"seeds", "duration", "mu", "band", "video", "extra", "scale"}


def test_options_follow_the_fields():
    p = _parser()
    assert cli.settings_from(cli.parse(p, []), Sizes) == Sizes()
    args = cli.parse(_parser(), ["--seeds", "4", "--mu", "0.5,0.9", "--band", "0", "2", "--no-video", "--extra"])
    assert cli.settings_from(args, Sizes) == Sizes(4, 10.0, (0.5, 0.9), (0.0, 2.0), False, True)
    assert cli.settings_from(cli.parse(_parser(), ["--scale", "2"]), Sizes, seeds=3) == Sizes(seeds=3, scale=2.0)
    assert "(100%)" in p.format_help() and "(default 10.0)" in p.format_help()
    p = _parser()
    with pytest.raises(SystemExit):
        cli.checked_settings(p, cli.parse(p, ["--seeds", "0"]), Sizes)


def test_config_files_give_the_settings_and_the_command_line_overrides_them(tmp_path):
    flat = tmp_path / "settings.json"
    flat.write_text(json.dumps({"seeds": 5, "mu": [0.2], "video": False}))
    assert cli.settings_from(cli.parse(_parser(), ["--config", str(flat)]), Sizes) == Sizes(5, mu=(0.2,), video=False)
    got = cli.settings_from(cli.parse(_parser(), ["--config", str(flat), "--seeds", "7"]), Sizes)
    assert got.seeds == 7 and got.mu == (0.2,)
    summary = tmp_path / "summary.json"
    summary.write_text(json.dumps({"result": 1.0, "settings": asdict(Sizes(3, 2.0))}))
    assert cli.settings_from(cli.parse(_parser(), ["--config", str(summary)]), Sizes) == Sizes(3, 2.0)
    saved = tmp_path / "arguments.json"
    saved.write_text(json.dumps(["--seeds", "6", "--extra"]))
    assert cli.settings_from(cli.parse(_parser(), ["--config", str(saved)]), Sizes) == Sizes(6, extra=True)
    typo = tmp_path / "typo.json"
    typo.write_text(json.dumps({"sedes": 5}))
    with pytest.raises(SystemExit):
        cli.parse(_parser(), ["--config", str(typo)])
