"""One ``exo-gym bench`` per results folder: an exclusive ``fcntl.flock`` on ``DIR/.exo-gym-bench.lock``.

The lock file holds the owner's pid, so a second bench invocation can say who is using the folder. The kernel
releases the lock when the owner exits, however it exits (SIGKILL included); the file stays behind.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .store import StoreError, StoreWriteError

__all__ = ["LOCK_NAME", "BenchLockedError", "bench_lock"]

LOCK_NAME = ".exo-gym-bench.lock"


class BenchLockedError(StoreError):
    """Another bench invocation holds the folder's lock."""


@contextmanager
def bench_lock(folder: str | os.PathLike[str]) -> Iterator[Path]:
    """Hold ``folder``'s bench lock for the ``with`` block; yields the lock file's path.

    :raises BenchLockedError: another process holds it ("another exo-gym bench is using DIR (pid N)")
    :raises StoreWriteError: the lock file cannot be created (read-only folder, ...)
    """
    folder = Path(folder)
    path = folder / LOCK_NAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)  # not inherited by child processes
    except OSError as exc:
        raise StoreWriteError(f"cannot create the lock file {path}: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            pid = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
            raise BenchLockedError(f"another exo-gym bench is using {folder} (pid {pid})") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield path
    finally:
        os.close(fd)  # releases the lock
