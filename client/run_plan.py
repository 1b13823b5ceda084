"""A planning run's map and path: published a few times a second, and kept in the run record
as ``plan`` events within a budget (``client.runner`` calls it from its progress hook)."""

from __future__ import annotations

import logging
import time
from typing import Any

from hsoc.protocol.plan import MAX_CELLS, MAX_PATH, PlanMap, encode_plan, pack_cells, plan_map_dict

log = logging.getLogger(__name__)

#: The plan's map and path are published this often (Hz). The run record keeps them as
#: ``plan`` events, within a budget that keeps a record well under the protocol's 4 MiB: the
#: path (its first ``PLAN_RECORD_POINTS`` points) every ``PLAN_RECORD_S`` seconds, at most
#: ``MAX_PLAN_EVENTS`` times; the map (zlib, at most ``MAX_RECORDED_MAP`` bytes) with the
#: first, then with every ``PLAN_MAP_EVERY``-th, ``MAX_PLAN_MAPS`` - 1 times, and at the end.
PLAN_HZ = 1.0
PLAN_RECORD_S = 5.0
PLAN_RECORD_POINTS = 100
MAX_PLAN_EVENTS = 300
PLAN_MAP_EVERY = 12
MAX_PLAN_MAPS = 5
MAX_RECORDED_MAP = 256 * 1024


class PlanPublisher:
    """The plan of one run: :meth:`publish` puts the planning layer's view on ``pub`` (None:
    nowhere) and says what the record should keep of it."""

    def __init__(self, run_id: str, robot: str, pub: Any) -> None:
        self.run_id, self.robot, self.pub = run_id, robot, pub
        self.seq = 0  # snapshots made
        self.records = 0  # plan events kept
        self.maps = 0  # of them with the map
        self.errors = 0  # views or puts that failed (logged at debug)
        self._next = 0.0
        self._next_record = 0.0

    def due(self, now: float) -> bool:
        """Whether a snapshot is due at ``now`` (monotonic s): ``PLAN_HZ``."""
        if now < self._next:
            return False
        self._next = now + 1.0 / PLAN_HZ
        return True

    def record_due(self, now: float) -> bool:
        """Whether the record should keep this one: every ``PLAN_RECORD_S``."""
        if now < self._next_record:
            return False
        self._next_record = now + PLAN_RECORD_S
        return True

    def snapshot(self, controller: Any) -> PlanMap:
        """The planning layer's map and path now (``protocol.plan``)."""
        v = controller.plan_view()
        grid = v["grid"]
        self.seq += 1
        return PlanMap(
            run_id=self.run_id,
            robot=self.robot,
            t=time.time(),
            cell=float(v["cell"]),
            origin=(float(v["origin"][0]), float(v["origin"][1])),
            width=int(grid.shape[1]),
            height=int(grid.shape[0]),
            cells=pack_cells(grid),
            path=[(round(x, 3), round(y, 3)) for x, y in v["path"][:MAX_PATH]],
            waypoint=v["waypoint"],
            seq=self.seq,
        )

    def publish(
        self, controller: Any, record: bool, with_map: bool = False
    ) -> dict[str, Any] | None:
        """Publish the plan; with ``record`` return the ``plan`` event's data to keep (None:
        nothing to keep: over ``MAX_PLAN_EVENTS``, or the view failed), the map in it on the
        first and every ``PLAN_MAP_EVERY``-th, and with ``with_map`` (the run's last)."""
        try:
            pm = self.snapshot(controller)
        except Exception as e:  # a bug of the view must not end the run
            self.errors += 1
            log.debug("plan view failed: %s", e)
            return None
        if self.pub is not None and pm.width * pm.height <= MAX_CELLS:
            try:
                self.pub.put(encode_plan(pm))
            except Exception as e:
                self.errors += 1
                log.debug("plan not published: %s", e)
        if not record or (self.records >= MAX_PLAN_EVENTS and not with_map):
            return None
        self.records += 1
        data: dict[str, Any] = {
            "path": [list(q) for q in pm.path[:PLAN_RECORD_POINTS]],
            "waypoint": pm.waypoint,
        }
        due = self.records % PLAN_MAP_EVERY == 1 and self.maps < MAX_PLAN_MAPS - 1
        if (due or with_map) and len(pm.cells) <= MAX_RECORDED_MAP:
            self.maps += 1
            data["map"] = plan_map_dict(pm)
        return data
