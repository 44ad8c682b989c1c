"""The benchmark's embedded store: one SQLite file (stdlib :mod:`sqlite3`, WAL mode) per results folder.

Tables (``SCHEMA_VERSION`` 2; every track's units in one table, every trial in one table):

``meta(key, value)``
    ``schema = "exo_gym.benchmark"``, ``schema_version``, ``created`` (and ``upgraded_from`` in a store that
    :mod:`.store_upgrade` copied from an older one): the marker that tells this store from any other SQLite
    file (a file without it is refused, never overwritten).
``invocations(invocation_id, started, finished, status, command, preset, config, versions, env_spec, git_commit, host, python, pid, workers)``
    one row per ``exo-gym bench`` invocation: JSON config (the units' settings), package versions, the env's
    registered spec, the git commit of the checkout (if any), the owner process. ``status`` is ``running``,
    ``done``, ``incomplete`` or ``interrupted`` (SIGINT/SIGTERM; a ``running`` row whose process is gone
    reads as ``interrupted`` and is marked so by the next bench invocation). ``workers``: the worker processes (or Dask
    threads) the invocation ran its units on.
``units(unit_id, track, key, phase, kind, method, strategy, seed, task, budget, spec, status, error, result, provenance, wall_time, invocation_id)``
    one row per unit of work of any track, ``key`` unique. ``track`` is ``optimisers``, ``hil`` or
    ``transfer``; ``kind`` is ``cell`` (an optimiser or hil run: ``method`` is its agent, ``spec`` its
    ``agent_kwargs``, ``env_kwargs``, ``env_id``, ``budget`` its trials, which may grow on resume) or a transfer
    unit's kind (``optimum``, ``oneset``, ``context``, ``eval``, ``adapt``: ``spec`` is all its worker needs,
    ``result`` its JSON outcome). ``status`` is ``pending``, ``done``, ``failed`` or ``interrupted``.
``trials(...)``
    the columns of :data:`TRIAL_COLUMNS`; one row per trial of a unit, committed as soon as the trial ends; primary key ``(unit_id, idx)``, so a
    trial can never be stored twice. ``params`` (physical values by name), ``action`` and ``info`` (the env's
    whole info dict) are JSON. A cost that was not measured (the trial fell) and a metabolic cost that was
    not measured (``info["metabolic_cost"] == -1.0``) are NULL. A cell's trials carry their agent, strategy,
    seed, parameters and timings; a transfer unit's their ``task`` and ``walks`` (the walks a trial took:
    one per task it walked).
``unit_spans(unit_id, invocation_id, started, finished)``
    when a unit ran in an invocation (epoch seconds, in its worker), one row per unit and invocation that
    returned (the optimiser and hil tracks record them, for their cells).
``retries(invocation_id, unit, note, at)``
    one row per unit (by key) rerun because its worker was lost (SIGKILL, out of memory), saying how
    (:mod:`.executor`).

A store of an older schema version is refused with a message naming the command that copies it into a new
one (``exo-gym store upgrade OLD NEW``, :mod:`.store_upgrade`); the old file is never changed.

A store is checked whole when it is opened, before anything is written to it: the marker, the version,
SQLite's integrity check, and every table and column (:meth:`Store._check_tables`); a damaged one is
refused with :class:`StoreError` and left byte-identical.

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
    "TRIAL_COLUMNS",
    "UPGRADABLE",
    "NoStoreError",
    "Store",
    "StoreError",
    "StoreWriteError",
    "cell_key",
    "store_file",
]

SCHEMA = "exo_gym.benchmark"
SCHEMA_VERSION = 2
#: Older schema versions that :mod:`.store_upgrade` copies into this one.
UPGRADABLE = frozenset({"1"})
#: The store's file name inside a results folder.
DB_NAME = "results.sqlite"
_SQLITE_MAGIC = b"SQLite format 3\x00"
_FILE_SUFFIXES = (".sqlite", ".sqlite3", ".db")

_TABLES = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS invocations (
    invocation_id INTEGER PRIMARY KEY AUTOINCREMENT,
    started REAL NOT NULL, finished REAL, status TEXT NOT NULL,
    command TEXT, preset TEXT, config TEXT, versions TEXT, env_spec TEXT, git_commit TEXT, host TEXT, python TEXT,
    pid INTEGER, workers INTEGER
);
CREATE TABLE IF NOT EXISTS units (
    unit_id INTEGER PRIMARY KEY AUTOINCREMENT,
    track TEXT NOT NULL, key TEXT NOT NULL UNIQUE, phase INTEGER NOT NULL, kind TEXT NOT NULL,
    method TEXT NOT NULL, strategy TEXT NOT NULL, seed INTEGER NOT NULL, task TEXT, budget INTEGER,
    spec TEXT NOT NULL, status TEXT NOT NULL, error TEXT, result TEXT, provenance TEXT, wall_time REAL,
    invocation_id INTEGER
);
CREATE TABLE IF NOT EXISTS trials (
    unit_id INTEGER NOT NULL REFERENCES units (unit_id),
    idx INTEGER NOT NULL,
    agent TEXT, agent_version TEXT, strategy TEXT, seed INTEGER, batch INTEGER, task TEXT,
    action TEXT NOT NULL, params TEXT,
    reward REAL NOT NULL, best_reward REAL, cost REAL, reduction REAL, feasible INTEGER NOT NULL, reason TEXT,
    metabolic_cost REAL, passive_metabolic_cost REAL, walks INTEGER NOT NULL DEFAULT 1,
    eval_time REAL, agent_time REAL, wall_clock REAL, invocation_id INTEGER, info TEXT NOT NULL,
    PRIMARY KEY (unit_id, idx)
);
CREATE TABLE IF NOT EXISTS unit_spans (
    unit_id INTEGER NOT NULL REFERENCES units (unit_id), invocation_id INTEGER NOT NULL,
    started REAL NOT NULL, finished REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS retries (
    invocation_id INTEGER NOT NULL, unit TEXT NOT NULL, note TEXT NOT NULL, at REAL NOT NULL
);
"""


