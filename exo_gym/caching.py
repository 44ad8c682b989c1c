"""Where exo_gym caches: its user cache folder and numba's compiled kernels.

Both live under one folder, ``$EXO_GYM_CACHE``, else ``$XDG_CACHE_HOME/exo_gym``, else
``~/.cache/exo_gym``: nominal gaits as ``gait-*.npz`` (:mod:`~exo_gym.gait`), compiled kernels in
``numba/<fingerprint>/`` (or in ``$NUMBA_CACHE_DIR/<fingerprint>/`` when the user set it).

numba invalidates a cached kernel only when its own source file changes, and it compiles other
modules' integers (the layouts' offsets) and functions into it (its documented cache limits), so an
edit of :mod:`exo_gym.kernels.layout` or of :mod:`exo_gym.dynamics` would leave stale machine code in
the cache. The fingerprint (:func:`kernel_fingerprint`, a hash of every kernel source file) names the
folder, so changed kernel sources never load code compiled from the old ones.

numba's own default would write into the installed package's ``__pycache__``, which outlives a
``pip uninstall`` and then shadows the next install, so the package never caches there: when no
folder of ours is writable, kernels are compiled in every process instead, with one :class:`CacheWarning`.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import warnings
from pathlib import Path

from .errors import ExoGymWarning

__all__ = [
    "CacheWarning",
    "configure_numba_cache",
    "kernel_cache_dir",
    "kernel_fingerprint",
    "numba_cache_dir",
    "user_cache_dir",
    "writable_dir",
]

_PACKAGE = Path(__file__).resolve().parent
#: The modules whose compiled code (or constants compiled into it) the cached kernels hold.
KERNEL_SOURCES = ("model.py", "dynamics.py", "contact.py", "shaping.py", "kernels")


class CacheWarning(ExoGymWarning):
    """A cache folder is not usable; exo_gym goes on without that disk cache."""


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


def numba_cache_dir() -> Path | None:
    """Folder of numba's kernel cache: ``$NUMBA_CACHE_DIR`` if set, else ``numba/`` in :func:`user_cache_dir`."""
    env = os.environ.get("NUMBA_CACHE_DIR")
    if env:
        return Path(env)
    base = user_cache_dir()
    return None if base is None else base / "numba"


def kernel_fingerprint(package: Path = _PACKAGE) -> str:
    """12 hex digits of the SHA-256 of every kernel source (:data:`KERNEL_SOURCES`, ``*.py`` in name order)."""
    digest = hashlib.sha256()
    for entry in KERNEL_SOURCES:
        path = package / entry
        files = sorted(path.glob("*.py")) if path.is_dir() else [path]
        for f in files:
            digest.update(f.relative_to(package).as_posix().encode() + b"\0" + f.read_bytes() + b"\0")
    return digest.hexdigest()[:12]


def kernel_cache_dir() -> Path | None:
    """Where this version of the kernels is cached: :func:`numba_cache_dir` / :func:`kernel_fingerprint`."""
    base = numba_cache_dir()
    return None if base is None else base / kernel_fingerprint()


def configure_numba_cache() -> bool:
    """Point numba's cache at :func:`kernel_cache_dir`; call before any ``@njit(cache=True)`` is decorated.

    numba picks a function's cache folder when it is decorated, and tries ``numba.config.CACHE_DIR``
    first. Returns whether the kernels may be cached (pass it as ``cache=``); when the folder is not
    writable, warns once and returns False, so numba never falls back to the package folder.
    """
    from numba.core import config

    path = kernel_cache_dir()
    if not writable_dir(path):
        warnings.warn(
            f"exo_gym: numba's cache folder {str(path) if path else '(no home folder)'} is not writable; "
            "compiled kernels are not cached (set EXO_GYM_CACHE or NUMBA_CACHE_DIR to a writable folder)",
            CacheWarning,
            stacklevel=2,
        )
        return False
    config.CACHE_DIR = str(path)
    return True
