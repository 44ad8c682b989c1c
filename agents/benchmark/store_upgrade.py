"""Copy a benchmark store of an older schema version into a new store of this one (``exo-gym store upgrade``).

Schema 1 kept the optimiser and hil tracks' units in ``cells`` and their trials in ``evaluations``, the
transfer track's in ``transfer_jobs`` and ``transfer_evaluations``, the ``bench`` invocations in ``runs``
(``run_id``) and the cells' run times in ``cell_spans``; schema 2 (:mod:`agents.benchmark.store`) holds every track's units
in ``units``, every trial in ``trials``, the invocations in ``invocations`` and the run times in
``unit_spans``. The copy is lossless: every value of every row is carried over (a cell keeps its id, the
transfer units are numbered after the cells, in their order; a cell's ``agent_kwargs``, ``env_kwargs`` and
``env_id`` become its ``spec``; a transfer trial's ``trials`` its ``walks``). The old file is only read,
never written: the new store is a new file, which is removed again if the copy fails.
"""

from __future__ import annotations

import json
import logging
import os
import sqlite3
import time
from pathlib import Path

from .store import (
    SCHEMA,
    SCHEMA_VERSION,
    UPGRADABLE,
    NoStoreError,
    Store,
    StoreError,
    _check_header,
    cell_key,
    dumps,
    store_file,
)

__all__ = ["upgrade"]

_log = logging.getLogger(__name__)

#: Schema 1's tables that every store of it has (``cell_spans``, ``retries`` and the transfer tables came later
#: or with the first transfer bench).
_REQUIRED_V1 = ("meta", "runs", "cells", "evaluations")
#: meta keys that the new store writes itself
_OWN_META = ("schema", "schema_version", "transfer_schema_version")


def upgrade(source: str | os.PathLike[str], dest: str | os.PathLike[str]) -> Path:
    """Copy the schema-1 store of ``source`` into a new schema-2 store at ``dest``; returns the new file.

    :param source: a results folder (or its ``.sqlite`` file) written by an exo_gym of schema 1; only read
    :param dest: a results folder (or ``.sqlite`` path) that holds no store yet
    :raises NoStoreError: no store at ``source``
    :raises StoreError: ``source`` is not a store of an upgradable version (foreign, corrupt, or already of
        this version), or ``dest`` holds a store already
    """
    src = store_file(source)
    if not (src.exists() and src.stat().st_size > 0):
        raise NoStoreError(f"no benchmark store at {src}")
    target = store_file(dest)
    if target.exists() and target.stat().st_size > 0:
        raise StoreError(f"{target} exists already: `exo-gym store upgrade` writes a new store, choose an empty folder")
    _check_header(src)
    old = _open_source(src)
    try:
        tables = _check_source(src, old)
        new = Store(store_file(dest, create=True))
        try:
            with new.transaction() as conn:
                _copy(old, conn, tables)
        except BaseException:
            new.close()
            for suffix in ("", "-wal", "-shm"):
                target.with_name(target.name + suffix).unlink(missing_ok=True)
            raise
        new.close()
    finally:
        old.close()
    _log.info("upgraded %s (schema 1) to %s (schema %d)", src, target, SCHEMA_VERSION)
    return target


def _open_source(path: Path) -> sqlite3.Connection:
    try:
        return sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True)
    except sqlite3.Error as exc:
        raise StoreError(f"cannot read {path}: {exc}") from None


def _check_source(path: Path, conn: sqlite3.Connection) -> set[str]:
    """The source's tables, after checking it is a whole store of an upgradable version."""
    try:
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        meta = dict(conn.execute("SELECT key, value FROM meta")) if "meta" in tables else {}
        if meta.get("schema") != SCHEMA:
            raise StoreError(f"{path} is not an exo_gym benchmark store; nothing was written")
        version = meta.get("schema_version")
        if version not in UPGRADABLE:
            raise StoreError(f"{path} is a benchmark store of schema version {version}; `exo-gym store upgrade` "
                             f"copies versions {', '.join(sorted(UPGRADABLE))} into version {SCHEMA_VERSION}")
        bad = conn.execute("PRAGMA quick_check").fetchone()[0]
    except sqlite3.DatabaseError as exc:
        raise StoreError(f"{path} is not a readable benchmark store (corrupt SQLite file?): {exc}") from None
    if bad != "ok":
        raise StoreError(f"{path} fails SQLite's integrity check ({bad}); nothing was written")
    required = list(_REQUIRED_V1)
    if "transfer_schema_version" in meta:
        required += ["transfer_jobs", "transfer_evaluations"]
    missing = [t for t in required if t not in tables]
    if missing:
        raise StoreError(f"{path} is a damaged benchmark store (missing table(s) {', '.join(missing)}); "
                         "nothing was written")
    return tables


