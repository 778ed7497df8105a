"""The tutorials run: every ```python block of docs/*.md (and README.md), in order, in one namespace.

Each file's blocks are executed top to bottom in a fresh namespace from a temporary working
directory (so whatever a tutorial writes lands there), with matplotlib's non-interactive backend.
A new tutorial in ``docs/`` is picked up automatically.
"""

from __future__ import annotations

import traceback
from pathlib import Path

import pytest

from tests.helpers import ROOT, python_blocks


def _documents() -> list[Path]:
    files = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    return [f for f in files if python_blocks(f.read_text(encoding="utf-8"))]


def test_block_extraction():
    text = "intro\n```python\na = 1\n```\n\n```bash\nls\n```\n```python\nb = a + 1\n\n```\n"
    blocks = python_blocks(text)
    assert [code for _, code in blocks] == ["a = 1\n", "b = a + 1\n\n"]
    assert [line for line, _ in blocks] == [3, 10]


@pytest.mark.slow
@pytest.mark.parametrize("path", _documents(), ids=lambda p: str(p.relative_to(ROOT)))
def test_document_runs(path: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    matplotlib = pytest.importorskip("matplotlib")
    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": f"docs_{path.stem}"}
    blocks = python_blocks(path.read_text(encoding="utf-8"))
    for index, (line, code) in enumerate(blocks):
        where = f"{path.relative_to(ROOT)}, python block {index} (line {line})"
        try:
            exec(compile(code, where, "exec"), namespace)
        except Exception as error:  # any failure, reported with its block
            pytest.fail(
                f"{where} failed: {type(error).__name__}: {error}\n\n{traceback.format_exc()}",
                pytrace=False,
            )
        finally:
            import matplotlib.pyplot as plt

            plt.close("all")