def _columns(ddl: str) -> dict[str, list[str]]:
    """``{table: column names in order}`` of ``CREATE TABLE`` statements."""
    conn = sqlite3.connect(":memory:")
    try:
        conn.executescript(ddl)
        tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")
                  if not r[0].startswith("sqlite_")]
        return {t: [r[1] for r in conn.execute(f"PRAGMA table_info({t})")] for t in tables}
    finally:
        conn.close()

#: The columns of the ``trials`` table, in order.
TRIAL_COLUMNS = tuple(_columns(_TABLES)["trials"])
_JSON_TRIAL = ("action", "params", "info")
#: The JSON columns of the ``units`` table.
_JSON_UNIT = ("spec", "result", "provenance")
#: The keys of a cell's ``spec``.
_CELL_SPEC = ("agent_kwargs", "env_kwargs", "env_id")


class StoreError(ExoGymError, RuntimeError):
    """The file is not a readable exo_gym benchmark store (foreign, corrupt, or of another schema version).

    The file is left exactly as it was."""


class NoStoreError(StoreError, FileNotFoundError):
    """There is no store at that path (no bench has written the folder yet)."""


class StoreWriteError(StoreError):
    """SQLite refused a write (disk full, read-only file or folder, locked too long); the message names the file
    and the cause. The transaction was rolled back, so the store stays consistent."""


