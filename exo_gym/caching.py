"""Everything exo_gym caches, in one place: the cache folder, numba's compiled kernels, the disk store of
nominal gaits, and the in-process memos.

**Folder.** ``$EXO_GYM_CACHE``, else ``$XDG_CACHE_HOME/exo_gym``, else ``~/.cache/exo_gym``
(:func:`user_cache_dir`): nominal gaits as ``gait-*.npz`` (:class:`ArrayStore`), compiled kernels in
``numba/<fingerprint>/`` (or in ``$NUMBA_CACHE_DIR/<fingerprint>/`` when the user set it). Moving or
deleting the folder is always safe: everything in it is recomputed.

**Kernels.** numba invalidates a cached kernel only when its own source file changes, and it compiles
other modules' integers (the layouts' offsets) and functions into it (its documented cache limits). The
fingerprint (:func:`kernel_fingerprint`: a hash of every source file of the :mod:`exo_gym.kernels`
package, found by walking it, and of numba's version) names the folder, so changed kernel sources never
load code compiled from the old ones. numba's own default would write into the installed package's
``__pycache__``, which outlives a ``pip uninstall`` and then shadows the next install, so the package
never caches there: when no folder of ours is writable, kernels are compiled in every process instead,
with one :class:`CacheWarning`. :func:`configure_numba_cache` runs when :mod:`exo_gym` is imported,
before any kernel is decorated (the kernels cache when ``numba.config.CACHE_DIR`` is set).

numba trusts its cache files: a truncated or garbled index raises ``EOFError`` / ``UnpicklingError`` in
every later process, and garbled machine code can kill it (SIGILL). So the folder carries a manifest
(``manifest.json``: each file's size, SHA-256 and inode), written atomically when a process that cached
there exits (:meth:`KernelCache.record`) and merged with what other processes wrote, under a lock
(``<fingerprint>.lock``). Before numba may read the folder, :func:`prepare_kernel_cache` checks it
against the manifest (hashing it: 13 ms for 5 MB here); a folder that does not match (a damaged,
missing, unexpected or unreadable file, a missing, unreadable or malformed manifest, a folder that is
a file) is moved aside to ``<fingerprint>.damaged-<n>`` (kept for inspection, never deleted) with one
:class:`CacheWarning`, and the kernels are compiled afresh. Processes using the folder hold a shared
lock on ``<fingerprint>.users`` for their lifetime; a check that cannot take it exclusively knows that
others are writing, and then trusts the files they are adding (numba writes each file whole, by a
rename) instead of calling them unexpected. Files of a process killed before it recorded them are
unexpected to the next process that finds itself alone: that one rebuilds the cache.

**Gaits.** :class:`ArrayStore` keeps float64 arrays per key, one ``.npz`` each, checksummed over
content and key and written atomically; an entry that is missing, unreadable, not a regular file (a
FIFO is refused without being opened for a blocking read), of the wrong shapes or whose checksum does
not match is ignored (the caller recomputes and overwrites it).

**Memos.** Every in-process memo is a :class:`Memo`, registered by name, so :func:`clear_memos` empties
them all (after changing something a memo cannot see, or to measure a cold start): the nominal gait of
a task (:func:`exo_gym.gait.nominal_gait`) and the passive trial of a task
(:func:`exo_gym.trial.passive_trial`). Keys are hashable descriptions of everything the value depends
on; values are returned as stored, so a memo holds immutable results or the caller copies.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import json
import os
import stat
import tempfile
import warnings
from collections.abc import Callable, Hashable, Iterator, Mapping
from pathlib import Path
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError, ExoGymWarning

try:
    import fcntl
except ImportError:  # not POSIX: no locks, so every check assumes other processes may be writing
    fcntl = None

__all__ = [
    "ArrayStore",
    "CacheWarning",
    "KernelCache",
    "Memo",
    "clear_memos",
    "configure_numba_cache",
    "inspect_kernel_cache",
    "kernel_cache_dir",
    "kernel_fingerprint",
    "memos",
    "numba_cache_dir",
    "prepare_kernel_cache",
    "record_kernel_cache",
    "user_cache_dir",
    "writable_dir",
]

#: The compiled core; its source files (every ``*.py`` under it) key the kernel cache.
KERNELS = Path(__file__).resolve().parent / "kernels"
#: The kernel cache folder's manifest (the one file in it that is not numba's).
MANIFEST = "manifest.json"


class CacheWarning(ExoGymWarning):
    """A cache folder or entry is not usable; exo_gym goes on without it (or with a fresh one)."""


def _warn(message: str) -> None:
    warnings.warn(f"exo_gym: {message}", CacheWarning, stacklevel=3)


# ---------------------------------------------------------------------------------------------------
# the folder


def user_cache_dir() -> Path | None:
    """exo_gym's cache folder (it need not exist yet); None when there is no home folder to put it in."""
    env = os.environ.get("EXO_GYM_CACHE")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME")
    if not base:
        home = os.path.expanduser("~")
        if home.startswith("~"):  # no HOME and no password-database entry
            return None
        base = os.path.join(home, ".cache")
    return Path(base) / "exo_gym"


