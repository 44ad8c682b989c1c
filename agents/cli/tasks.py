"""``exo-gym tasks``: the table of the task suites (every suite, or ``--suite``'s); ``--spread``: one
shaping point across a suite's tasks; ``exo-gym tasks build``: regenerate the shipped task data."""

from __future__ import annotations

import argparse

from . import args as cli_args

NAME = "tasks"
HELP = "task suites: table, --spread, build (regenerate the data)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym tasks`` and its ``build`` sub-command."""
    from . import command_parser, tasks_build

    parser.add_argument("--suite", type=cli_args.name_list, default=None, metavar="SUITE[,SUITE...]",
                        help="the suites to tabulate (default: every suite), or the one suite of --spread "
                             "(default: subjects)")
    parser.add_argument("--spread", action="store_true",
                        help="evaluate Table III's strategy-6 point on every task of the suite")
    sub = parser.add_subparsers(title="sub-commands", metavar="{build}", dest="tasks_command")
    build = command_parser(sub, tasks_build)
    build.set_defaults(run=tasks_build.run)
    tasks_build.add_arguments(build)


def run(args: argparse.Namespace) -> int:
    """Print the table (or the spread); returns the exit status."""
    from exo_gym.errors import ArgumentError
    from exo_gym.tasks_report import spread, table

    if args.spread:
        if args.suite is not None and len(args.suite) != 1:
            raise ArgumentError(f"--spread takes one suite, got --suite {','.join(args.suite)}")
        print(spread(args.suite[0] if args.suite else "subjects"))
    else:
        print(table(args.suite))
    return 0
