"""Shared by every test module.

``bodies`` is imported first, so that MuJoCo's headless OpenGL default (``MUJOCO_GL=egl``, set in
one place, ``bodies/__init__.py``) holds before any test module imports mujoco, dm_control or torchrl.

The suite runs on two pytest-xdist workers (``addopts`` in pyproject.toml). Each worker uses one
torch thread, and so do the processes its tests start (``OMP_NUM_THREADS``), so that two workers
on two cores do not oversubscribe them. The ``slow`` tests are handed out first, so that the
longest ones do not start last and leave one worker running alone at the end. The tests of one
``xdist_group`` (the Ray tests) run on one worker, one after another.
"""

import os

import pytest
import torch

import bodies  # noqa: F401

try:  # pytest >= 9.2: a test's id is structured (see pytest_collection_modifyitems)
    from _pytest.nodeid import NodeId
except ImportError:  # an older pytest reads the id pytest-xdist writes
    NodeId = None

WORKER = os.environ.get("PYTEST_XDIST_WORKER")
if WORKER:
    os.environ["OMP_NUM_THREADS"] = "1"
    torch.set_num_threads(1)


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The slow tests first (a stable sort: the files' order holds within each part), and under
    ``--dist loadgroup`` each test's ``xdist_group`` as the suffix of its id (``...::test@ray``),
    which is how the scheduler finds the groups. pytest-xdist 3.8 writes that suffix to
    ``item._nodeid``, which pytest 9.2 no longer reads, so its groups are silently ignored
    (pytest-xdist issue #1386; the Ray tests ran on both workers at once): it is written here
    where pytest 9.2 reads it, as the fix proposed upstream does (pull request #1388). An id that
    already ends in its group (a pytest-xdist that sets it) is kept."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
    if NodeId is None or not getattr(config.option, "loadgroup", False):
        return
    for item in items:
        groups = {m.args[0] if m.args else m.kwargs.get("name", "default") for m in item.iter_markers("xdist_group")}
        suffix = "@" + "_".join(sorted(map(str, groups)))
        if groups and not item.nodeid.endswith(suffix):
            item._id = NodeId.parse(item.nodeid + suffix)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """A recipe run in this process sets torch's threads (its ``--threads``): the worker's next
    test gets one again."""
    yield
    if WORKER and torch.get_num_threads() != 1:
        torch.set_num_threads(1)
