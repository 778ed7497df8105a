"""Recorded runs: regular samples ``[B, T]``, uneven event logs, and saved state, on disk or in memory.

Layout of a run folder (format 3, :data:`~neurobody.versioning.FORMAT_VERSION`)::

    meta.json            what ran (versions, circuit hash, configuration) and every checkpoint
    records/             a memory-mapped TensorDict [B, T] (full precision, no pickle)
    events/NAME.f64      one row per event: batch index, time, values (raw float64)
    states.bin           one row per checkpoint: the state (and an external body's state)

Samples are written as they are taken, events appended and the state appended as a row at each
checkpoint, so memory stays bounded whatever the duration. A checkpoint is made crash-safe by the
order of its writes: the events are written past the rows already counted, the state row past the
rows of earlier checkpoints, the files are synced to the disk (``fsync``, unless turned off), and
only then is ``meta.json`` replaced atomically (written to a temporary file, synced, renamed). The
meta lists every checkpoint's *chunk*: the samples, event rows and state row written since the
one before, with a CRC-32 of each file's part of it (and a CRC-32 of the meta itself), so:

- whatever was written after the last checkpoint is ignored (a process killed at any moment,
  SIGKILL, an out-of-memory kill, Ctrl-C, leaves the folder at its last checkpoint; with fsync, a
  power cut too);
- a byte changed anywhere in a record, event or state file is found on load, which names the file
  and the chunk and loads the run at the last checkpoint before it (:class:`RunDamagedWarning`);
  :meth:`~neurobody.simulator.Simulator.resume` then rewrites what follows.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import warnings
import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torch import Tensor

from .versioning import FORMAT_VERSION, RunMismatchError, differences, package_version

__all__ = ["EventLog", "Run", "Recorder", "RunDamagedWarning", "RunFolderError"]

#: meta keys every run folder has
_REQUIRED = ("samples", "t", "steps", "complete", "events")
#: the meta key of the meta's own CRC-32
_META_CRC = "meta_crc32"
#: the file of the checkpoints' state rows
STATES = "states.bin"


class RunFolderError(ValueError):
    """A folder is not a run folder, or a file of one is truncated or corrupted; the message
    names the file and what is wrong with it."""


class RunDamagedWarning(UserWarning):
    """A run folder's file failed its checksum (or was cut short) in some checkpoint's chunk: the
    message names the file and the chunk; the run was loaded at the last checkpoint before it."""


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


def _sync(path: Path) -> None:
    """Push ``path``'s written bytes (those written through a memory map too) to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _meta_text(meta: dict) -> str:
    """``meta`` as JSON with a CRC-32 of its content, so that a changed byte is found on load."""
    body = {k: v for k, v in meta.items() if k != _META_CRC}
    crc = zlib.crc32(json.dumps(body, sort_keys=True).encode())
    return json.dumps(body | {_META_CRC: crc}, indent=1)


def write_meta(path: Path, meta: dict, sync: bool = False) -> None:
    """Replace the run folder ``path``'s meta by ``meta`` in one step (a reader sees the old
    file or the new one), with its CRC-32; ``sync``: on the disk before the rename, and the
    rename too."""
    _write_atomic(path / "meta.json", _meta_text(meta), sync)


