"""The documentation site builds with ``mkdocs build --strict`` (every page, every API reference
entry, no broken link or unknown docstring object); the dev extra installs the docs extra."""

from __future__ import annotations

import os
import subprocess
import sys

from tests.helpers import ROOT


def test_site_builds_strict(tmp_path):
    env = os.environ | {"NO_MKDOCS_2_WARNING": "1"}
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path / "site")],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    api = (tmp_path / "site" / "api" / "experiments" / "index.html").read_text()
    assert "exploration_study" in api and "ExplorationSettings" in api
    assert (tmp_path / "site" / "reproduction" / "index.html").exists()
