"""What the ``exo-gym`` subcommands share: how a command module is turned into a parser, an argparse
type, and the warning of the old ``python -m`` entry points.

The command tree itself is built in :mod:`agents.benchmark.cli` (the top of the one-way flow). A
command module has ``HELP`` (its one line in ``exo-gym --help``), ``add_arguments(parser)`` (which
sets ``func``) and ``run(args) -> int`` (the exit status); its docstring is the command's description.
"""

from __future__ import annotations

import argparse
import re
import warnings
from collections.abc import Sequence
from types import ModuleType
from typing import Any

__all__ = ["CommandsHelpFormatter", "deprecated_entry_point", "parser_kwargs", "plain", "positive_int", "run_command"]


class CommandsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Raw description, and every subcommand's help on the line of its name: argparse measures a
    subcommand's name without the extra indent it prints it with, so the longest names would wrap."""

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        if action.help is not argparse.SUPPRESS and isinstance(action.choices, dict):  # a subparsers action
            longest = max((len(name) for name in action.choices), default=0)
            self._action_max_length = max(self._action_max_length,
                                          longest + self._current_indent + self._indent_increment)


def plain(doc: str) -> str:
    """``doc`` without its Sphinx markup (````x```` and ``:role:`x``` become ``x``), for ``--help``."""
    return re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", doc).replace("``", "")


def parser_kwargs(module: ModuleType) -> dict[str, Any]:
    """``help``, ``description`` and ``formatter_class`` of the subcommand that ``module`` holds."""
    return {"help": module.HELP, "description": plain(module.__doc__ or module.HELP),
            "formatter_class": CommandsHelpFormatter}


def run_command(module: ModuleType, prog: str, argv: Sequence[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) with ``module``'s options alone and run it; the exit status."""
    kwargs = parser_kwargs(module)
    del kwargs["help"]
    parser = argparse.ArgumentParser(prog=prog, **kwargs)
    module.add_arguments(parser)
    args = parser.parse_args(None if argv is None else list(argv))
    return int(args.func(args) or 0)


def positive_int(text: str) -> int:
    """An argparse ``type=``: an integer >= 1 (argparse names the flag in its error)."""
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return n


def deprecated_entry_point(old: str, new: str) -> None:
    """Warn (DeprecationWarning, shown by default in a ``python -m`` run) that ``old`` is now ``new``.

    Called by an old ``python -m`` entry point, which is kept for one release."""
    warnings.warn(f"`{old}` is deprecated and will be removed in the next release; use `{new}`",
                  DeprecationWarning, stacklevel=2)
