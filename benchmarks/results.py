"""What every benchmark does with its results: with ``--json PATH`` they are also written to
``PATH`` as indented JSON, then returned (for the tests and for a caller of ``main``)."""

from __future__ import annotations

import json
from pathlib import Path


def save_results(results: dict, path: str | Path | None) -> dict:
    """``results`` written to ``path`` as JSON (indent 1) unless ``path`` is ``None``; returns them."""
    if path:
        Path(path).write_text(json.dumps(results, indent=1))
    return results
