"""What the core's run-folder tests share: the uninterrupted crash run (``tests/run_in_subprocess.py``)."""

import pytest

from neurobody.recording import Run
from tests import run_in_subprocess as child


@pytest.fixture(scope="module")
def whole(tmp_path_factory) -> Run:
    """The uninterrupted run, made in this process, that the interrupted ones must equal once resumed."""
    return child.crash_run(tmp_path_factory.mktemp("whole") / "run")