def _rows(conn: sqlite3.Connection, sql: str) -> list[dict]:
    cur = conn.execute(sql)
    names = [d[0] for d in cur.description]
    return [dict(zip(names, r)) for r in cur.fetchall()]


def _insert(conn: sqlite3.Connection, table: str, row: dict) -> None:
    conn.execute(f"INSERT INTO {table} ({', '.join(row)}) VALUES ({', '.join('?' * len(row))})", list(row.values()))


def _copy(old: sqlite3.Connection, new: sqlite3.Connection, tables: set[str]) -> None:
    """Every row of the schema-1 store ``old`` into the (empty) schema-2 store ``new``."""
    for key, value in old.execute("SELECT key, value FROM meta"):
        if key not in _OWN_META:
            new.execute("INSERT OR REPLACE INTO meta VALUES (?, ?)", (key, value))
    new.execute("INSERT OR REPLACE INTO meta VALUES ('upgraded_from', '1')")
    new.execute("INSERT OR REPLACE INTO meta VALUES ('upgraded', ?)", (repr(time.time()),))
    for r in _rows(old, "SELECT * FROM runs ORDER BY run_id"):
        r["invocation_id"] = r.pop("run_id")
        _insert(new, "invocations", r)
    for c in _rows(old, "SELECT * FROM cells ORDER BY cell_id"):
        env_kwargs = json.loads(c["env_kwargs"])
        _insert(new, "units", {
            "unit_id": c["cell_id"], "track": "hil" if env_kwargs.get("measurement") else "optimisers",
            "key": cell_key(c["agent"], c["strategy"], c["seed"]), "phase": 1, "kind": "cell", "method": c["agent"],
            "strategy": c["strategy"], "seed": c["seed"], "task": None, "budget": c["budget"],
            "spec": dumps({"agent_kwargs": json.loads(c["agent_kwargs"]), "env_kwargs": env_kwargs,
                           "env_id": c["env_id"]}, sort_keys=True),
            "status": c["status"], "error": c["error"], "result": None, "provenance": c["provenance"],
            "wall_time": c["wall_time"], "invocation_id": c["run_id"]})
    for e in _rows(old, "SELECT * FROM evaluations ORDER BY cell_id, idx"):
        e["unit_id"], e["invocation_id"] = e.pop("cell_id"), e.pop("run_id")
        _insert(new, "trials", e)
    if "cell_spans" in tables:
        for s in _rows(old, "SELECT * FROM cell_spans"):
            _insert(new, "unit_spans", {"unit_id": s["cell_id"], "invocation_id": s["run_id"],
                                        "started": s["started"], "finished": s["finished"]})
    if "retries" in tables:
        for r in _rows(old, "SELECT * FROM retries"):
            r["invocation_id"] = r.pop("run_id")
            _insert(new, "retries", r)
    if "transfer_jobs" in tables:
        offset = new.execute("SELECT COALESCE(MAX(unit_id), 0) FROM units").fetchone()[0]
        ids = {}
        for j in _rows(old, "SELECT * FROM transfer_jobs ORDER BY job_id"):
            ids[j["job_id"]] = unit_id = offset + len(ids) + 1
            _insert(new, "units", {
                "unit_id": unit_id, "track": "transfer", "key": j["key"], "phase": j["phase"], "kind": j["kind"],
                "method": j["method"], "strategy": j["strategy"], "seed": j["seed"], "task": j["task"],
                "budget": None, "spec": j["spec"], "status": j["status"], "error": j["error"],
                "result": j["result"], "provenance": None, "wall_time": j["wall_time"],
                "invocation_id": j["run_id"]})
        for e in _rows(old, "SELECT * FROM transfer_evaluations ORDER BY job_id, idx"):
            e["unit_id"], e["walks"] = ids[e.pop("job_id")], e.pop("trials")
            _insert(new, "trials", e)
