"""exo-gym: one command line for the simulator, the tasks and the benchmark.

  the model       gait, speed, strategies, de-leva, normative
  the tasks       tasks (the suites' table; --suite S for one), tasks build (regenerate the data)
  the benchmark   bench optimisers|hil|transfer, report, reference list|build, store upgrade, scaling, skopt-compare

    exo-gym gait                                         # the nominal passive gait
    exo-gym tasks --suite slopes                         # one task suite's table
    exo-gym bench optimisers --quick --out results && exo-gym report results
    exo-gym report DIR                                   # DIR/report.md and PNG figures

A bench that was killed or interrupted resumes where it stopped when run again with the same --out.
Every command has --help; -v logs the library's progress. Exit status: 0 done; 1 a run that did not
finish; 2 a bad value or an error (one line on stderr); 130 interrupted; 141 stdout closed (a pipe).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import re
import sys
from collections.abc import Sequence
from types import ModuleType

from exo_gym._version import __version__
from exo_gym.errors import ExoGymError

__all__ = ["COMMANDS", "EXIT_BROKEN_PIPE", "EXIT_ERROR", "EXIT_INTERRUPTED", "HelpFormatter", "Parser",
           "build_parser", "main"]

#: The command modules of :mod:`agents.cli`, in ``exo-gym --help`` order. Each defines ``NAME``, ``HELP``
#: (one line), ``add_arguments(parser)`` and ``run(args) -> int``; its docstring is the command's description.
COMMANDS = ("bench", "report", "reference", "store", "gait", "speed", "strategies", "tasks", "de_leva", "normative", "scaling",
            "skopt_compare")

#: Exit status of a bad value or an error of the package (:class:`exo_gym.errors.ExoGymError`), as argparse's.
EXIT_ERROR = 2
#: Exit status after Ctrl-C or SIGTERM (128 + SIGINT).
EXIT_INTERRUPTED = 130
#: Exit status when stdout is a closed pipe (``exo-gym tasks | head -1``; 128 + SIGPIPE).
EXIT_BROKEN_PIPE = 141

_LOGGERS = ("exo_gym", "agents")
_log_handler: logging.Handler | None = None


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """The descriptions as written; every option's default after its help (unless None or False, which
    mean "not given", or the help already says it); every subcommand's help on the line of its name."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("%(default)" in text or "(default" in text or default is None or default is False
                or default is argparse.SUPPRESS or (not action.option_strings and action.nargs not in ("?", "*"))):
            return text
        if isinstance(default, (tuple, list)):
            default = ",".join(map(str, default))
        return f"{text} (default: {str(default).replace('%', '%%')})"

    def add_argument(self, action: argparse.Action) -> None:
        super().add_argument(action)
        # argparse measures a subcommand's name without the indent it prints it with: the longest would wrap
        if action.help is not argparse.SUPPRESS and isinstance(action.choices, dict):
            longest = max((len(name) for name in action.choices), default=0)
            self._action_max_length = max(self._action_max_length,
                                          longest + self._current_indent + self._indent_increment)


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line on stderr (``exo-gym bench: error: ...``), status 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_ERROR, f"{self.prog}: error: {message}\n")


def plain(doc: str) -> str:
    """``doc`` without its Sphinx markup (````x```` and ``:role:`x``` become ``x``), for ``--help``."""
    return re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", doc).replace("``", "")


def command_parser(subparsers: argparse._SubParsersAction, module: ModuleType) -> argparse.ArgumentParser:
    """The subparser of a command (or sub-command) module: its ``NAME``, ``HELP``, docstring and ``-v``."""
    parser = subparsers.add_parser(module.NAME, help=module.HELP, description=plain(module.__doc__ or module.HELP),
                                   formatter_class=HelpFormatter)
    _add_verbose(parser, top=False)
    parser.set_defaults(cli_prog=parser.prog)  # the deepest command's name prefixes its errors
    return parser


def _add_verbose(parser: argparse.ArgumentParser, top: bool) -> None:
    parser.add_argument("-v", "--verbose", action="count", default=0 if top else argparse.SUPPRESS,
                        help="log the library's progress: -v INFO, -vv DEBUG")


def build_parser() -> argparse.ArgumentParser:
    """The whole ``exo-gym`` command tree, one subparser per module of :data:`COMMANDS`."""
    parser = Parser(prog="exo-gym", description=__doc__, formatter_class=HelpFormatter)
    parser.add_argument("--version", action="version", version=f"exo-gym {__version__}")
    _add_verbose(parser, top=True)
    subparsers = parser.add_subparsers(dest="command", title="commands", metavar="COMMAND")
    subparsers.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"{__name__}.{name}")
        sub = command_parser(subparsers, module)
        sub.set_defaults(run=module.run)
        module.add_arguments(sub)
    return parser


def _configure_logging(verbosity: int) -> None:
    """-v: the ``exo_gym`` and ``agents`` loggers at INFO on stderr; -vv: DEBUG."""
    global _log_handler
    for name in _LOGGERS:
        logger = logging.getLogger(name)
        if _log_handler is not None:
            logger.removeHandler(_log_handler)
        if verbosity:
            logger.setLevel(logging.INFO if verbosity == 1 else logging.DEBUG)
    _log_handler = None
    if verbosity:
        _log_handler = logging.StreamHandler(sys.stderr)
        _log_handler.setFormatter(logging.Formatter("%(name)s: %(message)s"))
        for name in _LOGGERS:
            logging.getLogger(name).addHandler(_log_handler)


def _quiet_stdout() -> None:
    """Point stdout at /dev/null, so that the interpreter's last flush into a closed pipe is silent."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (AttributeError, OSError, ValueError):  # stdout has no file descriptor (a test's stand-in)
        pass
    finally:
        os.close(devnull)


def main(argv: Sequence[str] | None = None) -> int:
    """The ``exo-gym`` console script; returns the exit status.

    An error of the package (:class:`~exo_gym.errors.ExoGymError`, the store's included) is one line
    ``exo-gym <command>: error: <message>`` on stderr and status 2; Ctrl-C is status 130; a closed stdout
    pipe is a quiet status 141. Any other exception is a bug and keeps its traceback."""
    prog = "exo-gym"
    try:
        try:
            args = build_parser().parse_args(None if argv is None else list(argv))
        except SystemExit as exc:  # --help, --version, or a bad value (already printed)
            sys.stdout.flush()
            return 0 if exc.code is None else exc.code if isinstance(exc.code, int) else EXIT_ERROR
        _configure_logging(args.verbose)
        prog = args.cli_prog
        status = int(args.run(args) or 0)
        sys.stdout.flush()
        return status
    except ExoGymError as exc:
        message = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
        print(f"{prog}: error: {message}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        _quiet_stdout()
        return EXIT_BROKEN_PIPE
