"""The transfer track of ``exo-gym bench`` and ``exo-gym report`` (hooked into :mod:`.cli`)."""

from __future__ import annotations

import argparse
import os
import shlex
import sys

from .config import COMMON_FLAGS, arg_type, given_flags

__all__ = ["add_arguments", "bench_transfer", "report_transfer"]


def _positive_int(text: str) -> int:
    n = int(text)
    if n < 1:
        raise ValueError(f"{text!r} is not an integer >= 1")
    return n


def _tail_fraction(text: str) -> float:
    x = float(text)
    if not 0.0 < x <= 1.0:
        raise ValueError(f"{text!r} is not in (0, 1]")
    return x


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The transfer track's flags of ``exo-gym bench``."""
    p.add_argument("--suite", default=None, help="transfer track: task suite with a train/held-out split")
    p.add_argument("--adapt-budget", type=arg_type(_positive_int, "adapt budget"), default=None, help="transfer track: trials of each adaptation run")
    p.add_argument("--cvar-alpha", type=arg_type(_tail_fraction, "cvar alpha"), default=None,
                   help="transfer track: CVaR's tail fraction of the one-set criterion oneset-cvar (default 0.5)")


def config_from_args(args: argparse.Namespace):
    """The transfer preset (``quick`` with --quick, else ``full``) with the given flags applied."""
    from .transfer import TRANSFER_PRESETS

    if args.preset not in (None, "quick"):
        raise ValueError("the transfer track's presets are --quick and the default (full)")
    name = "quick" if args.quick or args.preset == "quick" else "full"
    base = TRANSFER_PRESETS[name]
    changes = given_flags(args, {**COMMON_FLAGS, "agents": "context_agents", "suite": "suite",
                                 "adapt_budget": "adapt_budget", "cvar_alpha": "cvar_alpha"})
    if changes:
        changes["preset"] = f"{name} (modified)"
    return base.replace(**changes)


def bench_transfer(args: argparse.Namespace) -> int:
    import agents

    from .transfer import run_transfer

    try:
        config = config_from_args(args)
        unknown = [a for a in config.context_agents if a not in agents.available()]
        if unknown:
            raise ValueError(f"unknown agents {unknown}; known agents: {', '.join(agents.available())}")
        if args.workers is not None and args.workers < 1:
            raise ValueError("--workers must be >= 1")
    except ValueError as exc:
        print(f"exo-gym bench: {exc}", file=sys.stderr)
        return 2
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{args.workers or 'all CPU'} local workers"
    print(f"exo-gym bench --track transfer: suite {config.suite}, strategies {','.join(config.strategies)}, "
          f"{len(config.seeds)} seeds, budget {config.budget}, adaptation {config.adapt_budget}, contextual "
          f"{','.join(config.context_agents) or '-'}, adaptation by {','.join(config.adapt_agents)}, on {where} "
          f"-> {args.out}", flush=True)
    from .cli import run_guarded  # the exo-gym command tree, already loaded when this runs

    summary, status = run_guarded(lambda: run_transfer(
        config, args.out, workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress,
        command=shlex.join(["exo-gym", *sys.argv[1:]])))
    if status is not None:
        return status
    print(f"{summary['n_jobs_run']} jobs run, {summary['wall_time']:.1f} s wall time")
    for key, error in summary["failed"]:
        print(f"  failed: {key}: {error}", file=sys.stderr)
    if args.report:
        from .transfer_report import write_transfer_report

        print(f"report: {write_transfer_report(args.out)}")
    return 0 if summary["status"] == "done" else 1


def report_transfer(directory: str, out: str | os.PathLike[str] | None = None) -> tuple[bool, bool]:
    """Write ``transfer.md`` (into ``out``, default ``directory``) if the folder holds transfer jobs:
    (written, folder has optimiser cells)."""
    from .store import Store
    from .transfer import has_transfer
    from .transfer_report import write_transfer_report

    if not has_transfer(directory):
        return False, True
    print(f"report: {write_transfer_report(directory, out)}")
    with Store(directory, create=False, read_only=True) as s:
        n_cells = s.conn.execute("SELECT COUNT(*) FROM cells").fetchone()[0]
    return True, bool(n_cells)
