"""``exo-gym store upgrade OLD NEW``: copy the benchmark store of the results folder OLD, written by an
exo_gym of an older store schema (``bench`` and ``report`` refuse it, naming this command), into a new
store in the folder NEW. Every row is carried over; OLD is only read, never written."""

from __future__ import annotations

import argparse

from . import HelpFormatter

NAME = "store"
HELP = "the benchmark store: upgrade (copy an older schema's store into a new one)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``upgrade`` sub-command and its two folders."""
    sub = parser.add_subparsers(title="sub-commands", metavar="{upgrade}", dest="store_command")
    sub.required = True
    upgrade = sub.add_parser("upgrade", help="copy an older schema's store into a new store (OLD is not changed)",
                             description=__doc__, formatter_class=HelpFormatter)
    upgrade.set_defaults(cli_prog=upgrade.prog)
    upgrade.add_argument("old", metavar="OLD", help="the results folder (or .sqlite file) of the old store")
    upgrade.add_argument("new", metavar="NEW", help="the results folder (or .sqlite file) to write; must hold no store")


def run(args: argparse.Namespace) -> int:
    """Upgrade; returns the exit status."""
    from agents.benchmark.store_upgrade import upgrade

    print(f"upgraded: {upgrade(args.old, args.new)}")
    return 0