def _write_atomic(path: Path, text: str, sync: bool = False) -> None:
    """Replace ``path`` by ``text`` in one step: a reader sees the old file or the new one."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        f.write(text)
        if sync:
            f.flush()
            os.fsync(f.fileno())
    os.replace(tmp, path)
    if sync:
        _sync(path.parent)  # the rename itself lives in the folder's entry


def _write_at(path: Path, offset: int, data: bytes) -> None:
    """Write ``data`` at ``offset`` and cut the file there (bytes past the last checkpoint, from
    a write that failed or was killed, are overwritten)."""
    with open(path, "r+b") as f:
        f.seek(offset)
        f.write(data)
        f.truncate()


def read_meta(path: Path) -> dict:
    """The meta of the run folder ``path``, checked for the keys every run has (and for its
    CRC-32, where it has one)."""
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
    crc = meta.pop(_META_CRC, None)
    if crc is not None and zlib.crc32(json.dumps(meta, sort_keys=True).encode()) != crc:
        raise RunFolderError(f"{file} is corrupted: its content fails its CRC-32")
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


def _record_file(key: str | tuple[str, ...]) -> str:
    """The file (relative to the run folder) that holds the records of ``key``."""
    return "records/" + "/".join((key,) if isinstance(key, str) else key) + ".memmap"


def _records_part(records: TensorDict, key, start: int, stop: int) -> bytes:
    return records[key][:, start:stop].contiguous().numpy().tobytes()


def _state_row(state: TensorDict, body: np.ndarray | None) -> tuple[bytes, list[dict]]:
    """A state (and an external body's state ``[B, S]``) as one row of bytes, and its layout."""
    parts, layout = [], []
    for key in sorted(state.keys(include_nested=True, leaves_only=True), key=str):
        v = state[key].detach().cpu().contiguous()
        layout.append(
            {"key": list((key,) if isinstance(key, str) else key), "dtype": str(v.dtype), "shape": list(v.shape)}
        )
        parts.append(v.numpy().tobytes())
    if body is not None:
        body = np.ascontiguousarray(body, dtype=np.float64)
        layout.append({"key": None, "dtype": "torch.float64", "shape": list(body.shape)})
        parts.append(body.tobytes())
    return b"".join(parts), layout


def _row_state(row: bytes, layout: list[dict]) -> tuple[TensorDict, Tensor | None]:
    """The state and body state of a row written by :func:`_state_row`."""
    leaves, body, offset = {}, None, 0
    for entry in layout:
        dtype = getattr(torch, entry["dtype"].removeprefix("torch."))
        size = math.prod(entry["shape"]) * torch.empty((), dtype=dtype).element_size()
        value = torch.frombuffer(bytearray(row[offset : offset + size]), dtype=dtype).reshape(entry["shape"])
        offset += size
        if entry["key"] is None:
            body = value
        else:
            leaves[tuple(entry["key"])] = value
    batch = next(iter(leaves.values())).shape[0]
    state = TensorDict({}, batch_size=[batch])
    for key, value in leaves.items():
        state[key] = value
    return state, body


def _read_events_legacy(path: Path, meta: dict) -> dict[str, EventLog]:
    """The events of a format 1 or 2 folder (counted and checksummed as a whole, if at all)."""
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


def _first_damage(path: Path, meta: dict, records: TensorDict, files: dict[str, bytes]) -> tuple[int, str | None]:
    """The last checkpoint whose chunks, and every one before, pass their CRC-32s (``files``:
    :func:`_read_parts`), and what is wrong with the first one that does not (``None``: nothing)."""
    rows = dict.fromkeys(meta["events"], 0)
    samples = 0
    for k, chunk in enumerate(meta["chunks"]):
        where = f"the chunk of checkpoint {k} (t={chunk['t']:g}, step {chunk['steps']})"
        parts = {STATES: (k * meta["state_row_bytes"], (k + 1) * meta["state_row_bytes"])}
        for name, width in meta["events"].items():
            row = (2 + width) * 8
            parts[f"events/{name}.f64"] = (rows[name] * row, chunk["event_rows"][name] * row)
        for file, crc in chunk["crc"].items():
            if file.startswith("records/"):
                key = tuple(file.removeprefix("records/").removesuffix(".memmap").split("/"))
                data = _records_part(records, key if len(key) > 1 else key[0], samples, chunk["samples"])
            else:
                start, stop = parts[file]
                if len(files[file]) < stop:
                    return (
                        k - 1,
                        f"{path / file} is truncated: {where} ends at byte {stop}, past its {len(files[file])}",
                    )
                data = files[file][start:stop]
            if zlib.crc32(data) != crc:
                return k - 1, f"{path / file} is corrupted: {where} fails its CRC-32"
        rows, samples = chunk["event_rows"], chunk["samples"]
    return len(meta["chunks"]) - 1, None


def _read_parts(path: Path, meta: dict) -> dict[str, bytes]:
    """The bytes of a run folder's event files and state rows."""
    files = {}
    for name in meta["events"]:
        file = path / "events" / f"{name}.f64"
        if not file.is_file():
            raise RunFolderError(f"{file} is missing")
        files[f"events/{name}.f64"] = file.read_bytes()
    if not (path / STATES).is_file():
        raise RunFolderError(f"{path / STATES} is missing")
    files[STATES] = (path / STATES).read_bytes()
    return files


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
        body_state: a co-simulated run's external body at ``t`` (``[B, S]``, what the body's
            ``get_state`` gave), or ``None``.
    """

    records: TensorDict
    events: dict[str, EventLog]
    state: TensorDict
    t: float
    steps: int
    complete: bool = True
    path: Path | None = None
    meta: dict = field(default_factory=dict)
    body_state: Tensor | None = None

    @classmethod
    def load(cls, path: str | Path, allow_mismatch: bool = False) -> Run:
        """Load a run folder written by a simulator (complete or not) at its last checkpoint.

        Every chunk's CRC-32s are checked: where a file fails one (or is cut short), a
        :class:`RunDamagedWarning` names the file and the chunk and the run is loaded at the
        last checkpoint before it (incomplete, so that ``Simulator.resume`` goes on from there;
        ``meta["damaged"]`` holds the message).

        Raises:
            RunFolderError: ``path`` is not a run folder, a file is missing, the records or
                meta.json are truncated or corrupted, or the first checkpoint's chunk is damaged.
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
        if "chunks" not in meta:
            return cls._load_legacy(path, meta, records)
        files = _read_parts(path, meta)
        good, damage = _first_damage(path, meta, records, files)
        if good < 0:
            raise RunFolderError(f"{damage}; no checkpoint before it is kept")
        if damage is not None:
            chunk = meta["chunks"][good]
            warnings.warn(
                f"{damage}; loaded at checkpoint {good} (t={chunk['t']:g}, step {chunk['steps']}), the last good one"
                " (Simulator.resume goes on from there)",
                RunDamagedWarning,
                stacklevel=2,
            )
            meta = meta | {k: chunk[k] for k in ("samples", "t", "steps", "event_rows")}
            meta |= {"complete": False, "checkpoint": good, "chunks": meta["chunks"][: good + 1], "damaged": damage}
        events = {}
        for name, width in meta["events"].items():
            data = files[f"events/{name}.f64"][: meta["event_rows"][name] * (2 + width) * 8]
            events[name] = EventLog.from_rows(np.frombuffer(data, dtype=np.float64).copy(), width)
        size = meta["state_row_bytes"]
        state, body = _row_state(files[STATES][good * size : (good + 1) * size], meta["state_layout"])
        records = records[:, : meta["samples"]]
        return cls(records, events, state, meta["t"], meta["steps"], meta["complete"], path, meta, body)

    @classmethod
    def _load_legacy(cls, path: Path, meta: dict, records: TensorDict) -> Run:
        """A format 1 or 2 folder: the state in a memory-mapped folder, events checked as a whole."""
        events = _read_events_legacy(path, meta)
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
        body = None if self.body_state is None else self.body_state[start:stop]
        return replace(
            self, records=self.records[start:stop], events=events, state=self.state[start:stop], body_state=body
        )


