"""Recorded runs: regular samples ``[B, T]``, uneven event logs, and saved state, on disk or in memory.

Layout of a run folder (format 2, :data:`~neurobody.versioning.FORMAT_VERSION`)::

    meta.json            what ran (versions, circuit hash, configuration) and the last checkpoint
    records/             a memory-mapped TensorDict [B, T] (full precision, no pickle)
    events/NAME.f64      one row per event: batch index, time, values (raw float64)
    state-K/             the state of checkpoint K (a memory-mapped TensorDict [B])

Samples are written as they are taken and events appended per checkpoint, so memory stays bounded
whatever the duration. A checkpoint is made crash-safe by the order of its writes: the events are
written past the rows already counted, the state goes to a new folder ``state-K``, and only then
is ``meta.json`` replaced atomically (written to a temporary file, then renamed); the meta names
the state folder and counts the samples and event rows (with a CRC-32 of the rows and a SHA-256
of the state), so whatever was written after the last checkpoint is ignored. A process killed at
any moment (SIGKILL, an out-of-memory kill, Ctrl-C) leaves the folder at its last checkpoint;
nothing is synced to the disk itself, so a power cut may lose more.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torch import Tensor

from .versioning import FORMAT_VERSION, RunMismatchError, differences, package_version

__all__ = ["EventLog", "Run", "Recorder", "RunFolderError"]

#: meta keys every run folder has
_REQUIRED = ("samples", "t", "steps", "complete", "events")


class RunFolderError(ValueError):
    """A folder is not a run folder, or a file of one is truncated or corrupted; the message
    names the file and what is wrong with it."""


@dataclass
class EventLog:
    """Rows ``(batch, time, values)`` of one kind of event, in the order they happened."""

    batch: Tensor
    time: Tensor
    values: Tensor

    def __len__(self) -> int:
        return int(self.batch.shape[0])

    def of(self, index: int) -> EventLog:
        """The rows of batch element ``index``."""
        m = self.batch == index
        return EventLog(self.batch[m], self.time[m], self.values[m])

    @classmethod
    def from_rows(cls, rows: np.ndarray, width: int) -> EventLog:
        rows = rows.reshape(-1, 2 + width)
        t = torch.from_numpy(np.ascontiguousarray(rows))
        return cls(t[:, 0].long(), t[:, 1].clone(), t[:, 2:].clone())


def state_digest(state: TensorDict) -> str:
    """A SHA-256 of a state's keys, dtypes, shapes and values."""
    h = hashlib.sha256()
    for key in sorted(state.keys(include_nested=True, leaves_only=True), key=str):
        v = state[key]
        h.update(f"{key}:{v.dtype}:{tuple(v.shape)}".encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _file_sizes(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in sorted(folder.rglob("*")) if p.is_file()}


def _write_atomic(path: Path, text: str) -> None:
    """Replace ``path`` by ``text`` in one step: a reader sees the old file or the new one."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _write_at(path: Path, offset: int, data: bytes) -> None:
    """Write ``data`` at ``offset`` and cut the file there (bytes past the last checkpoint, from
    a write that failed or was killed, are overwritten)."""
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(data)
        f.truncate()


def read_meta(path: Path) -> dict:
    """The meta of the run folder ``path``, checked for the keys every run has."""
    file = path / "meta.json"
    if not path.is_dir():
        raise RunFolderError(f"{path} is not a run folder: {'not a folder' if path.exists() else 'no such folder'}")
    if not file.is_file():
        raise RunFolderError(f"{path} is not a run folder: it has no meta.json")
    try:
        meta = json.loads(file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise RunFolderError(f"{file} is corrupted (not JSON: {err})") from None
    missing = [k for k in _REQUIRED if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise RunFolderError(f"{file} is not a run's meta: it lacks {', '.join(missing)}")
    return meta


def check_versions(meta: dict, path: Path, allow_mismatch: bool) -> None:
    """Refuse a run of a later format, and (unless ``allow_mismatch``) one written by another
    version of neurobody or before runs were versioned."""
    fmt = meta.get("format", 1)
    if fmt > FORMAT_VERSION:
        raise RunMismatchError(f"{path} has run format {fmt}; this neurobody reads formats up to {FORMAT_VERSION}")
    found = differences(meta, {"format": FORMAT_VERSION, "neurobody": package_version()}, ("format", "neurobody"))
    if found and not allow_mismatch:
        raise RunMismatchError(
            f"{path} was written by another neurobody ({'; '.join(found)}); pass allow_mismatch=True to read it anyway"
        )


def _load_memmap(folder: Path, sizes: dict[str, int] | None) -> TensorDict:
    """Load a memory-mapped TensorDict after checking its files' sizes (a truncated file would
    otherwise be extended with zeros when mapped)."""
    if not folder.is_dir():
        raise RunFolderError(f"{folder} is missing")
    if sizes is not None:
        found = _file_sizes(folder)
        for name, size in sizes.items():
            if found.get(name) != size:
                got = "missing" if name not in found else f"{found[name]} bytes"
                raise RunFolderError(f"{folder / name} is truncated or corrupted: {got}, expected {size} bytes")
    try:
        return TensorDict.load_memmap(folder)
    except (OSError, ValueError, KeyError, RuntimeError, json.JSONDecodeError) as err:
        raise RunFolderError(f"{folder} cannot be read ({type(err).__name__}: {err})") from None


def _read_events(path: Path, meta: dict) -> dict[str, EventLog]:
    rows, crcs = meta.get("event_rows"), meta.get("event_crc", {})
    events = {}
    for name, width in meta["events"].items():
        file = path / "events" / f"{name}.f64"
        if not file.is_file():
            raise RunFolderError(f"{file} is missing")
        count = -1 if rows is None else rows[name] * (2 + width)
        data = np.fromfile(file, dtype=np.float64, count=count)
        if rows is not None and data.size < count:
            raise RunFolderError(f"{file} is truncated: {data.size // (2 + width)} rows, meta.json counts {rows[name]}")
        if name in crcs and zlib.crc32(data.tobytes()) != crcs[name]:
            raise RunFolderError(f"{file} is corrupted: its first {rows[name]} rows fail their CRC-32")
        events[name] = EventLog.from_rows(data, width)
    return events


@dataclass
class Run:
    """The result of :meth:`neurobody.simulator.Simulator.run`.

    Attributes:
        records: ``[B, T]`` TensorDict of the recorded keys, nested by block, with ``"time"``.
        events: event name (``"block.event"``) -> :class:`EventLog`.
        state: the state at ``t`` (a TensorDict ``[B]``), to resume from.
        t: the time reached.
        steps: the number of steps taken.
        complete: ``False`` when the run stopped early (an error or an interruption).
        path: the run folder, when the run was streamed to disk.
        meta: what ran (see :mod:`neurobody.versioning`) and how far it got.
    """

    records: TensorDict
    events: dict[str, EventLog]
    state: TensorDict
    t: float
    steps: int
    complete: bool = True
    path: Path | None = None
    meta: dict = field(default_factory=dict)

    @classmethod
    def load(cls, path: str | Path, allow_mismatch: bool = False) -> Run:
        """Load a run folder written by a simulator (complete or not) at its last checkpoint.

        Raises:
            RunFolderError: ``path`` is not a run folder, or a file is truncated or corrupted.
            RunMismatchError: the run was written by another version of neurobody, or in a
                format before versioned runs (``allow_mismatch=True`` reads it anyway), or in a
                later format.
        """
        path = Path(path)
        meta = read_meta(path)
        check_versions(meta, path, allow_mismatch)
        records = _load_memmap(path / "records", meta.get("records_bytes"))
        if records.batch_dims != 2 or records.batch_size[1] < meta["samples"]:
            raise RunFolderError(f"{path / 'records'} holds {tuple(records.batch_size)}, fewer than {meta['samples']}")
        events = _read_events(path, meta)
        state = _load_memmap(path / meta.get("state", "state"), meta.get("state_bytes")).clone()
        if "state_sha256" in meta and state_digest(state) != meta["state_sha256"]:
            raise RunFolderError(f"{path / meta['state']} is corrupted: its values fail their SHA-256")
        records = records[:, : meta["samples"]]
        return cls(records, events, state, meta["t"], meta["steps"], meta["complete"], path, meta)

    def select(self, start: int, stop: int) -> Run:
        """The batch elements ``start:stop`` as a run of their own: their records and state, and
        their events with the batch indices counted from ``start`` (so element ``start`` is 0).

        Used to analyse one part of a batch (e.g. one configuration of a sweep run as one batch)
        with tools written for a whole run."""
        batch = int(self.records.batch_size[0])
        if not 0 <= start < stop <= batch:
            raise ValueError(f"need 0 <= start < stop <= {batch}, got {start}:{stop}")
        events = {}
        for name, ev in self.events.items():
            m = (ev.batch >= start) & (ev.batch < stop)
            events[name] = EventLog(ev.batch[m] - start, ev.time[m], ev.values[m])
        return replace(self, records=self.records[start:stop], events=events, state=self.state[start:stop])


class Recorder:
    """Writes samples, events and state as a run goes, to ``path`` or to memory.

    On disk the folder becomes a loadable run at the first :meth:`flush` (the simulator makes one
    right after sample 0); :meth:`reopen` continues an incomplete one."""

    def __init__(
        self,
        path: str | Path | None,
        batch: int,
        n_samples: int,
        shapes: dict[tuple[str, str], tuple[int, ...]],
        event_widths: dict[str, int],
        dtype: torch.dtype,
        meta: dict,
    ) -> None:
        self.path = Path(path) if path is not None else None
        self.samples = 0
        self.meta = dict(meta, format=FORMAT_VERSION, neurobody=package_version(), events=dict(event_widths))
        self._event_rows: dict[str, list[np.ndarray]] = {name: [] for name in event_widths}
        self._rows = dict.fromkeys(event_widths, 0)
        self._crc = dict.fromkeys(event_widths, 0)
        self._checkpoint = 0
        template = TensorDict(
            {key: torch.zeros((), dtype=dtype).expand(batch, n_samples, *shape) for key, shape in shapes.items()},
            batch_size=[batch, n_samples],
        )
        template["time"] = torch.zeros((), dtype=torch.float64).expand(batch, n_samples)
        if self.path is None:
            self.records = template.apply(lambda x: x.clone())
            return
        if self.path.exists() and any(self.path.iterdir()):
            raise FileExistsError(
                f"run folder {self.path} is not empty; choose a new one (or continue a run there with Simulator.resume)"
            )
        try:
            (self.path / "events").mkdir(parents=True, exist_ok=True)
            for name in event_widths:
                (self.path / "events" / f"{name}.f64").touch()
            self.records = template.memmap_like(prefix=str(self.path / "records"), existsok=True)
        except OSError as err:
            raise OSError(err.errno, f"cannot create the run folder {self.path}: {err.strerror}") from err
        self.meta["records_bytes"] = _file_sizes(self.path / "records")

    @classmethod
    def reopen(cls, path: str | Path) -> Recorder:
        """The recorder of an incomplete run folder, at its last checkpoint, to go on writing it:
        what was written after that checkpoint is dropped."""
        self = cls.__new__(cls)
        self.path = Path(path)
        self.meta = read_meta(self.path)
        if self.meta.get("format", 1) != FORMAT_VERSION:
            raise RunMismatchError(
                f"{path} has run format {self.meta.get('format', 1)}; only format {FORMAT_VERSION} resumes"
            )
        self.records = _load_memmap(self.path / "records", self.meta["records_bytes"])
        self.samples = self.meta["samples"]
        self._event_rows = {name: [] for name in self.meta["events"]}
        self._rows = dict(self.meta["event_rows"])
        self._crc = dict(self.meta["event_crc"])
        self._checkpoint = self.meta["checkpoint"]
        for name, width in self.meta["events"].items():
            os.truncate(self.path / "events" / f"{name}.f64", self._rows[name] * (2 + width) * 8)
        self._remove_other_states()
        return self

    def sample(self, t: float, values: dict[tuple[str, str], Tensor]) -> None:
        """Write one sample (every recorded key at time ``t``)."""
        self.sample_many([t], {key: v.unsqueeze(0) for key, v in values.items()})

    def sample_many(self, times: Sequence[float], values: dict[tuple[str, str], Tensor]) -> None:
        """Write ``len(times)`` samples at once (each value ``[S, B, ...]``, sample first)."""
        i, m = self.samples, len(times)
        for key, v in values.items():
            self.records[key][:, i : i + m] = v.transpose(0, 1)
        self.records["time"][:, i : i + m] = torch.tensor(times, dtype=self.records["time"].dtype)
        self.samples += m

    def events(self, name: str, batch: Tensor, time: Tensor, values: Tensor) -> None:
        """Append event rows (kept in memory until the next :meth:`flush` when on disk)."""
        rows = torch.cat([batch[:, None].double(), time[:, None].double(), values.double()], dim=1).cpu().numpy()
        self._event_rows.setdefault(name, []).append(rows)

    def flush(self, state: TensorDict, t: float, steps: int, complete: bool) -> None:
        """Save a checkpoint: the events so far, the state, and how far the run got.

        Raises:
            OSError: a write failed (e.g. the disk is full); the message names the folder, which
                keeps its previous checkpoint.
        """
        if self.path is None:
            return
        try:
            self._save(state, t, steps, complete)
        except OSError as err:
            kept = f"t={self.meta['t']:g}, step {self.meta['steps']}" if "t" in self.meta else "none"
            raise OSError(
                err.errno,
                f"saving the run in {self.path} failed ({err.strerror}); its last checkpoint ({kept}) is kept",
            ) from err

    def _save(self, state: TensorDict, t: float, steps: int, complete: bool) -> None:
        for name, chunks in self._event_rows.items():
            if chunks:
                data = np.concatenate(chunks).astype(np.float64, copy=False).tobytes()
                offset = self._rows[name] * (2 + self.meta["events"][name]) * 8
                _write_at(self.path / "events" / f"{name}.f64", offset, data)
                self._rows[name] += sum(len(c) for c in chunks)
                self._crc[name] = zlib.crc32(data, self._crc[name])
                chunks.clear()
        folder = f"state-{self._checkpoint + 1}"
        if (self.path / folder).exists():
            shutil.rmtree(self.path / folder)
        state.memmap(prefix=str(self.path / folder))
        meta = dict(
            self.meta,
            samples=self.samples,
            t=t,
            steps=steps,
            complete=complete,
            checkpoint=self._checkpoint + 1,
            state=folder,
            state_bytes=_file_sizes(self.path / folder),
            state_sha256=state_digest(state),
            event_rows=dict(self._rows),
            event_crc=dict(self._crc),
        )
        _write_atomic(self.path / "meta.json", json.dumps(meta, indent=1))
        self.meta = meta
        self._checkpoint += 1
        self._remove_other_states()
        # mapped anew, so that the pages written so far leave the process: its resident memory
        # stays flat however long the run (they stay in the page cache, for the kernel to evict)
        self.records = TensorDict.load_memmap(self.path / "records")

    def _remove_other_states(self) -> None:
        """Remove state folders the meta does not name (older checkpoints, or one whose meta was
        never written)."""
        for p in self.path.glob("state*"):
            if p.name != self.meta.get("state"):
                shutil.rmtree(p) if p.is_dir() else p.unlink()

    def result(self, state: TensorDict, t: float, steps: int, complete: bool) -> Run:
        """The :class:`Run` of what was recorded."""
        if self.path is not None:
            self.flush(state, t, steps, complete)
            return Run.load(self.path)
        events = {
            name: EventLog.from_rows(np.concatenate(chunks) if chunks else np.zeros((0, 2 + w)), w)
            for name, chunks in self._event_rows.items()
            for w in (self.meta["events"][name],)
        }
        meta = dict(self.meta, samples=self.samples, t=t, steps=steps, complete=complete)
        return Run(self.records[:, : self.samples], events, state, t, steps, complete, None, meta)


def n_samples(steps: int, every: int) -> int:
    """Samples taken over ``steps`` steps when sampling every ``every`` steps, the start included."""
    return steps // every + 1 if steps >= 0 else 0


def largest_divisor_at_most(n: int, cap: int) -> int:
    """The largest divisor of ``n`` that is at most ``cap`` (the chunk that keeps samples aligned)."""
    for d in range(min(n, cap), 0, -1):
        if n % d == 0:
            return d
    return 1
