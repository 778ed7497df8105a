"""Where an experiment's batches run: as Ray tasks (a local Ray on this machine's cores, or a
cluster by address) when Ray is installed, else one after the other in this process.

Each task is one batch that writes its own run folder, so a resumed experiment skips the batches
whose runs are complete, and finishes those a killed task left incomplete
(:func:`~neurobody.experiments.runs.run_batch`), whichever ran them.
Ray is an optional extra (``pip install -e ".[ray]"``).

A local Ray (no address) listens on the loopback interface only, with no dashboard: Ray's
cluster and job endpoints run code for whoever reaches them (Ray before its token authentication
has none; with it, the token file is all that guards them), so a Ray reachable from the network
runs code for anyone on it. On Linux Ray binds its servers to the machine's network
address unless told it is alone (``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0``, whose name says where
that is its default): :func:`ray_session` tells it so for the processes it starts. A cluster is
opened deliberately, outside this module: ``ray start --head --node-ip-address=ADDRESS`` on the
head, ``ray start --address=ADDRESS:6379`` on the others, on a network you trust, then
``Workers(address="ADDRESS:6379")`` (a recipe's ``--ray-address``). A cluster on this machine's
loopback (an address ``127.0.0.1:PORT``) is joined the same loopback-only way.
"""

from __future__ import annotations

import importlib.util
import ipaddress
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import torch
from torch import Tensor

__all__ = [
    "BACKENDS",
    "Workers",
    "loopback_address",
    "loopback_only",
    "map_batches",
    "ray_available",
    "ray_session",
    "split_evaluate",
]

T = TypeVar("T")
#: ``"auto"``: Ray when installed, else this process; ``"ray"``: Ray (an error if missing);
#: ``"local"``: this process
BACKENDS = ("auto", "ray", "local")
ROOT = Path(__file__).resolve().parents[2]


def ray_available() -> bool:
    """Whether Ray can be imported."""
    return importlib.util.find_spec("ray") is not None


@dataclass(frozen=True)
class Workers:
    """Where batches run.

    Attributes:
        backend: one of :data:`BACKENDS`.
        address: a running Ray cluster's address (``ray.init(address=...)``); ``None`` starts a
            local Ray on this machine (unless one is already initialised in this process).
        num_cpus: the CPUs of a local Ray (default: all of this machine's); each task takes one.
        threads: torch threads in each task.
    """

    backend: str = "auto"
    address: str | None = None
    num_cpus: int | None = None
    threads: int = 1

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"Workers.backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.backend == "ray" and not ray_available():
            raise ValueError("Workers.backend 'ray' needs Ray: pip install -e '.[ray]'")
        if (self.num_cpus is not None and self.num_cpus < 1) or self.threads < 1:
            raise ValueError("Workers.num_cpus and threads must be >= 1")

    @property
    def uses_ray(self) -> bool:
        return self.backend == "ray" or (self.backend == "auto" and ray_available())

    def runtime_env(self) -> dict:
        """A local Ray's runtime environment: the workers import neurobody and bodies from this
        checkout, as the driver does, with ``threads`` OpenMP threads."""
        path = os.pathsep.join([str(ROOT)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])
        return {"env_vars": {"PYTHONPATH": path, "OMP_NUM_THREADS": str(self.threads)}}


#: Ray's switch between a Ray alone on this machine, on the loopback interface (``"0"``), and a
#: cluster node on the machine's network address (its default on Linux), read by each process
#: it starts and, when ``ray`` is imported, by this one
_RAY_CLUSTER_SWITCH = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"


