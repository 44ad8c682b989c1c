"""The benchmark's embedded store: one SQLite file (stdlib :mod:`sqlite3`, WAL mode) per results folder.

Tables (``SCHEMA_VERSION`` 1):

``meta(key, value)``
    ``schema = "exo_gym.benchmark"``, ``schema_version``, ``created``: the marker that tells this store
    from any other SQLite file (a file without it is refused, never overwritten).
``runs(run_id, started, finished, status, command, preset, config, versions, env_spec, git_commit, host, python, pid, workers)``
    one row per ``bench`` invocation: JSON config (the cells' settings), package versions, the env's
    registered spec, the git commit of the checkout (if any), the owner process. ``status`` is ``running``,
    ``done``, ``incomplete`` or ``interrupted`` (SIGINT/SIGTERM; a ``running`` row whose process is gone
    reads as ``interrupted`` and is marked so by the next bench). ``workers``: the worker processes (or Dask
    threads) the invocation ran its cells on. Stores without ``pid`` or ``workers`` get the column.
``cells(cell_id, agent, strategy, seed, budget, agent_kwargs, env_kwargs, env_id, status, error, provenance, wall_time, run_id)``
    one row per (agent, strategy, seed); ``status`` is ``pending``, ``done``, ``failed`` or ``interrupted``.
``evaluations(cell_id, idx, agent, agent_version, strategy, seed, batch, action, params, reward, best_reward,
cost, reduction, feasible, reason, metabolic_cost, passive_metabolic_cost, eval_time, agent_time, wall_clock, run_id, info)``
    one row per walking trial, committed as soon as the trial ends; primary key ``(cell_id, idx)``, so an
    evaluation can never be stored twice. ``params`` (physical values by name), ``action`` and ``info``
    (the env's whole info dict) are JSON. A cost that was not measured (the trial fell) and a metabolic
    cost that was not measured (``info["metabolic_cost"] == -1.0``) are NULL.
``cell_spans(cell_id, run_id, started, finished)``
    when a cell ran in an invocation (epoch seconds, in its worker), one row per cell and invocation that
    returned; stores written before the table get it empty (their idle share reads as not recorded).
``retries(run_id, unit, note, at)``
    one row per unit rerun because its worker was lost (SIGKILL, out of memory), saying how (:mod:`.executor`).
``transfer_jobs``, ``transfer_evaluations`` (:data:`TRANSFER_TABLES`, meta ``transfer_schema_version``)
    the transfer track's units and trials (:mod:`.transfer_store`), created by its first bench.

A store is checked whole when it is opened, before anything is written to it: the marker, the version,
SQLite's integrity check, and every table and column this exo_gym reads (:meth:`Store._check_tables`); a
damaged one is refused with :class:`StoreError` and left byte-identical.

Every process opens its own :class:`Store`; writes are short ``BEGIN IMMEDIATE`` transactions and a
writer waits up to ``timeout`` seconds for another one's lock, so concurrent workers lose nothing. A
write that SQLite refuses (disk full, read-only file) raises :class:`StoreWriteError` naming the file and
the cause; ``Store(..., read_only=True)`` reads a store without writing anything, also on a read-only
folder or filesystem.
"""

from __future__ import annotations

import json
import math
import os
import socket
import sqlite3
import time
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from exo_gym.errors import ArgumentError, ExoGymError

__all__ = [
    "DB_NAME",
    "SCHEMA",
    "SCHEMA_VERSION",
    "TRANSFER_SCHEMA_VERSION",
    "TRANSFER_TABLES",
    "NoStoreError",
    "Store",
    "StoreError",
    "StoreWriteError",
    "store_file",
]

SCHEMA = "exo_gym.benchmark"
SCHEMA_VERSION = 1
#: The store's file name inside a results folder.
DB_NAME = "results.sqlite"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_FILE_SUFFIXES = (".sqlite", ".sqlite3", ".db")

