"""What a stored result was computed with: package versions, the env's registered spec, the git commit."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

from .settings import registered_spec

__all__ = ["NOT_A_CHECKOUT", "env_spec", "git_commit", "package_versions"]

_VERSIONED = (
    "exo_gym", "numpy", "scipy", "numba", "gymnasium", "cma", "scikit-optimize", "scikit-learn", "optuna", "torch",
    "stable-baselines3", "dask", "distributed", "tqdm", "matplotlib",
)
#: The stored commit of a run started outside any git checkout of exo_gym.
NOT_A_CHECKOUT = "unknown (not a git checkout)"


def package_versions() -> dict[str, str | None]:
    """Versions of the packages a result depends on (None: not installed), and Python's."""
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for dist in _VERSIONED:
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            out[dist] = None
    import agents
    import exo_gym

    out["agents"] = agents.__version__
    out["exo_gym"] = exo_gym.__version__  # the code that ran, installed or not
    return out


def env_spec(env_id: str) -> dict[str, Any]:
    """The registered spec of ``env_id`` (also of the ``"module:id"`` form) as plain values."""
    spec = registered_spec(env_id)
    return {"id": spec.id, "entry_point": str(spec.entry_point), "kwargs": dict(spec.kwargs),
            "max_episode_steps": spec.max_episode_steps, "version": spec.version}


def _is_exo_gym_checkout(root: Path) -> bool:
    return (root / "exo_gym" / "__init__.py").is_file() and (root / "pyproject.toml").is_file()


def _checkout_root(start: Path) -> Path | None:
    """The top of the git work tree holding ``start`` if it is an exo_gym checkout, else None."""
    try:
        top = subprocess.run(["git", "-C", str(start), "rev-parse", "--show-toplevel"], capture_output=True,
                             text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return Path(top) if top and _is_exo_gym_checkout(Path(top)) else None


def git_commit(root: Path | None = None) -> str:
    """The commit of the exo_gym checkout the run comes from (``+dirty`` with local changes), or why not.

    :param root: the checkout; default the one this package runs from, else the one holding the working
        folder (a non-editable install runs from site-packages, started from inside a checkout)
    """
    if root is None:
        root = next((r for r in (_checkout_root(Path(__file__).resolve().parent), _checkout_root(Path.cwd()))
                     if r is not None), None)
        if root is None:
            return NOT_A_CHECKOUT
    elif not (root / ".git").exists():
        return NOT_A_CHECKOUT
    try:
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                              timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10, check=False).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown (git failed)"
    return head + ("+dirty" if dirty else "")