def writable_dir(path: Path | None) -> bool:
    """Create ``path`` if needed and check that a file can be written in it."""
    if path is None:
        return False
    try:
        path.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except (OSError, ValueError):  # ValueError: an embedded NUL byte
        return False
    return True


def _atomic_write(path: Path, write: Callable[[object], None]) -> None:
    """``write(file)`` into a temporary file in ``path``'s folder, fsync, rename; no temporary left on failure."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}-", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


# ---------------------------------------------------------------------------------------------------
# numba's kernel cache


def numba_cache_dir() -> Path | None:
    """Folder of numba's kernel cache: ``$NUMBA_CACHE_DIR`` if set, else ``numba/`` in :func:`user_cache_dir`."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env)
    base = user_cache_dir()
    return None if base is None else base / "numba"


def _numba_version() -> str:
    import numba

    return numba.__version__


def kernel_fingerprint(package: Path = KERNELS) -> str:
    """12 hex digits of the SHA-256 of numba's version and every ``*.py`` under ``package`` (path order)."""
    digest = hashlib.sha256(f"numba {_numba_version()}".encode() + b"\0")
    for f in sorted(package.rglob("*.py")):
        digest.update(f.relative_to(package).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


def kernel_cache_dir() -> Path | None:
    """Where this version of the kernels is cached: :func:`numba_cache_dir` / :func:`kernel_fingerprint`."""
    base = numba_cache_dir()
    return None if base is None else base / kernel_fingerprint()


def _file_digest(path: Path) -> tuple[int, str, int]:
    """(size, SHA-256, inode) of a regular file, read without following a link or blocking on a FIFO."""
    fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOFOLLOW", 0))
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise OSError(f"{path.name} is not a regular file")
    with os.fdopen(fd, "rb") as f:
        digest = hashlib.sha256()
        for chunk in iter(lambda: f.read(1 << 20), b""):
            digest.update(chunk)
        return st.st_size, digest.hexdigest(), st.st_ino


def _cache_files(folder: Path) -> Iterator[tuple[str, os.stat_result]]:
    """(path relative to ``folder``, lstat) of every entry under it but folders and the manifest.

    An entry that vanishes between the listing and its ``lstat`` (a temporary another process renamed into
    place meanwhile: numba's ``*.tmp.*``, the manifest's) is not there, not an error."""
    for parent, dirs, files in os.walk(folder):
        for name in files + [d for d in dirs if os.path.islink(os.path.join(parent, d))]:
            path = Path(parent, name)
            rel = path.relative_to(folder).as_posix()
            if rel == MANIFEST:
                continue
            try:
                st = path.lstat()
            except FileNotFoundError:
                continue
            yield rel, st


def _read_manifest(folder: Path) -> dict[str, list] | None:
    """The manifest's ``{relative path: [size, sha256, inode]}``; None when there is none (a fresh folder).

    :raises ValueError: when it is unreadable, not a regular file or malformed
    """
    path = folder / MANIFEST
    try:
        st = path.lstat()
    except FileNotFoundError:
        return None
    if not stat.S_ISREG(st.st_mode):
        raise ArgumentError("the manifest is not a regular file")
    try:
        data = json.loads(path.read_bytes())
        files = data["files"]
        ok = data["numba"] == _numba_version() and all(
            isinstance(k, str) and not k.startswith("/") and ".." not in k.split("/")
            and isinstance(v, list) and len(v) == 3 for k, v in files.items()
        )
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
        raise ArgumentError(f"the manifest is unreadable ({type(e).__name__})") from e
    if not ok:
        raise ArgumentError("the manifest is malformed")
    return files


def inspect_kernel_cache(folder: Path, alone: bool = True) -> str | None:
    """Why numba must not read ``folder`` (a sentence), or None when it may (it is absent, or matches its manifest).

    :param alone: no other process is writing into the folder; when False, files that are not in the
        manifest (or were replaced since it was written) are being added by those processes and are trusted
    """
    try:
        st = folder.lstat()
    except FileNotFoundError:
        return None
    if not stat.S_ISDIR(st.st_mode):
        return "it is not a folder"
    try:
        manifest = _read_manifest(folder)
        present = dict(_cache_files(folder))
    except (OSError, ValueError) as e:
        return str(e)
    if manifest is None:
        if present and alone:
            return f"{len(present)} files and no manifest (a compile that did not finish)"
        manifest = {}
    for rel, (size, digest, inode) in manifest.items():
        if rel not in present:
            return f"{rel} is missing"
        if not stat.S_ISREG(present[rel].st_mode):
            return f"{rel} is not a regular file"
        if present[rel].st_ino != inode and not alone:
            continue  # rewritten (renamed over) by a process that is caching now
        try:
            now = _file_digest(folder / rel)
        except OSError as e:
            return f"{rel} is unreadable ({e})"
        if now[:2] != (size, digest):
            return f"{rel} does not match the manifest (damaged)"
    for rel, st_file in present.items():
        if rel in manifest:
            continue
        if not stat.S_ISREG(st_file.st_mode):
            return f"{rel} is not a regular file"
        if alone:
            return f"{rel} is not in the manifest (a compile that did not finish)"
    return None


def _set_aside(folder: Path) -> Path:
    """Rename ``folder`` to the first free ``<name>.damaged-<n>`` beside it; returns the new path."""
    n = 1
    while True:
        target = folder.with_name(f"{folder.name}.damaged-{n}")
        try:
            if target.exists() or target.is_symlink():
                raise FileExistsError(target)
            os.rename(folder, target)
            return target
        except FileExistsError:
            n += 1


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    """An exclusive lock on ``path`` (created if needed), held inside the block."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


class KernelCache:
    """A process's use of a kernel cache folder (from :func:`prepare_kernel_cache`): it holds a shared lock
    on ``<folder>.users`` until :meth:`~exo_gym.caching.KernelCache.close`, and remembers what the folder held when it was checked."""

    def __init__(self, folder: Path, users: int, seen: dict[str, int]) -> None:
        self.folder, self._users, self._seen = folder, users, seen

    def __repr__(self) -> str:
        return f"KernelCache({str(self.folder)!r})"

    def record(self) -> None:
        """Merge the files added to the folder since it was checked into its manifest (atomically, under the
        folder's lock, so concurrent processes lose no entry). A file present at the check and unchanged
        since, or changed in place (not by numba, which replaces its files by a rename), keeps its entry,
        so damage done meanwhile is still found by the next check."""
        folder = self.folder
        with contextlib.suppress(OSError), _locked(folder.with_name(folder.name + ".lock")):
            if folder.is_symlink() or not folder.is_dir():
                return
            try:
                files = _read_manifest(folder) or {}
            except ValueError:
                return  # the next check moves the folder aside; never launder a bad manifest
            changed = False
            for rel, st in _cache_files(folder):
                if ".tmp." in rel or not stat.S_ISREG(st.st_mode):
                    continue  # numba's half-written temporaries; anything odd is the next check's
                if rel in files and self._seen.get(rel) == st.st_ino:
                    continue  # the file checked at the start, unchanged or changed in place (numba renames)
                try:
                    files[rel] = list(_file_digest(folder / rel))
                except OSError:
                    continue
                changed = True
            if changed or not (folder / MANIFEST).exists():
                blob = json.dumps({"numba": _numba_version(), "files": files}, indent=0, sort_keys=True).encode()
                _atomic_write(folder / MANIFEST, lambda f: f.write(blob))

    def close(self) -> None:
        """Release the shared lock (others checking the folder then know this process is done with it)."""
        if self._users >= 0:
            os.close(self._users)
            self._users = -1


def prepare_kernel_cache(folder: Path) -> KernelCache | None:
    """Make ``folder`` safe for numba to read and write: check it (:func:`inspect_kernel_cache`, trusting
    files being added by live processes), move it aside with one :class:`CacheWarning` if it fails,
    create it, and take a shared lock on it. None (after one :class:`CacheWarning`) when it is not writable."""
    if not writable_dir(folder.parent):
        _warn(f"numba's cache folder {folder} is not writable; compiled kernels are not cached "
              "(set EXO_GYM_CACHE or NUMBA_CACHE_DIR to a writable folder)")
        return None
    try:
        users = os.open(folder.with_name(folder.name + ".users"), os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
        _warn(f"numba's cache folder {folder}: no lock file ({e}); compiled kernels are not cached")
        return None
    try:
        with _locked(folder.with_name(folder.name + ".lock")):
            try:
                if fcntl is None:
                    raise BlockingIOError
                fcntl.flock(users, fcntl.LOCK_EX | fcntl.LOCK_NB)
                alone = True
            except BlockingIOError:
                alone = False
            problem = inspect_kernel_cache(folder, alone)
            if problem is not None:
                aside = _set_aside(folder)
                _warn(f"numba's cache folder {folder} is damaged ({problem}); moved aside to {aside}, "
                      "the kernels are compiled afresh")
            if fcntl is not None:
                fcntl.flock(users, fcntl.LOCK_SH)  # from LOCK_EX when alone: others may join from here on
            if not writable_dir(folder):
                raise OSError("not a writable folder")
            seen = {rel: st.st_ino for rel, st in _cache_files(folder)}
    except OSError as e:  # no locks on this file system, a folder that cannot be moved or created...
        os.close(users)
        _warn(f"numba's cache folder {folder}: {e}; compiled kernels are not cached")
        return None
    return KernelCache(folder, users, seen)


#: This process's kernel cache (set by :func:`configure_numba_cache`), recorded when the process exits.
_ACTIVE: KernelCache | None = None


def configure_numba_cache() -> bool:
    """Point numba's cache at :func:`kernel_cache_dir`, checked by :func:`prepare_kernel_cache`; call
    before any ``@njit(cache=True)`` is decorated (numba picks a function's cache folder then, trying
    ``numba.config.CACHE_DIR`` first). Returns whether the kernels are cached; when not,
    ``numba.config.CACHE_DIR`` is empty, so the kernels are not cached and numba never falls back to
    the package folder."""
    from numba.core import config

    global _ACTIVE
    if _ACTIVE is not None:
        _ACTIVE.close()
        _ACTIVE = None
    path = kernel_cache_dir()
    if path is None:
        _warn("numba's cache folder (no home folder) is not writable; compiled kernels are not cached "
              "(set EXO_GYM_CACHE or NUMBA_CACHE_DIR to a writable folder)")
    else:
        _ACTIVE = prepare_kernel_cache(path)
    config.CACHE_DIR = str(path) if _ACTIVE is not None else ""
    return _ACTIVE is not None


def record_kernel_cache() -> None:
    """Merge what this process compiled into its kernel cache's manifest now (it is also done at exit): a
    process that is killed later (a benchmark's worker) then leaves no unrecorded file for the next check to
    take for an unfinished compile."""
    if _ACTIVE is not None:
        _ACTIVE.record()


atexit.register(record_kernel_cache)


# ---------------------------------------------------------------------------------------------------
# the disk store of arrays (nominal gaits)


def _checksum(key: str, arrays: list[NDArray[np.float64]]) -> str:
    h = hashlib.sha256(key.encode())
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


class ArrayStore:
    """Named float64 arrays per key on disk, ``<prefix>-<key>.npz`` in :func:`user_cache_dir`.

    :param prefix: the files' name prefix (``"gait"``)
    :param fields: each array's name and shape, in checksum order
    """

    def __init__(self, prefix: str, fields: Mapping[str, tuple[int, ...]]) -> None:
        self.prefix, self.fields = prefix, dict(fields)
        self._warned: set[str] = set()

    def _warn_once(self, where: object, why: str) -> None:
        if str(where) not in self._warned:
            self._warned.add(str(where))
            _warn(f"{self.prefix} cache {where}: {why}")

    def path(self, key: str) -> Path | None:
        """Where ``key``'s entry lives; None (after one warning per folder) when there is no writable folder."""
        folder = user_cache_dir()
        if not writable_dir(folder):
            self._warn_once(folder, f"not a writable folder; {self.prefix}s are cached in memory only")
            return None
        return folder / f"{self.prefix}-{key}.npz"

    def load(self, key: str) -> dict[str, NDArray[np.float64]] | None:
        """The arrays of ``key``; None when the entry is missing, not a regular file, unreadable, of the
        wrong fields, shapes or dtype, or its checksum does not match."""
        path = self.path(key)
        if path is None:
            return None
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)  # a FIFO opens without a writer, and is refused
        except OSError:
            return None
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            self._warn_once(path, "not a regular file; ignored and recomputed")
            return None
        with os.fdopen(fd, "rb") as f:
            try:
                with np.load(f, allow_pickle=False) as d:
                    arrays = {name: d[name] for name in self.fields}
                    digest = str(d["checksum"])
            except Exception:  # truncated, empty or foreign files raise EOFError, BadZipFile, KeyError, ValueError...
                return None
        for name, shape in self.fields.items():
            if arrays[name].shape != shape or arrays[name].dtype != np.float64:
                return None
        if digest != _checksum(key, list(arrays.values())):
            return None
        return arrays

    def save(self, key: str, arrays: Mapping[str, NDArray[np.float64]]) -> None:
        """Write ``key``'s entry atomically (a failure warns once per folder and leaves no temporary)."""
        path = self.path(key)
        if path is None:
            return
        values = [np.asarray(arrays[name], dtype=np.float64) for name in self.fields]
        blob = dict(zip(self.fields, values), checksum=_checksum(key, values))
        try:
            _atomic_write(path, lambda f: np.savez(f, **blob))
        except OSError as e:
            self._warn_once(path.parent, f"cannot write ({e}); {self.prefix}s are cached in memory only")


# ---------------------------------------------------------------------------------------------------
# in-process memos

V = TypeVar("V")

_REGISTRY: dict[str, Memo] = {}


class Memo(Generic[V]):
    """Values by key, computed once per process; a mapping (``in``, ``[]``, ``len``, ``clear``).

    :param name: what it holds, unique in the package (``memos()`` lists them)
    """

    def __init__(self, name: str) -> None:
        if name in _REGISTRY:
            raise ArgumentError(f"a memo named {name!r} exists already")
        self.name = name
        self._values: dict[Hashable, V] = {}
        _REGISTRY[name] = self

    def get(self, key: Hashable, compute: Callable[[], V]) -> V:
        """The value of ``key``, computed by ``compute()`` the first time (an exception stores nothing)."""
        if key not in self._values:
            self._values[key] = compute()
        return self._values[key]

    def __contains__(self, key: object) -> bool:
        return key in self._values

    def __getitem__(self, key: Hashable) -> V:
        return self._values[key]

    def __setitem__(self, key: Hashable, value: V) -> None:
        self._values[key] = value

    def __len__(self) -> int:
        return len(self._values)

    def clear(self) -> None:
        self._values.clear()

    def __repr__(self) -> str:
        return f"Memo({self.name!r}, {len(self)} entries)"


def memos() -> dict[str, Memo]:
    """Every memo of the package by name (a copy of the registry)."""
    return dict(_REGISTRY)


def clear_memos() -> None:
    """Empty every memo (the disk caches stay: delete :func:`user_cache_dir` to drop them)."""
    for memo in _REGISTRY.values():
        memo.clear()
