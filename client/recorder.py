"""One run's rows on their way into the history (:class:`RunRecorder`, from
``History.begin``): buffered and written in batches, within a bound while the disk fails."""

from __future__ import annotations

import json
import logging
import sqlite3
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from hsoc.protocol.runs import RunEvent, RunSummary

if TYPE_CHECKING:
    from hsoc.client.history import History

log = logging.getLogger(__name__)

#: Rows a recorder keeps while the disk refuses writes; beyond, new rows are dropped (counted).
MAX_BUFFERED = 200_000


def to_json(v: object) -> str:
    return json.dumps(v, separators=(",", ":"), default=jsonable)


def jsonable(v: object) -> object:
    """numpy scalars and tuples that msgpack/JSON would not take as they are."""
    if hasattr(v, "item"):
        return v.item()
    if isinstance(v, set | frozenset | tuple):
        return list(v)
    return str(v)


@dataclass(slots=True)
class _Progress:
    steps: int = 0
    captures: int = 0
    collisions: int = 0
    server_losses: int = 0


class RunRecorder:
    """Buffers one run's rows and writes them in batches. Use from the run's thread."""

    def __init__(self, history: History, summary: RunSummary) -> None:
        self.history = history
        self.summary = summary
        self.run_id = summary.run_id
        self.dropped = 0
        self.pauses: list[list[float | None]] = []
        self._events: list[tuple[Any, ...]] = []
        self._curve: list[tuple[Any, ...]] = []
        self._traj: list[tuple[Any, ...]] = []
        self._p = _Progress()
        self._dirty = False
        self.finished = False

    def _room(self) -> bool:
        if len(self._events) + len(self._curve) + len(self._traj) >= MAX_BUFFERED:
            self.dropped += 1
            return False
        return True

    def event(self, e: RunEvent) -> None:
        if self._room():
            pose = None if e.pose is None else to_json(list(e.pose))
            self._events.append((self.run_id, e.step, e.t, e.kind, pose, to_json(e.data)))

    def curve(self, step: int, captures: int, collisions: int) -> None:
        if self._room():
            self._curve.append((self.run_id, step, captures, collisions))

    def pose(self, step: int, x: float, y: float, th: float) -> None:
        if self._room():
            self._traj.append((self.run_id, step, x, y, th))

    def progress(self, steps: int, captures: int, collisions: int, server_losses: int = 0) -> None:
        self._p = _Progress(steps, captures, collisions, server_losses)
        self._dirty = True

    def lost(self) -> None:
        self.pauses.append([time.time(), None])
        self._dirty = True

    def back(self) -> None:
        if self.pauses and self.pauses[-1][1] is None:
            self.pauses[-1][1] = time.time()
            self._dirty = True

    def flush(self, final: dict[str, Any] | None = None) -> bool:
        """Write what is buffered (and ``final`` columns) in one transaction.

        False if the store refused (counted and logged; the rows stay buffered for the next).
        """
        if not (self._events or self._curve or self._traj or self._dirty or final):
            return True
        p = self._p
        cols: dict[str, Any] = {
            "updated": time.time(),
            "steps": p.steps,
            "captures": p.captures,
            "collisions": p.collisions,
            "server_losses": p.server_losses,
            "pauses": to_json(self.pauses),
        }
        if final:
            cols.update(final)
        try:
            with self.history._tx() as c:
                if self._events:
                    c.executemany(
                        "INSERT INTO events (run_id, step, t, kind, pose, data) "
                        "VALUES (?, ?, ?, ?, ?, ?)",
                        self._events,
                    )
                if self._curve:
                    c.executemany(
                        "INSERT INTO curve (run_id, step, captures, collisions) "
                        "VALUES (?, ?, ?, ?)",
                        self._curve,
                    )
                if self._traj:
                    c.executemany(
                        "INSERT INTO trajectory (run_id, step, x, y, th) VALUES (?, ?, ?, ?, ?)",
                        self._traj,
                    )
                sets = ", ".join(f"{k} = ?" for k in cols)
                c.execute(f"UPDATE runs SET {sets} WHERE run_id = ?", [*cols.values(), self.run_id])
        except (sqlite3.Error, OSError) as e:
            self.history._failed(f"writing run {self.run_id}", e)
            return False
        self._events, self._curve, self._traj = [], [], []
        self._dirty = False
        return True

    def finish(
        self,
        status: str,
        error: str | None = None,
        metrics: dict[str, Any] | None = None,
        targets_total: int | None = None,
    ) -> bool:
        """Write the rest and close the run with ``status``; False if the store refused."""
        m = dict(metrics or {})
        if self.dropped:
            m["rows_dropped"] = self.dropped
        final: dict[str, Any] = {
            "status": status,
            "ended": time.time(),
            "error": error,
            "metrics": to_json(m),
        }
        if targets_total is not None:
            final["targets_total"] = targets_total
        ok = self.flush(final)
        self.finished = ok
        return ok

    def set_targets_total(self, n: int | None) -> None:
        if n is None:
            return
        try:
            with self.history._tx() as c:
                c.execute("UPDATE runs SET targets_total = ? WHERE run_id = ?", (n, self.run_id))
        except sqlite3.Error as e:
            self.history._failed(f"writing run {self.run_id}", e)