def loopback_address(address: str | None) -> bool:
    """Whether a Ray at ``address`` (``None``: a local one started here) is on this machine's
    loopback interface, so that this process joins it there too."""
    if address is None:
        return True
    host = address.removeprefix("ray://").rsplit(":", 1)[0].strip("[]")
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@contextmanager
def loopback_only() -> Iterator[None]:
    """Inside the block, a Ray started or joined from this process stays on the loopback
    interface: its servers, workers and this driver bind 127.0.0.1 only (e.g. a cluster of
    several nodes on one machine, ``ray.cluster_utils.Cluster``, started inside it)."""
    import ray
    from ray._private import ray_constants

    if not hasattr(ray_constants, "ENABLE_RAY_CLUSTER"):
        # refuse rather than start a Ray that may listen on the network
        raise RuntimeError(
            f"Ray {ray.__version__} has no {_RAY_CLUSTER_SWITCH} switch, so a local Ray cannot be kept on the"
            " loopback interface: install the Ray of constraints.txt, or start a cluster yourself and pass its"
            " address (--ray-address)"
        )
    before_env, before = os.environ.get(_RAY_CLUSTER_SWITCH), ray_constants.ENABLE_RAY_CLUSTER
    os.environ[_RAY_CLUSTER_SWITCH] = "0"
    # read at import: set for this process too, where ray was imported before
    ray_constants.ENABLE_RAY_CLUSTER = False
    try:
        yield
    finally:
        ray_constants.ENABLE_RAY_CLUSTER = before
        if before_env is None:
            os.environ.pop(_RAY_CLUSTER_SWITCH)
        else:
            os.environ[_RAY_CLUSTER_SWITCH] = before_env


def _in_task(fn: Callable[..., T], threads: int, args: tuple) -> T:
    torch.set_num_threads(threads)
    return fn(*args)


@contextmanager
def ray_session(workers: Workers) -> Iterator[None]:
    """Ray initialised for ``workers`` inside the block (a local Ray on the loopback interface
    only, without a dashboard, or the cluster at ``workers.address``) and shut down after, unless
    one was running already or ``workers`` does not use Ray; :func:`map_batches` calls inside it
    share it."""
    if not workers.uses_ray:
        yield
        return
    import ray

    started = not ray.is_initialized()
    if started:
        where = loopback_only() if loopback_address(workers.address) else nullcontext()
        with where:
            if workers.address is None:
                ray.init(
                    num_cpus=workers.num_cpus,
                    include_dashboard=False,
                    runtime_env=workers.runtime_env(),
                    _node_ip_address="127.0.0.1",
                )
            else:
                ray.init(address=workers.address)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def map_batches(fn: Callable[..., T], calls: Sequence[tuple], workers: Workers = Workers()) -> list[T]:
    """``fn(*args)`` for each ``args`` in ``calls``, in order: as Ray tasks (one CPU each) when
    ``workers`` uses Ray, else in this process. ``fn`` and its arguments must pickle (a
    module-level function, plain data, or a closure of them). Inside a :func:`ray_session` the
    calls share its Ray; else a Ray started here is shut down after."""
    if not workers.uses_ray or not calls:
        return [fn(*args) for args in calls]
    import ray

    with ray_session(workers):
        task = ray.remote(num_cpus=1)(_in_task)
        return ray.get([task.remote(fn, workers.threads, tuple(args)) for args in calls])


def _evaluate_part(evaluate: Callable[[Tensor], Mapping[str, Tensor]], values: Tensor) -> dict[str, Tensor]:
    return dict(evaluate(values))


def split_evaluate(
    evaluate: Callable[[Tensor], Mapping[str, Tensor]], workers: Workers, parts: int | None = None
) -> Callable[[Tensor], dict[str, Tensor]]:
    """A batched evaluation of candidates (``evaluate(values [P, n]) -> {term: [P]}``, as
    :func:`neurobody.calibration.calibrate` takes) whose candidates are split into ``parts``
    batches (default: ``workers.num_cpus``, else 2), each a task of ``workers``, the terms joined
    in the candidates' order. The candidates of a batch are independent systems, so each gets the
    terms it would get in one batch."""
    if parts is not None and parts < 1:
        raise ValueError(f"parts must be >= 1, got {parts}")

    def run(values: Tensor) -> dict[str, Tensor]:
        n = min(len(values), parts or workers.num_cpus or 2)
        pieces = map_batches(_evaluate_part, [(evaluate, v) for v in values.tensor_split(n)], workers)
        return {k: torch.cat([piece[k] for piece in pieces]) for k in pieces[0]}

    return run
