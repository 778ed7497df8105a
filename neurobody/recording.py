"""Recorded runs: regular samples ``[B, T]``, uneven event logs, and saved state, on disk or in memory.

Layout of a run folder::

    meta.json            what ran (dt, integrator, keys, circuit), how far it got
    records/             a memory-mapped TensorDict [B, T] (full precision, no pickle)
    events/NAME.f64      one row per event: batch index, time, values (raw float64, appended)
    state/               the last saved state (a memory-mapped TensorDict [B])

Samples are written as they are taken and events appended per chunk, so memory stays bounded
whatever the duration, and a run that stops early keeps what it had recorded.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torch import Tensor

__all__ = ["EventLog", "Run", "Recorder"]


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
    def load(cls, path: str | Path) -> Run:
        """Load a run folder written by a simulator (complete or not)."""
        path = Path(path)
        meta = json.loads((path / "meta.json").read_text())
        records = TensorDict.load_memmap(path / "records")[:, : meta["samples"]]
        events = {
            name: EventLog.from_rows(np.fromfile(path / "events" / f"{name}.f64", dtype=np.float64), width)
            for name, width in meta["events"].items()
        }
        state = TensorDict.load_memmap(path / "state").clone()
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
    """Writes samples, events and state as a run goes, to ``path`` or to memory."""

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
        self.meta = dict(meta)
        template = TensorDict(
            {key: torch.zeros((), dtype=dtype).expand(batch, n_samples, *shape) for key, shape in shapes.items()},
            batch_size=[batch, n_samples],
        )
        template["time"] = torch.zeros((), dtype=torch.float64).expand(batch, n_samples)
        self._event_rows: dict[str, list[np.ndarray]] = {name: [] for name in event_widths}
        self._event_width = dict(event_widths)
        self.meta["events"] = self._event_width
        if self.path is None:
            self.records = template.apply(lambda x: x.clone())
        else:
            if self.path.exists() and any(self.path.iterdir()):
                raise FileExistsError(f"run folder {self.path} is not empty; choose a new one")
            (self.path / "events").mkdir(parents=True, exist_ok=True)
            for name in event_widths:
                (self.path / "events" / f"{name}.f64").touch()
            self.records = template.memmap_like(prefix=str(self.path / "records"), existsok=True)

    def sample(self, t: float, values: dict[tuple[str, str], Tensor]) -> None:
        """Write one sample (every recorded key at time ``t``)."""
        i = self.samples
        for key, v in values.items():
            self.records[key][:, i] = v
        self.records["time"][:, i] = t
        self.samples += 1

    def events(self, name: str, batch: Tensor, time: Tensor, values: Tensor) -> None:
        """Append event rows (kept in memory until the next :meth:`flush` when on disk)."""
        rows = torch.cat([batch[:, None].double(), time[:, None].double(), values.double()], dim=1).cpu().numpy()
        self._event_rows.setdefault(name, []).append(rows)

    def flush(self, state: TensorDict, t: float, steps: int, complete: bool) -> None:
        """Save the state and the events so far, and mark how far the run got."""
        if self.path is None:
            return
        for name, chunks in self._event_rows.items():
            with open(self.path / "events" / f"{name}.f64", "ab") as f:
                for rows in chunks:
                    f.write(np.ascontiguousarray(rows, dtype=np.float64).tobytes())
            chunks.clear()
        tmp = self.path / "state.tmp"
        if tmp.exists():
            shutil.rmtree(tmp)
        state.memmap(prefix=str(tmp))
        if (self.path / "state").exists():
            shutil.rmtree(self.path / "state")
        tmp.rename(self.path / "state")
        self.meta.update(samples=self.samples, t=t, steps=steps, complete=complete)
        (self.path / "meta.json").write_text(json.dumps(self.meta, indent=1))

    def result(self, state: TensorDict, t: float, steps: int, complete: bool) -> Run:
        """The :class:`Run` of what was recorded."""
        if self.path is not None:
            self.flush(state, t, steps, complete)
            return Run.load(self.path)
        events = {
            name: EventLog.from_rows(np.concatenate(chunks) if chunks else np.zeros((0, 2 + w)), w)
            for name, chunks in self._event_rows.items()
            for w in (self._event_width[name],)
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
