"""``exo-gym bench``: run agents x strategies x seeds into a results folder's store.

Temporary adapter over :mod:`agents.benchmark.cli` (the tracks rewrite replaces it)."""

from __future__ import annotations

import argparse

from agents.benchmark import cli as _benchmark_cli

from . import args as cli_args

NAME = "bench"
HELP = "run agents x strategies x seeds into DIR's results store"


class _Into:
    """A stand-in subparsers object whose ``add_parser`` hands back an existing parser."""

    def __init__(self, parser: argparse.ArgumentParser) -> None:
        self.parser = parser

    def add_parser(self, name: str, **kwargs: object) -> argparse.ArgumentParser:
        return self.parser


def _agent_names() -> tuple[str, ...]:
    import agents

    return tuple(agents.available())


#: The bench flags (argparse dest) whose values :mod:`agents.cli.args` parses.
_TYPES = {
    "agents": cli_args.choice_list(_agent_names, "agent"),
    "strategies": cli_args.strategies,
    "seeds": cli_args.seeds,
    "budget": cli_args.budget,
    "workers": cli_args.bounded_int(1, 1024),
    "env_kwargs": cli_args.json_object,
    "agent_kwargs": cli_args.json_object,
    "out": cli_args.out_folder,
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym bench``."""
    _benchmark_cli._add_bench_parser(_Into(parser))
    for action in parser._actions:
        if action.dest in _TYPES:
            action.type = _TYPES[action.dest]


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; returns the exit status."""
    return int(args.func(args) or 0)
