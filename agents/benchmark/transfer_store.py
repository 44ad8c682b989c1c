"""The transfer track's units and trials in a results folder's :class:`~.store.Store` (tables
``transfer_jobs`` and ``transfer_evaluations``, :data:`~.store.TRANSFER_TABLES`)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from exo_gym.errors import ArgumentError

from .store import Store, dumps

if TYPE_CHECKING:
    from .transfer import TransferUnit

__all__ = ["TransferStore", "has_transfer"]


class TransferStore:
    """The transfer track's queries over ``store`` (whose tables it creates if missing)."""

    def __init__(self, store: Store) -> None:
        self.store = store
        self.conn = store.conn
        if not store.read_only:
            store.ensure_transfer_tables()

    def close(self) -> None:
        self.store.close()

    def ensure_unit(self, unit: TransferUnit, run_id: int | None) -> int:
        """The unit's id, creating it if new. :raises ArgumentError: the key exists with another spec."""
        spec = dumps(unit.spec, sort_keys=True)
        with self.store.transaction():
            row = self.conn.execute("SELECT job_id, spec FROM transfer_jobs WHERE key = ?", (unit.key,)).fetchone()
            if row is None:
                cur = self.conn.execute(
                    "INSERT INTO transfer_jobs (key, phase, kind, method, strategy, seed, task, spec, status, run_id) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, 'pending', ?)",
                    (unit.key, unit.phase, unit.kind, unit.method, unit.strategy, unit.seed, unit.task, spec, run_id))
                return int(cur.lastrowid)
            if row[1] != spec:
                raise ArgumentError(f"{self.store.path} holds unit {unit.key!r} with other settings ({row[1]}; now "
                                    f"{spec}): use another --out folder to compare settings")
            return int(row[0])

    def finish_unit(self, unit_id: int, status: str, result: Any, error: str | None, wall_time: float) -> None:
        with self.store.transaction():
            self.conn.execute("UPDATE transfer_jobs SET status = ?, result = ?, error = ?, "
                              "wall_time = COALESCE(wall_time, 0) + ? WHERE job_id = ?",
                              (status, None if result is None else dumps(result), error, wall_time, unit_id))

    def add_evaluation(self, unit_id: int, idx: int, row: Mapping[str, Any], *, on_duplicate: str = "error") -> None:
        """Commit one trial of a unit. :raises sqlite3.IntegrityError: it exists and ``on_duplicate="error"``
        (``"ignore"`` keeps the stored one)."""
        verb = "INSERT OR IGNORE" if on_duplicate == "ignore" else "INSERT"
        with self.store.transaction():
            self.conn.execute(
                f"{verb} INTO transfer_evaluations VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (unit_id, idx, row["task"], dumps(row["action"]), row["reward"], int(row["feasible"]),
                 row["reduction"], row["reason"], row["trials"], row["eval_time"], dumps(row["info"])))

    def units(self) -> list[dict[str, Any]]:
        """Every transfer unit's row (``spec`` and ``result`` decoded), in creation order."""
        if not self._has_tables():
            return []
        cur = self.conn.execute("SELECT * FROM transfer_jobs ORDER BY job_id")
        names = [d[0] for d in cur.description]
        out = []
        for r in cur.fetchall():
            d = dict(zip(names, r))
            d["spec"] = json.loads(d["spec"])
            d["result"] = json.loads(d["result"]) if d["result"] else None
            out.append(d)
        return out

    def evaluations(self, unit_id: int) -> list[dict[str, Any]]:
        """A unit's stored trials in index order."""
        cur = self.conn.execute("SELECT * FROM transfer_evaluations WHERE job_id = ? ORDER BY idx", (unit_id,))
        names = [d[0] for d in cur.description]
        rows = [dict(zip(names, r)) for r in cur.fetchall()]
        for r in rows:
            r["action"], r["info"], r["feasible"] = json.loads(r["action"]), json.loads(r["info"]), bool(r["feasible"])
        return rows

    def trial_count(self, unit_ids: list[int]) -> int:
        """Stored trials of the units."""
        if not unit_ids:
            return 0
        marks = ", ".join("?" * len(unit_ids))
        return int(self.conn.execute(f"SELECT COUNT(*) FROM transfer_evaluations WHERE job_id IN ({marks})",
                                     unit_ids).fetchone()[0])

    def _has_tables(self) -> bool:
        return bool(self.conn.execute("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'transfer_jobs'")
                    .fetchone())


def has_transfer(store: Store) -> bool:
    """Whether the store holds transfer units."""
    tables = {r[0] for r in store.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    return "transfer_jobs" in tables and bool(store.conn.execute("SELECT COUNT(*) FROM transfer_jobs").fetchone()[0])
