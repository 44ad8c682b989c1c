"""``exo-gym report``: write DIR/report.md and PNG figures from DIR's store.

Temporary adapter over :mod:`agents.benchmark.cli` (the tracks rewrite replaces it)."""

from __future__ import annotations

import argparse

from agents.benchmark import cli as _benchmark_cli

from . import args as cli_args
from .bench import _Into

NAME = "report"
HELP = "write DIR/report.md and PNG figures from DIR's store"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym report``."""
    _benchmark_cli._add_report_parser(_Into(parser))
    for action in parser._actions:
        if action.dest == "targets":
            action.type = cli_args.fraction_list


def run(args: argparse.Namespace) -> int:
    """Write the report; returns the exit status."""
    return int(args.func(args) or 0)