def cell_key(agent: str, strategy: str | int, seed: int) -> str:
    """The ``units.key`` of an optimiser or hil cell: ``cell|AGENT|sSTRATEGY|seedSEED``."""
    return f"cell|{agent}|s{strategy}|seed{int(seed)}"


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
        # is right when no WAL content is pending (a bench invocation that ended closes its WAL into the file).
        wal = self.path.with_name(self.path.name + "-wal")
        if wal.exists() and wal.stat().st_size > 0:
            raise StoreError(
                f"{self.path}: its last trials are still in {wal.name} (the bench invocation was killed), which SQLite "
                f"cannot read in the read-only folder {self.path.parent}: copy the folder somewhere writable and read that"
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
                f"reads version {SCHEMA_VERSION}; it was left untouched"
                + (f". Copy it into a version-{SCHEMA_VERSION} store with `exo-gym store upgrade "
                   f"{self.path.parent if self.path.name == DB_NAME else self.path} NEW_FOLDER`"
                   if meta.get("schema_version") in UPGRADABLE else "")
            )
        bad = self.conn.execute("PRAGMA quick_check").fetchone()[0]
        if bad != "ok":
            raise StoreError(f"{self.path} fails SQLite's integrity check ({bad}); it was left untouched.")
        self._check_tables(tables, meta)

    def _check_tables(self, tables: set[str], meta: Mapping[str, str]) -> None:
        """Every table and column of the schema is there.

        :raises StoreError: a table or column is missing
        """
        for table, columns in _columns(_TABLES).items():
            if table not in tables:
                raise StoreError(f"{self.path} is a damaged benchmark store: its table {table!r} is missing; it was "
                                 "left untouched (restore it from a copy, or choose another --out folder).")
            have = {r[1] for r in self.conn.execute(f"PRAGMA table_info({table})")}
            missing = [c for c in columns if c not in have]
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

    def meta(self) -> dict[str, str]:
        """The ``meta`` table as ``{key: value}``."""
        return dict(self.conn.execute("SELECT key, value FROM meta"))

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

    # -- invocations ----------------------------------------------------------------------------------
    def start_invocation(self, *, command: str, preset: str | None, config: Mapping[str, Any],
                         versions: Mapping[str, Any], env_spec: Mapping[str, Any], git_commit: str | None, host: str,
                         python: str) -> int:
        with self.transaction():
            cur = self.conn.execute(
                "INSERT INTO invocations (started, status, command, preset, config, versions, env_spec, git_commit, "
                "host, python, pid) VALUES (?, 'running', ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (time.time(), command, preset, dumps(config), dumps(versions), dumps(env_spec), git_commit, host,
                 python, os.getpid()),
            )
            return int(cur.lastrowid)

    def finish_invocation(self, invocation_id: int, status: str) -> None:
        with self.transaction():
            self.conn.execute("UPDATE invocations SET finished = ?, status = ? WHERE invocation_id = ?",
                              (time.time(), status, invocation_id))

    def set_invocation_workers(self, invocation_id: int, workers: int) -> None:
        """Record how many workers (processes or Dask threads) the invocation runs its units on."""
        with self.transaction():
            self.conn.execute("UPDATE invocations SET workers = ? WHERE invocation_id = ?",
                              (int(workers), invocation_id))

    def mark_stale_invocations(self) -> int:
        """Mark every ``running`` invocation ``interrupted`` (call it holding the folder's bench lock, when no
        other bench can be running); returns how many were marked."""
        with self.transaction():
            return self.conn.execute(
                "UPDATE invocations SET status = 'interrupted' WHERE status = 'running'").rowcount

    def invocations(self) -> list[dict[str, Any]]:
        """The invocations; a ``running`` one whose process is gone (this host) reads as ``interrupted``."""
        rows = self._dicts("SELECT * FROM invocations ORDER BY invocation_id")
        here = socket.gethostname()
        for r in rows:
            for k in ("config", "versions", "env_spec"):
                r[k] = json.loads(r[k]) if r[k] else None
            if r["status"] == "running" and r.get("pid") and r["host"] == here and not _alive(int(r["pid"])):
                r["status"] = "interrupted"
        return rows

    # -- units ----------------------------------------------------------------------------------------
    def ensure_unit(self, *, track: str, key: str, phase: int, kind: str, method: str, strategy: str, seed: int,
                    task: str | None, spec: Mapping[str, Any], invocation_id: int | None) -> int:
        """The id of the unit ``key``, creating it if new.

        :raises ArgumentError: the key exists with another spec
        """
        text = dumps(dict(spec), sort_keys=True)
        with self.transaction():
            row = self.conn.execute("SELECT unit_id, spec FROM units WHERE key = ?", (key,)).fetchone()
            if row is None:
                cur = self.conn.execute(
                    "INSERT INTO units (track, key, phase, kind, method, strategy, seed, task, spec, status, "
                    "invocation_id) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'pending', ?)",
                    (track, key, int(phase), kind, method, str(strategy), int(seed), task, text, invocation_id))
                return int(cur.lastrowid)
            if row[1] != text:
                raise ArgumentError(f"{self.path} holds unit {key!r} with other settings ({row[1]}; now "
                                    f"{text}): use another --out folder to compare settings")
            return int(row[0])

    def finish_unit(self, unit_id: int, status: str, result: Any, error: str | None, wall_time: float) -> None:
        """Record a unit's outcome (``result`` stored as JSON) and add ``wall_time`` [s] to its run time."""
        with self.transaction():
            self.conn.execute("UPDATE units SET status = ?, result = ?, error = ?, "
                              "wall_time = COALESCE(wall_time, 0) + ? WHERE unit_id = ?",
                              (status, None if result is None else dumps(result), error, wall_time, unit_id))

    def units(self, *, track: str | None = None, kind: str | None = None) -> list[dict[str, Any]]:
        """The units (of one track, or of one kind), JSON columns decoded, in creation order."""
        where = [f"{c} = ?" for c, v in (("track", track), ("kind", kind)) if v is not None]
        args = [v for v in (track, kind) if v is not None]
        rows = self._dicts("SELECT * FROM units" + (" WHERE " + " AND ".join(where) if where else "")
                           + " ORDER BY unit_id", args)
        for r in rows:
            for k in _JSON_UNIT:
                r[k] = json.loads(r[k]) if r[k] else None
        return rows

    def has_units(self, track: str) -> bool:
        """Whether the store holds units of ``track``."""
        return self.conn.execute("SELECT 1 FROM units WHERE track = ? LIMIT 1", (track,)).fetchone() is not None

    # -- cells (the optimiser and hil tracks' units) --------------------------------------------------
    def ensure_cell(self, *, agent: str, strategy: str, seed: int, budget: int, agent_kwargs: Mapping[str, Any],
                    env_kwargs: Mapping[str, Any], env_id: str, invocation_id: int | None,
                    track: str = "optimisers") -> int:
        """The cell's id, creating it if new (see :meth:`ensure_cells`)."""
        return self.ensure_cells([dict(agent=agent, strategy=strategy, seed=seed, budget=budget,
                                       agent_kwargs=agent_kwargs, env_kwargs=env_kwargs, env_id=env_id)],
                                 invocation_id, track=track)[0]

    def ensure_cells(self, cells: Sequence[Mapping[str, Any]], invocation_id: int | None, *,
                     track: str = "optimisers") -> list[int]:
        """The cells' unit ids, creating new ones, all in one transaction (a refusal changes nothing).

        :param cells: dicts of ``agent, strategy, seed, budget, agent_kwargs, env_kwargs, env_id``
        :param track: ``optimisers`` or ``hil``

        An existing cell must have the same agent and env settings (its trials are replayed on resume),
        unless it holds no trial: then it takes the new settings. Its budget may grow, or shrink down to
        the trials it holds.

        :raises ArgumentError: a cell exists with other settings and holds trials, or holds more trials than
            the new budget
        """
        with self.transaction():
            return [self._ensure_cell(invocation_id=invocation_id, track=track, **c) for c in cells]

    def _ensure_cell(self, *, agent: str, strategy: str, seed: int, budget: int, agent_kwargs: Mapping[str, Any],
                     env_kwargs: Mapping[str, Any], env_id: str, invocation_id: int | None, track: str) -> int:
        spec = {"agent_kwargs": dict(agent_kwargs), "env_kwargs": dict(env_kwargs), "env_id": env_id}
        text = dumps(spec, sort_keys=True)
        key = cell_key(agent, strategy, seed)
        row = self.conn.execute("SELECT unit_id, spec, budget FROM units WHERE key = ?", (key,)).fetchone()
        if row is None:
            cur = self.conn.execute(
                "INSERT INTO units (track, key, phase, kind, method, strategy, seed, budget, spec, status, "
                "invocation_id) VALUES (?, ?, 1, 'cell', ?, ?, ?, ?, ?, 'pending', ?)",
                (track, key, agent, str(strategy), int(seed), int(budget), text, invocation_id),
            )
            return int(cur.lastrowid)
        unit_id, old_text, old_budget = row
        n = self.conn.execute("SELECT COUNT(*) FROM trials WHERE unit_id = ?", (unit_id,)).fetchone()[0]
        if old_text != text:
            old = json.loads(old_text)
            if n:
                raise ArgumentError(
                    f"{self.path} already holds {n} trials of agent {agent!r} strategy {strategy} seed {seed} with "
                    f"other settings (agent {dumps(old['agent_kwargs'], sort_keys=True)}, env {old['env_id']} "
                    f"{dumps(old['env_kwargs'], sort_keys=True)}; now agent {dumps(spec['agent_kwargs'], sort_keys=True)}, "
                    f"env {env_id} {dumps(spec['env_kwargs'], sort_keys=True)}): use another --out folder to compare "
                    "settings"
                )
            self.conn.execute(  # no trial to replay: the run is replaced
                "UPDATE units SET spec = ?, status = 'pending', error = NULL WHERE unit_id = ?", (text, unit_id),
            )
        if n > int(budget):
            raise ArgumentError(
                f"{self.path} already holds {n} trials of agent {agent!r} strategy {strategy} seed {seed}, more than "
                f"--budget {budget}: a smaller budget than the stored trials is refused (use --budget {n} or more, "
                "or another --out folder)"
            )
        if int(old_budget) != int(budget):
            self.conn.execute("UPDATE units SET budget = ? WHERE unit_id = ?", (int(budget), unit_id))
        return int(unit_id)

    def set_cell(self, unit_id: int, *, status: str, error: str | None = None,
                 provenance: Mapping[str, Any] | None = None, wall_time: float | None = None,
                 invocation_id: int | None = None) -> None:
        with self.transaction():
            self.conn.execute(
                "UPDATE units SET status = ?, error = ?, provenance = COALESCE(?, provenance), "
                "wall_time = COALESCE(wall_time, 0) + COALESCE(?, 0), invocation_id = COALESCE(?, invocation_id) "
                "WHERE unit_id = ?",
                (status, error, None if provenance is None else dumps(provenance), wall_time, invocation_id, unit_id),
            )

    def cells(self) -> list[dict[str, Any]]:
        """The cells (``units`` rows of kind ``cell``), by agent, strategy and seed; each with its ``agent``
        (the ``method`` column) and its spec's ``agent_kwargs``, ``env_kwargs`` and ``env_id`` as keys."""
        rows = self._dicts("SELECT * FROM units WHERE kind = 'cell' "
                           "ORDER BY method, CAST(strategy AS INTEGER), strategy, seed")
        for r in rows:
            for k in _JSON_UNIT:
                r[k] = json.loads(r[k]) if r[k] else None
            r["agent"] = r["method"]
            r.update({k: r["spec"][k] for k in _CELL_SPEC})
        return rows

    def add_unit_span(self, unit_id: int, invocation_id: int, started: float, finished: float) -> None:
        """Record that a unit ran from ``started`` to ``finished`` (epoch seconds) in invocation ``invocation_id``."""
        with self.transaction():
            self.conn.execute("INSERT INTO unit_spans VALUES (?, ?, ?, ?)",
                              (unit_id, invocation_id, float(started), float(finished)))

    def unit_spans(self) -> list[dict[str, Any]]:
        """Every recorded (unit_id, invocation_id, started, finished)."""
        return self._dicts("SELECT * FROM unit_spans ORDER BY invocation_id, started")

    # -- trials ---------------------------------------------------------------------------------------
    def add_trial(self, row: Mapping[str, Any], *, on_duplicate: str = "error") -> bool:
        """Commit one trial row (keys of :data:`TRIAL_COLUMNS`, at least ``unit_id``, ``idx``, ``action``,
        ``reward``, ``feasible``, ``info``; ``action``, ``params``, ``info`` as Python objects; a missing key is
        NULL, ``walks`` 1). Returns False if ``on_duplicate="ignore"`` and the (unit_id, idx) row was already there.

        :raises sqlite3.IntegrityError: the row exists and ``on_duplicate="error"``
        """
        cols = [c for c in TRIAL_COLUMNS if c in row]
        values = [dumps(row[c]) if c in _JSON_TRIAL and row[c] is not None else row[c] for c in cols]
        conflict = " ON CONFLICT (unit_id, idx) DO NOTHING" if on_duplicate == "ignore" else ""
        sql = f"INSERT INTO trials ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))}){conflict}"
        with self.transaction():
            cur = self.conn.execute(sql, values)
            return cur.rowcount == 1

    def add_agent_time(self, unit_id: int, indices: Sequence[int], seconds_each: float) -> None:
        """Add the agent's ``tell`` time, shared over the told trials, to their rows."""
        if not indices:
            return
        with self.transaction():
            self.conn.executemany(
                "UPDATE trials SET agent_time = COALESCE(agent_time, 0) + ? WHERE unit_id = ? AND idx = ?",
                [(float(seconds_each), unit_id, int(i)) for i in indices],
            )

    def trials(self, unit_id: int | None = None, *, with_info: bool = True) -> list[dict[str, Any]]:
        """Trial rows as dicts (JSON columns decoded), by unit then index."""
        cols = ", ".join(c for c in TRIAL_COLUMNS if with_info or c != "info")
        where, args = ("WHERE unit_id = ?", (unit_id,)) if unit_id is not None else ("", ())
        rows = self._dicts(f"SELECT {cols} FROM trials {where} ORDER BY unit_id, idx", args)
        for r in rows:
            for k in _JSON_TRIAL:
                if k in r and r[k] is not None:
                    r[k] = json.loads(r[k])
            r["feasible"] = bool(r["feasible"])
        return rows

    def trial_counts(self, unit_ids: Iterable[int]) -> dict[int, int]:
        """``{unit_id: stored trials}`` of the units that hold any."""
        ids = [int(c) for c in unit_ids]
        if not ids:
            return {}
        marks = ", ".join("?" * len(ids))
        return dict(self.conn.execute(
            f"SELECT unit_id, COUNT(*) FROM trials WHERE unit_id IN ({marks}) GROUP BY unit_id", ids).fetchall())

    def last_wall_clock(self, since: float, before: float = math.inf) -> float | None:
        """The latest ``wall_clock`` [epoch s] of the trials stored in ``[since, before)``, or None."""
        (t,) = self.conn.execute("SELECT MAX(wall_clock) FROM trials WHERE wall_clock >= ? AND wall_clock < ?",
                                 (float(since), float(before))).fetchone()
        return t

    def note_retry(self, invocation_id: int, unit: str, note: str) -> None:
        """Record that ``unit`` was rerun in invocation ``invocation_id`` because its worker was lost (``note``: how)."""
        with self.transaction():
            self.conn.execute("INSERT INTO retries VALUES (?, ?, ?, ?)", (int(invocation_id), unit, note, time.time()))

    def retries(self) -> list[dict[str, Any]]:
        """Every recorded rerun after a lost worker."""
        return self._dicts("SELECT * FROM retries ORDER BY at")

    def progress(self, unit_ids: Iterable[int]) -> tuple[int, float | None]:
        """(number of stored trials, best feasible reduction) over the units."""
        ids = [int(c) for c in unit_ids]
        if not ids:
            return 0, None
        marks = ", ".join("?" * len(ids))
        n, best = self.conn.execute(
            f"SELECT COUNT(*), MAX(CASE WHEN feasible THEN reduction END) FROM trials WHERE unit_id IN ({marks})",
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
