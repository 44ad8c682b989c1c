"""``exo-gym tasks build``: regenerate the shipped task data ``exo_gym/data/tasks.json``.

Every task's human controller is synthesised by continuation from today's task and its fixed point
polished and checked at the precise options (:mod:`exo_gym.tasks_build` describes the kinds). A task the
synthesis cannot make walk goes into ``"failed"`` with the reason. ``--only KIND`` rebuilds one kind and
keeps the other kinds of an existing ``--out`` file.
"""

from __future__ import annotations

import argparse
import json

from . import args as cli_args

NAME = "build"
HELP = "regenerate exo_gym/data/tasks.json (synthesise every task)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym tasks build``."""
    from exo_gym.tasks_build import DEFAULT_OUT, KINDS

    parser.add_argument("--only", choices=KINDS, help="rebuild one kind, keeping the others of an existing --out")
    parser.add_argument("--out", type=cli_args.out_file, default=DEFAULT_OUT, help="output file (default: the package's data/tasks.json)")
    parser.add_argument("--workers", type=cli_args.bounded_int(1, 256), default=2, help="worker processes (default: 2)")


def run(args: argparse.Namespace) -> int:
    """Build the tasks of ``args.only`` (default every kind) into ``args.out``; returns the exit status."""
    from exo_gym.errors import ArgumentError
    from exo_gym.tasks_build import KINDS, build, merge, sort_document

    old = None
    if args.only and args.out.is_file():  # read before the build, so that a bad file stops nothing long
        try:
            old = json.loads(args.out.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ArgumentError(f"--out {args.out}: not a readable tasks file ({exc})") from None
        if not isinstance(old, dict) or not isinstance(old.get("tasks"), list):
            raise ArgumentError(f"--out {args.out}: not a tasks file (no 'tasks' list)")
    kinds = (args.only,) if args.only else KINDS
    doc = build(kinds, args.workers)
    if old is not None:
        doc = merge(old, doc, args.only)
    try:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(sort_document(doc), indent=1) + "\n")
    except OSError as exc:
        raise ArgumentError(f"--out {args.out}: cannot write it ({exc.strerror or exc})") from None
    counts = {k: sum(t["kind"] == k for t in doc["tasks"]) for k in KINDS}
    print(f"wrote {args.out}: {len(doc['tasks'])} tasks {counts}, {len(doc['failed'])} failed")
    print(f"build seconds per kind: {doc['build_seconds']}")
    return 0