class Recorder:
    """Writes samples, events and state as a run goes, to ``path`` or to memory.

    On disk the folder becomes a loadable run at the first :meth:`flush` (the simulator makes one
    right after sample 0); :meth:`reopen` continues an incomplete one. ``fsync``: each checkpoint
    syncs its files to the disk before the meta that counts them (a power cut then loses at most
    what followed the last checkpoint; off, it may lose more, for a scratch run's speed)."""

    def __init__(
        self,
        path: str | Path | None,
        batch: int,
        n_samples: int,
        shapes: dict[tuple[str, str], tuple[int, ...]],
        event_widths: dict[str, int],
        dtype: torch.dtype,
        meta: dict,
        fsync: bool = True,
    ) -> None:
        self.path = Path(path) if path is not None else None
        self.samples = 0
        self.fsync = bool(fsync)
        self.meta = dict(meta, format=FORMAT_VERSION, neurobody=package_version(), events=dict(event_widths))
        self._event_rows: dict[str, list[np.ndarray]] = {name: [] for name in event_widths}
        self._rows = dict.fromkeys(event_widths, 0)
        self._chunks: list[dict] = []
        # in memory, zeros to fill; on disk, expanded zeros whose shapes and dtypes memmap_like reads
        zeros = torch.zeros if self.path is None else lambda shape, dtype: torch.zeros((), dtype=dtype).expand(shape)
        template = TensorDict(
            {key: zeros((batch, n_samples, *shape), dtype=dtype) for key, shape in shapes.items()}
            | {"time": zeros((batch, n_samples), dtype=torch.float64)},
            batch_size=[batch, n_samples],
        )
        if self.path is None:
            self.records = template
            return
        if self.path.exists() and any(self.path.iterdir()):
            raise FileExistsError(
                f"run folder {self.path} is not empty; choose a new one (or continue a run there with Simulator.resume)"
            )
        try:
            (self.path / "events").mkdir(parents=True, exist_ok=True)
            for name in event_widths:
                (self.path / "events" / f"{name}.f64").touch()
            (self.path / STATES).touch()
            self.records = template.memmap_like(prefix=str(self.path / "records"), existsok=True)
        except OSError as err:
            raise OSError(err.errno, f"cannot create the run folder {self.path}: {err.strerror}") from err
        self.meta["records_bytes"] = _file_sizes(self.path / "records")

    @classmethod
    def reopen(cls, path: str | Path, checkpoint: int | None = None, fsync: bool | None = None) -> Recorder:
        """The recorder of an incomplete run folder at its checkpoint ``checkpoint`` (``None``:
        the last), to go on writing it: what was written after that checkpoint is dropped.
        ``fsync``: ``None`` keeps the run's own setting."""
        self = cls.__new__(cls)
        self.path = Path(path)
        self.meta = read_meta(self.path)
        if self.meta.get("format", 1) != FORMAT_VERSION:
            raise RunMismatchError(
                f"{path} has run format {self.meta.get('format', 1)}; only format {FORMAT_VERSION} resumes"
            )
        self.records = _load_memmap(self.path / "records", self.meta["records_bytes"])
        chunks = self.meta["chunks"]
        self._chunks = list(chunks if checkpoint is None else chunks[: checkpoint + 1])
        last = self._chunks[-1]
        self.samples = last["samples"]
        self.fsync = self.meta.get("fsync", True) if fsync is None else bool(fsync)
        self._event_rows = {name: [] for name in self.meta["events"]}
        self._rows = dict(last["event_rows"])
        for name, width in self.meta["events"].items():
            os.truncate(self.path / "events" / f"{name}.f64", self._rows[name] * (2 + width) * 8)
        os.truncate(self.path / STATES, len(self._chunks) * self.meta["state_row_bytes"])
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
        """Append event rows (kept in memory until the next :meth:`flush` when on disk); the log
        is data, so a run under autograd logs its events' values without their gradients."""
        rows = torch.cat([batch[:, None].double(), time[:, None].double(), values.double()], dim=1)
        rows = rows.detach().cpu().numpy()
        self._event_rows.setdefault(name, []).append(rows)

    def flush(
        self, state: TensorDict, t: float, steps: int, complete: bool, body_state: np.ndarray | None = None
    ) -> None:
        """Save a checkpoint: the events so far, the state (and ``body_state``, an external
        body's), and how far the run got.

        Raises:
            OSError: a write failed (e.g. the disk is full); the message names the folder, which
                keeps its previous checkpoint.
        """
        if self.path is None:
            return
        try:
            self._save(state, t, steps, complete, body_state)
        except OSError as err:
            kept = f"t={self.meta['t']:g}, step {self.meta['steps']}" if "t" in self.meta else "none"
            raise OSError(
                err.errno,
                f"saving the run in {self.path} failed ({err.strerror}); its last checkpoint ({kept}) is kept",
            ) from err

    def _save(self, state: TensorDict, t: float, steps: int, complete: bool, body_state: np.ndarray | None) -> None:
        # nothing changes in self before the meta is written: a failed write leaves the
        # recorder at its last checkpoint, as the folder
        crc, rows = {}, dict(self._rows)
        for name, width in self.meta["events"].items():
            chunks = self._event_rows.get(name, [])
            data = np.concatenate(chunks).astype(np.float64, copy=False).tobytes() if chunks else b""
            if data:
                _write_at(self.path / "events" / f"{name}.f64", rows[name] * (2 + width) * 8, data)
                rows[name] += sum(len(c) for c in chunks)
            crc[f"events/{name}.f64"] = zlib.crc32(data)
        start = self._chunks[-1]["samples"] if self._chunks else 0
        keys = list(self.records.keys(include_nested=True, leaves_only=True))
        for key in keys:
            crc[_record_file(key)] = zlib.crc32(_records_part(self.records, key, start, self.samples))
        layout_so_far = self.meta.get("state_layout")
        if body_state is None and layout_so_far and layout_so_far[-1]["key"] is None:
            # a run stopped with its body ahead of the neural state: the row keeps its size, the
            # body's part NaN, which resuming refuses
            body_state = np.full(layout_so_far[-1]["shape"], np.nan)
        row, layout = _state_row(state, body_state)
        if "state_layout" not in self.meta:
            self.meta |= {"state_layout": layout, "state_row_bytes": len(row)}
        elif layout != self.meta["state_layout"]:
            raise ValueError(f"the state's layout changed within the run: {layout} after {self.meta['state_layout']}")
        _write_at(self.path / STATES, len(self._chunks) * len(row), row)
        crc[STATES] = zlib.crc32(row)
        if self.fsync:
            for file in [_record_file(k) for k in keys] + [f"events/{n}.f64" for n in self.meta["events"]]:
                _sync(self.path / file)
            _sync(self.path / STATES)
        chunk = {"samples": self.samples, "t": t, "steps": steps, "event_rows": rows, "crc": crc}
        meta = dict(
            self.meta,
            samples=self.samples,
            t=t,
            steps=steps,
            complete=complete,
            checkpoint=len(self._chunks),
            event_rows=dict(rows),
            chunks=[*self._chunks, chunk],
            fsync=self.fsync,
        )
        write_meta(self.path, meta, sync=self.fsync)
        self.meta, self._rows = meta, rows
        self._chunks.append(chunk)
        for chunks in self._event_rows.values():
            chunks.clear()
        # mapped anew, so that the pages written so far leave the process: its resident memory
        # stays flat however long the run (they stay in the page cache, for the kernel to evict)
        self.records = TensorDict.load_memmap(self.path / "records")

    def result(
        self, state: TensorDict, t: float, steps: int, complete: bool, body_state: np.ndarray | None = None
    ) -> Run:
        """The :class:`Run` of what was recorded."""
        if self.path is not None:
            self.flush(state, t, steps, complete, body_state)
            return Run.load(self.path)
        events = {
            name: EventLog.from_rows(np.concatenate(chunks) if chunks else np.zeros((0, 2 + w)), w)
            for name, chunks in self._event_rows.items()
            for w in (self.meta["events"][name],)
        }
        meta = dict(self.meta, samples=self.samples, t=t, steps=steps, complete=complete)
        body = None if body_state is None else torch.from_numpy(np.array(body_state, dtype=np.float64))
        return Run(self.records[:, : self.samples], events, state, t, steps, complete, None, meta, body)


def n_samples(steps: int, every: int) -> int:
    """Samples taken over ``steps`` steps when sampling every ``every`` steps, the start included."""
    return steps // every + 1 if steps >= 0 else 0


def largest_divisor_at_most(n: int, cap: int) -> int:
    """The largest divisor of ``n`` that is at most ``cap`` (the chunk that keeps samples aligned)."""
    for d in range(min(n, cap), 0, -1):
        if n % d == 0:
            return d
    return 1
