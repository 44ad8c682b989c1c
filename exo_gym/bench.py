"""Deprecated (kept for one release): the speed benchmark is :mod:`exo_gym.speed` (``exo-gym speed``),
the (1+1)-ES and the strategies check :mod:`exo_gym.strategy_search` (``exo-gym strategies``).

``python -m exo_gym.bench [speed|strategies] ...`` still runs them, with a DeprecationWarning.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from typing import Any

from .command_line import deprecated_entry_point, run_command

_MOVED = {"one_plus_one": "exo_gym.strategy_search", "trial": "exo_gym.speed"}


def __getattr__(name: str) -> Any:
    if name in _MOVED:
        warnings.warn(f"exo_gym.bench.{name} is deprecated; import it from {_MOVED[name]}", DeprecationWarning,
                      stacklevel=2)
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def main(argv: list[str] | None = None) -> int:
    """The old ``python -m exo_gym.bench [speed|strategies]``: warns and runs the new command."""
    from . import speed, strategy_search

    args = list(sys.argv[1:] if argv is None else argv)
    command = "strategies" if "strategies" in args else "speed"
    args = [a for a in args if a not in ("speed", "strategies")]
    deprecated_entry_point("python -m exo_gym.bench" + (" strategies" if command == "strategies" else ""),
                           f"exo-gym {command}")
    return run_command(strategy_search if command == "strategies" else speed, f"exo-gym {command}", args)


if __name__ == "__main__":
    sys.exit(main())