_TABLES = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS runs (
    run_id INTEGER PRIMARY KEY AUTOINCREMENT,
    started REAL NOT NULL, finished REAL, status TEXT NOT NULL,
    command TEXT, preset TEXT, config TEXT, versions TEXT, env_spec TEXT, git_commit TEXT, host TEXT, python TEXT,
    pid INTEGER, workers INTEGER
);
CREATE TABLE IF NOT EXISTS cells (
    cell_id INTEGER PRIMARY KEY AUTOINCREMENT,
    agent TEXT NOT NULL, strategy TEXT NOT NULL, seed INTEGER NOT NULL, budget INTEGER NOT NULL,
    agent_kwargs TEXT NOT NULL, env_kwargs TEXT NOT NULL, env_id TEXT NOT NULL,
    status TEXT NOT NULL, error TEXT, provenance TEXT, wall_time REAL, run_id INTEGER,
    UNIQUE (agent, strategy, seed)
);
CREATE TABLE IF NOT EXISTS evaluations (
    cell_id INTEGER NOT NULL REFERENCES cells (cell_id),
    idx INTEGER NOT NULL,
    agent TEXT NOT NULL, agent_version TEXT, strategy TEXT NOT NULL, seed INTEGER NOT NULL, batch INTEGER,
    action TEXT NOT NULL, params TEXT NOT NULL,
    reward REAL NOT NULL, best_reward REAL, cost REAL, reduction REAL, feasible INTEGER NOT NULL, reason TEXT,
    metabolic_cost REAL, passive_metabolic_cost REAL,
    eval_time REAL, agent_time REAL, wall_clock REAL, run_id INTEGER, info TEXT NOT NULL,
    PRIMARY KEY (cell_id, idx)
);
CREATE TABLE IF NOT EXISTS cell_spans (
    cell_id INTEGER NOT NULL REFERENCES cells (cell_id), run_id INTEGER NOT NULL,
    started REAL NOT NULL, finished REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS retries (
    run_id INTEGER NOT NULL, unit TEXT NOT NULL, note TEXT NOT NULL, at REAL NOT NULL
);
"""
#: The transfer track's tables (meta ``transfer_schema_version``), created by its first bench.
TRANSFER_TABLES = """
CREATE TABLE IF NOT EXISTS transfer_jobs (
    job_id INTEGER PRIMARY KEY AUTOINCREMENT, key TEXT NOT NULL UNIQUE, phase INTEGER NOT NULL,
    kind TEXT NOT NULL, method TEXT NOT NULL, strategy TEXT NOT NULL, seed INTEGER NOT NULL, task TEXT,
    spec TEXT NOT NULL, status TEXT NOT NULL, result TEXT, error TEXT, wall_time REAL, run_id INTEGER
);
CREATE TABLE IF NOT EXISTS transfer_evaluations (
    job_id INTEGER NOT NULL REFERENCES transfer_jobs (job_id), idx INTEGER NOT NULL, task TEXT,
    action TEXT NOT NULL, reward REAL NOT NULL, feasible INTEGER NOT NULL, reduction REAL, reason TEXT,
    trials INTEGER NOT NULL, eval_time REAL, info TEXT NOT NULL, PRIMARY KEY (job_id, idx)
)
"""
TRANSFER_SCHEMA_VERSION = 1
#: Tables a store may lack (written before them): created empty on the next write, read as empty.
_OPTIONAL = frozenset({"cell_spans", "retries"})
#: Columns a store may lack (written before them): added on the next write.
_ADDED_COLUMNS = {"runs": ("pid", "workers")}


def _columns(ddl: str) -> dict[str, set[str]]:
    """``{table: column names}`` of ``CREATE TABLE`` statements."""
    conn = sqlite3.connect(":memory:")
    try:
        conn.executescript(ddl)
        tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                  if not r[0].startswith("sqlite_")]
        return {t: {r[1] for r in conn.execute(f"PRAGMA table_info({t})")} for t in tables}
    finally:
        conn.close()

EVAL_COLUMNS = (
    "cell_id", "idx", "agent", "agent_version", "strategy", "seed", "batch", "action", "params", "reward",
    "best_reward", "cost", "reduction", "feasible", "reason", "metabolic_cost", "passive_metabolic_cost",
    "eval_time", "agent_time", "wall_clock", "run_id", "info",
)
_JSON_EVAL = ("action", "params", "info")


class StoreError(ExoGymError, RuntimeError):
    """The file is not a readable exo_gym benchmark store (foreign, corrupt, or of another schema version).

    The file is left exactly as it was."""


class NoStoreError(StoreError, FileNotFoundError):
    """There is no store at that path (no bench has written the folder yet)."""


class StoreWriteError(StoreError):
    """SQLite refused a write (disk full, read-only file or folder, locked too long); the message names the file
    and the cause. The transaction was rolled back, so the store stays consistent."""


def store_file(path: str | os.PathLike[str], *, create: bool = False) -> Path:
    """The store file of a results folder (``path/results.sqlite``) or an explicit ``.sqlite`` path.

    :param create: create the folder (and its parents) if missing
    :raises StoreError: the path is unusable (the store file is a folder, the results folder is a file, or
        the folder cannot be created); the message names the path and the cause
    """
    p = Path(path)
    if p.is_dir() or p.suffix not in _FILE_SUFFIXES:
        p = p / DB_NAME  # a results folder
    if p.is_dir():
        raise StoreError(f"{p} is a folder, not a benchmark store file: move it away or choose another --out folder")
    folder = p.parent
    if folder.exists() and not folder.is_dir():
        raise StoreError(f"{folder} is a file, not a results folder: choose another --out folder")
    if create and not folder.exists():
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise StoreError(f"cannot create the results folder {folder}: {exc.strerror or exc}") from None
    return p


def dumps(obj: Any, *, sort_keys: bool = False) -> str:
    """JSON with numpy scalars and arrays as Python values; inf/nan kept (Python's JSON extension); key order
    kept unless ``sort_keys`` (parameters stay in the strategy's order)."""
    return json.dumps(obj, default=_default, sort_keys=sort_keys)


def _default(obj: Any) -> Any:
    import numpy as np

    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (set, tuple)):
        return list(obj)
    return repr(obj)


def finite_or_none(x: Any, *, missing: float | None = None) -> float | None:
    """``x`` as a float, or None when it is absent, not finite, or equal to the ``missing`` marker."""
    if x is None or isinstance(x, bool):
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    if not math.isfinite(v) or (missing is not None and v == missing):
        return None
    return v


class Store:
    """The SQLite store of a results folder (or an explicit ``.sqlite`` path).

    :param path: a results folder (the store is ``path/results.sqlite``) or a ``.sqlite``/``.sqlite3``/``.db`` file
    :param create: create the file (and the folder) if it does not exist; otherwise a missing file raises
        :class:`NoStoreError`
    :param timeout: seconds a writer waits for another process's lock
    :raises StoreError: the file exists but is not an SQLite file, is corrupt, or is an SQLite database
        of something else; nothing is written to it
    """

    def __init__(self, path: str | os.PathLike[str], *, create: bool = True, read_only: bool = False,
                 timeout: float = 120.0) -> None:
        create = create and not read_only
        p = store_file(path)
        self.path = p
        self.read_only = read_only
        exists = p.exists() and p.stat().st_size > 0
        if exists:
            _check_header(p)
        elif not create:
            raise NoStoreError(f"no benchmark store at {p} (run `exo-gym bench TRACK --out {p.parent}` first)")
        else:
            store_file(path, create=True)
        # Existing files are opened read-write but never created or truncated; nothing is written before
        # the marker has been checked.
        try:
            self.conn = self._connect("ro" if read_only else "rw" if exists else "rwc", timeout)
        except sqlite3.Error as exc:
            raise _open_error(p, exc) from None
        try:
            if exists:
                self._check_marker()
            if not read_only:
                self._init_schema()
        except StoreError:
            self.conn.close()
            raise
        except sqlite3.OperationalError as exc:  # locked, read-only, full: a write failed, the file is fine
            self.conn.close()
            raise _open_error(p, exc) from None
        except sqlite3.DatabaseError as exc:
            self.conn.close()
            raise StoreError(
                f"{p} is not a readable exo_gym benchmark store (corrupt SQLite file?): {exc}. "
                "The file was left untouched; move it away or choose another --out folder."
            ) from exc

    def _connect(self, mode: str, timeout: float) -> sqlite3.Connection:
        uri = f"{self.path.resolve().as_uri()}?mode={mode}"
        try:
            conn = sqlite3.connect(uri, uri=True, timeout=timeout, isolation_level=None)
            if mode == "ro":
                conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()  # WAL: needs the -shm file
            return conn
        except sqlite3.OperationalError:
            if mode != "ro" or os.access(self.path.parent, os.W_OK):
                raise
        # A read-only folder without the WAL's -shm index: SQLite can read the file only as immutable, which
        # is right when no WAL content is pending (a bench that ended closes its WAL into the file).
        wal = self.path.with_name(self.path.name + "-wal")
        if wal.exists() and wal.stat().st_size > 0:
            raise StoreError(
                f"{self.path}: its last trials are still in {wal.name} (the bench was killed), which SQLite cannot "
                f"read in the read-only folder {self.path.parent}: copy the folder somewhere writable and read that"
            )
        return sqlite3.connect(f"{self.path.resolve().as_uri()}?mode=ro&immutable=1", uri=True, timeout=timeout,
                               isolation_level=None)

    # -- opening ------------------------------------------------------------------------------------
    def _check_marker(self) -> None:
        tables = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not tables:
            return  # an empty SQLite database: ours to initialise
        if "meta" not in tables:
            raise StoreError(
                f"{self.path} is an SQLite database of something else (tables: {', '.join(sorted(tables))}), "
                f"not an exo_gym benchmark store; it was left untouched. Choose another --out folder."
            )
        meta = dict(self.conn.execute("SELECT key, value FROM meta"))
        if meta.get("schema") != SCHEMA:
            raise StoreError(
                f"{self.path} is an SQLite database of something else (meta schema {meta.get('schema')!r}, "
                f"expected {SCHEMA!r}); it was left untouched. Choose another --out folder."
            )
        if meta.get("schema_version") != str(SCHEMA_VERSION):
            raise StoreError(
                f"{self.path} is a benchmark store of schema version {meta.get('schema_version')}, this exo_gym "
                f"reads version {SCHEMA_VERSION}; it was left untouched."
            )
        bad = self.conn.execute("PRAGMA quick_check").fetchone()[0]
        if bad != "ok":
            raise StoreError(f"{self.path} fails SQLite's integrity check ({bad}); it was left untouched.")
        self._check_tables(tables, meta)

    def _check_tables(self, tables: set[str], meta: Mapping[str, str]) -> None:
        """Every table and column this exo_gym reads is there (a store written before an optional table or
        column is fine); the transfer tables too once the store holds them.

        :raises StoreError: a table or column is missing, or the transfer tables are of another version
        """
        expected = dict(_columns(_TABLES))
        version = meta.get("transfer_schema_version")
        if version is not None:
            if version != str(TRANSFER_SCHEMA_VERSION):
                raise StoreError(f"{self.path} holds transfer tables of version {version}; this exo_gym reads "
                                 f"version {TRANSFER_SCHEMA_VERSION}; it was left untouched.")
            expected |= _columns(TRANSFER_TABLES)
        for table, columns in expected.items():
            if table not in tables:
                if table in _OPTIONAL:
                    continue
                raise StoreError(f"{self.path} is a damaged benchmark store: its table {table!r} is missing; it was "
                                 "left untouched (restore it from a copy, or choose another --out folder).")
            have = {r[1] for r in self.conn.execute(f"PRAGMA table_info({table})")}
            missing = sorted(columns - have - set(_ADDED_COLUMNS.get(table, ())))
            if missing:
                raise StoreError(f"{self.path} is a damaged benchmark store: table {table!r} lacks the column(s) "
                                 f"{', '.join(missing)}; it was left untouched (restore it from a copy, or choose "
                                 "another --out folder).")

    def _init_schema(self) -> None:
        self.conn.execute("PRAGMA journal_mode = WAL")
        self.conn.execute("PRAGMA synchronous = NORMAL")  # WAL: durable across a process kill
        self.conn.execute("PRAGMA foreign_keys = ON")
        with self.transaction():
            # one statement at a time: executescript() would COMMIT the transaction
            for stmt in _TABLES.split(";"):
                if stmt.strip():
                    self.conn.execute(stmt)
            self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('schema', ?)", (SCHEMA,))
            self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (str(SCHEMA_VERSION),))
            self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('created', ?)", (repr(time.time()),))
            columns = {r[1] for r in self.conn.execute("PRAGMA table_info(runs)")}
            for name in ("pid", "workers"):  # stores written before the column
                if name not in columns:
                    self.conn.execute(f"ALTER TABLE runs ADD COLUMN {name} INTEGER")

    def ensure_transfer_tables(self) -> None:
        """Create the transfer track's tables (and their version mark) if the store has none yet."""
        with self.transaction():
            for stmt in TRANSFER_TABLES.split(";"):
                if stmt.strip():
                    self.conn.execute(stmt)
            self.conn.execute("INSERT OR IGNORE INTO meta VALUES ('transfer_schema_version', ?)",
                              (str(TRANSFER_SCHEMA_VERSION),))

    def transaction(self) -> _Transaction:
        """``with store.transaction():`` one ``BEGIN IMMEDIATE`` ... ``COMMIT`` (ROLLBACK on error).

        :raises StoreWriteError: SQLite refused the write (disk full, read-only, locked)
        """
        if self.read_only:
            raise StoreWriteError(f"{self.path} was opened read-only")
        return _Transaction(self.conn, self.path)

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- runs -----------------------------------------------------------------------------------------
    def start_run(self, *, command: str, preset: str | None, config: Mapping[str, Any], versions: Mapping[str, Any],
                  env_spec: Mapping[str, Any], git_commit: str | None, host: str, python: str) -> int:
        with self.transaction():
            cur = self.conn.execute(
                "INSERT INTO runs (started, status, command, preset, config, versions, env_spec, git_commit, host, "
                "python, pid) VALUES (?, 'running', ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (time.time(), command, preset, dumps(config), dumps(versions), dumps(env_spec), git_commit, host,
                 python, os.getpid()),
            )
            return int(cur.lastrowid)

    def finish_run(self, run_id: int, status: str) -> None:
        with self.transaction():
            self.conn.execute("UPDATE runs SET finished = ?, status = ? WHERE run_id = ?", (time.time(), status, run_id))

    def set_run_workers(self, run_id: int, workers: int) -> None:
        """Record how many workers (processes or Dask threads) the invocation runs its cells on."""
        with self.transaction():
            self.conn.execute("UPDATE runs SET workers = ? WHERE run_id = ?", (int(workers), run_id))

    def mark_stale_runs(self) -> int:
        """Mark every ``running`` invocation ``interrupted`` (call it holding the folder's bench lock, when no
        other bench can be running); returns how many were marked."""
        with self.transaction():
            return self.conn.execute("UPDATE runs SET status = 'interrupted' WHERE status = 'running'").rowcount

    def runs(self) -> list[dict[str, Any]]:
        """The invocations; a ``running`` one whose process is gone (this host) reads as ``interrupted``."""
        rows = self._dicts("SELECT * FROM runs ORDER BY run_id")
        here = socket.gethostname()
        for r in rows:
            for k in ("config", "versions", "env_spec"):
                r[k] = json.loads(r[k]) if r[k] else None
            if r["status"] == "running" and r.get("pid") and r["host"] == here and not _alive(int(r["pid"])):
                r["status"] = "interrupted"
        return rows

    # -- cells ----------------------------------------------------------------------------------------
    def ensure_cell(self, *, agent: str, strategy: str, seed: int, budget: int, agent_kwargs: Mapping[str, Any],
                    env_kwargs: Mapping[str, Any], env_id: str, run_id: int | None) -> int:
        """The cell's id, creating it if new (see :meth:`ensure_cells`)."""
        return self.ensure_cells([dict(agent=agent, strategy=strategy, seed=seed, budget=budget,
                                       agent_kwargs=agent_kwargs, env_kwargs=env_kwargs, env_id=env_id)], run_id)[0]

    def ensure_cells(self, cells: Sequence[Mapping[str, Any]], run_id: int | None) -> list[int]:
        """The cells' ids, creating new ones, all in one transaction (a refusal changes nothing).

        :param cells: dicts of ``agent, strategy, seed, budget, agent_kwargs, env_kwargs, env_id``
        An existing cell must have the same agent and env settings (its evaluations are replayed on
        resume), unless it holds no evaluation: then it takes the new settings. Its budget may grow, or
        shrink down to the evaluations it holds.

        :raises ArgumentError: a cell exists with other settings and holds evaluations, or holds more
            evaluations than the new budget
        """
        with self.transaction():
            return [self._ensure_cell(run_id=run_id, **c) for c in cells]

    def _ensure_cell(self, *, agent: str, strategy: str, seed: int, budget: int, agent_kwargs: Mapping[str, Any],
                     env_kwargs: Mapping[str, Any], env_id: str, run_id: int | None) -> int:
        ak, ek = dumps(dict(agent_kwargs), sort_keys=True), dumps(dict(env_kwargs), sort_keys=True)
        row = self.conn.execute(
            "SELECT cell_id, agent_kwargs, env_kwargs, env_id, budget FROM cells WHERE agent = ? AND strategy = ? "
            "AND seed = ?", (agent, strategy, int(seed)),
        ).fetchone()
        if row is None:
            cur = self.conn.execute(
                "INSERT INTO cells (agent, strategy, seed, budget, agent_kwargs, env_kwargs, env_id, status, run_id) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, 'pending', ?)",
                (agent, strategy, int(seed), int(budget), ak, ek, env_id, run_id),
            )
            return int(cur.lastrowid)
        cell_id, old_ak, old_ek, old_env, old_budget = row
        n = self.conn.execute("SELECT COUNT(*) FROM evaluations WHERE cell_id = ?", (cell_id,)).fetchone()[0]
        if (old_ak, old_ek, old_env) != (ak, ek, env_id):
            if n:
                raise ArgumentError(
                    f"{self.path} already holds {n} trials of agent {agent!r} strategy {strategy} seed {seed} with "
                    f"other settings (agent {old_ak}, env {old_env} {old_ek}; now agent {ak}, env {env_id} {ek}): "
                    "use another --out folder to compare settings"
                )
            self.conn.execute(  # no trial to replay: the run is replaced
                "UPDATE cells SET agent_kwargs = ?, env_kwargs = ?, env_id = ?, status = 'pending', error = NULL "
                "WHERE cell_id = ?", (ak, ek, env_id, cell_id),
            )
        if n > int(budget):
            raise ArgumentError(
                f"{self.path} already holds {n} trials of agent {agent!r} strategy {strategy} seed {seed}, more than "
                f"--budget {budget}: a smaller budget than the stored trials is refused (use --budget {n} or more, "
                "or another --out folder)"
            )
        if int(old_budget) != int(budget):
            self.conn.execute("UPDATE cells SET budget = ? WHERE cell_id = ?", (int(budget), cell_id))
        return int(cell_id)

    def set_cell(self, cell_id: int, *, status: str, error: str | None = None, provenance: Mapping[str, Any] | None = None,
                 wall_time: float | None = None, run_id: int | None = None) -> None:
        with self.transaction():
            self.conn.execute(
                "UPDATE cells SET status = ?, error = ?, provenance = COALESCE(?, provenance), "
                "wall_time = COALESCE(wall_time, 0) + COALESCE(?, 0), run_id = COALESCE(?, run_id) WHERE cell_id = ?",
                (status, error, None if provenance is None else dumps(provenance), wall_time, run_id, cell_id),
            )

    def add_cell_span(self, cell_id: int, run_id: int, started: float, finished: float) -> None:
        """Record that a cell ran from ``started`` to ``finished`` (epoch seconds) in invocation ``run_id``."""
        with self.transaction():
            self.conn.execute("INSERT INTO cell_spans VALUES (?, ?, ?, ?)",
                              (cell_id, run_id, float(started), float(finished)))

    def cell_spans(self) -> list[dict[str, Any]]:
        """Every recorded (cell_id, run_id, started, finished); empty for a store older than the table."""
        tables = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if "cell_spans" not in tables:  # an old store opened read-only
            return []
        return self._dicts("SELECT * FROM cell_spans ORDER BY run_id, started")

    def cells(self) -> list[dict[str, Any]]:
        rows = self._dicts("SELECT * FROM cells ORDER BY agent, CAST(strategy AS INTEGER), strategy, seed")
        for r in rows:
            for k in ("agent_kwargs", "env_kwargs", "provenance"):
                r[k] = json.loads(r[k]) if r[k] else None
        return rows

    # -- evaluations ----------------------------------------------------------------------------------
    def add_evaluation(self, row: Mapping[str, Any], *, on_duplicate: str = "error") -> bool:
        """Commit one evaluation row (keys :data:`EVAL_COLUMNS`; ``action``, ``params``, ``info`` as Python
        objects). Returns False if ``on_duplicate="ignore"`` and the (cell_id, idx) row was already there.

        :raises sqlite3.IntegrityError: the row exists and ``on_duplicate="error"``
        """
        values = [dumps(row[c]) if c in _JSON_EVAL else row.get(c) for c in EVAL_COLUMNS]
        conflict = " ON CONFLICT (cell_id, idx) DO NOTHING" if on_duplicate == "ignore" else ""
        sql = f"INSERT INTO evaluations ({', '.join(EVAL_COLUMNS)}) VALUES ({', '.join('?' * len(EVAL_COLUMNS))}){conflict}"
        with self.transaction():
            cur = self.conn.execute(sql, values)
            return cur.rowcount == 1

    def add_agent_time(self, cell_id: int, indices: Sequence[int], seconds_each: float) -> None:
        """Add the agent's ``tell`` time, shared over the told evaluations, to their rows."""
        if not indices:
            return
        with self.transaction():
            self.conn.executemany(
                "UPDATE evaluations SET agent_time = COALESCE(agent_time, 0) + ? WHERE cell_id = ? AND idx = ?",
                [(float(seconds_each), cell_id, int(i)) for i in indices],
            )

    def evaluations(self, cell_id: int | None = None, *, with_info: bool = True) -> list[dict[str, Any]]:
        """Evaluation rows as dicts (JSON columns decoded), by cell then index."""
        cols = ", ".join(c for c in EVAL_COLUMNS if with_info or c != "info")
        where, args = ("WHERE cell_id = ?", (cell_id,)) if cell_id is not None else ("", ())
        rows = self._dicts(f"SELECT {cols} FROM evaluations {where} ORDER BY cell_id, idx", args)
        for r in rows:
            for k in _JSON_EVAL:
                if k in r:
                    r[k] = json.loads(r[k])
            r["feasible"] = bool(r["feasible"])
        return rows

    def trial_counts(self, cell_ids: Iterable[int]) -> dict[int, int]:
        """``{cell_id: stored trials}`` of the cells that hold any."""
        ids = [int(c) for c in cell_ids]
        if not ids:
            return {}
        marks = ", ".join("?" * len(ids))
        return dict(self.conn.execute(
            f"SELECT cell_id, COUNT(*) FROM evaluations WHERE cell_id IN ({marks}) GROUP BY cell_id", ids).fetchall())

    def note_retry(self, run_id: int, unit: str, note: str) -> None:
        """Record that ``unit`` was rerun in invocation ``run_id`` because its worker was lost (``note``: how)."""
        with self.transaction():
            self.conn.execute("INSERT INTO retries VALUES (?, ?, ?, ?)", (int(run_id), unit, note, time.time()))

    def retries(self) -> list[dict[str, Any]]:
        """Every recorded rerun after a lost worker; empty for a store older than the table."""
        tables = {r[0] for r in self.conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if "retries" not in tables:
            return []
        return self._dicts("SELECT * FROM retries ORDER BY at")

    def progress(self, cell_ids: Iterable[int]) -> tuple[int, float | None]:
        """(number of stored evaluations, best feasible reduction) over the cells."""
        ids = [int(c) for c in cell_ids]
        if not ids:
            return 0, None
        marks = ", ".join("?" * len(ids))
        n, best = self.conn.execute(
            f"SELECT COUNT(*), MAX(CASE WHEN feasible THEN reduction END) FROM evaluations WHERE cell_id IN ({marks})",
            ids,
        ).fetchone()
        return int(n), best

    def _dicts(self, sql: str, args: Sequence[Any] = ()) -> list[dict[str, Any]]:
        cur = self.conn.execute(sql, args)
        names = [d[0] for d in cur.description]
        return [dict(zip(names, r)) for r in cur.fetchall()]


class _Transaction:
    def __init__(self, conn: sqlite3.Connection, path: Path) -> None:
        self.conn = conn
        self.path = path

    def __enter__(self) -> sqlite3.Connection:
        try:
            self.conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise StoreWriteError(f"cannot write {self.path}: {exc}") from None
        return self.conn

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            try:
                self.conn.execute("COMMIT")
                return
            except sqlite3.OperationalError as commit_exc:
                exc_type, exc = type(commit_exc), commit_exc
        if self.conn.in_transaction:
            self.conn.execute("ROLLBACK")
        if isinstance(exc, sqlite3.OperationalError):
            raise StoreWriteError(f"cannot write {self.path}: {exc}") from None


def _open_error(path: Path, exc: sqlite3.Error) -> StoreError:
    folder = path.parent
    cause = str(exc)
    if not os.access(folder, os.W_OK):
        cause += f" (the folder {folder} is not writable)"
    return StoreWriteError(f"cannot open {path} for writing: {cause}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _check_header(path: Path) -> None:
    with open(path, "rb") as f:
        head = f.read(len(_SQLITE_MAGIC))
    if head != _SQLITE_MAGIC:
        raise StoreError(
            f"{path} is not an SQLite file (it does not start with the SQLite header), so it is not an exo_gym "
            "benchmark store; it was left untouched. Move it away or choose another --out folder."
        )
