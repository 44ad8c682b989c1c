"""exo-gym: one command line for the simulator, the tasks and the benchmark.

    exo-gym gait                                                           # the nominal passive gait
    exo-gym speed                                                          # the simulator's speed
    exo-gym tasks [--spread] | exo-gym tasks build                         # the task suites; regenerate them
    exo-gym bench --quick --out results && exo-gym report results
    exo-gym bench --agents cmaes,bo,ppo,random --strategies 2-8 --seeds 6 --budget 150 --workers 2 --out DIR
    exo-gym bench --preset paper --scheduler tcp://host:8786 --out DIR      # on a Dask cluster
    exo-gym report DIR                                                     # DIR/report.md and PNG figures
    exo-gym bench --track transfer --quick --out DIR && exo-gym report DIR  # DIR/transfer.md (issue 13)

A bench that was killed or interrupted resumes where it stopped when run again with the same --out.
Every command has --help.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import shlex
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from .config import (
    PRESETS,
    BenchConfig,
    arg_type,
    given_flags,
    parse_list,
    parse_seeds,
    parse_strategies,
    parse_targets,
)
from .hil import add_hil_arguments, hil_config_from_args, wants_hil

#: The tracks of exo-gym bench.
TRACKS = ("optimisers", "hil", "transfer")
from .transfer_cli import add_arguments as add_transfer_arguments

__all__ = ["main"]

#: The commands held elsewhere, beside what they drive (name, module), after this module's bench and report.
#: Each module has HELP, add_arguments(parser) and run(args) (:mod:`exo_gym.command_line`).
COMMANDS = (
    ("gait", "exo_gym.gait_cli"),
    ("speed", "exo_gym.speed"),
    ("strategies", "exo_gym.strategy_search"),
    ("tasks", "exo_gym.tasks_report"),
    ("de-leva", "exo_gym.anthropometry"),
    ("normative", "exo_gym.normative_cli"),
    ("scaling", "agents.benchmark.scaling"),
)


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise ValueError(f"{text!r} is not an integer") from None
    if n < 1:
        raise ValueError(f"{text!r}: must be an integer >= 1")
    return n


def _agent_names(text: str) -> tuple[str, ...]:
    import agents

    names = parse_list(text)
    unknown = [a for a in names if a not in agents.available()]
    if unknown:
        raise ValueError(f"unknown agents {unknown}; known agents: {', '.join(agents.available())}")
    if len(set(names)) != len(names):
        raise ValueError(f"agents repeated in {text!r}")
    return names


def _json_dict(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise argparse.ArgumentTypeError(f"not JSON: {exc}") from exc
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def _add_bench_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "bench", help="run agents x strategies x seeds into DIR's results store",
        description="Run every agent on every strategy for every seed; results go to DIR/results.sqlite, one row "
        "per walking trial. Run again with the same --out to resume a killed or extended benchmark. Flags given "
        "explicitly override the preset's.",
    )
    p.add_argument("--preset", choices=sorted(PRESETS), default=None,
                   help="quick: the README's few-minute job; paper: the full reproduction (§IV-C)")
    p.add_argument("--quick", action="store_true", help="same as --preset quick")
    p.add_argument("--agents", type=arg_type(_agent_names, "agents"), default=None,
                   help="comma-separated agent names (agents.available())")
    p.add_argument("--strategies", type=arg_type(parse_strategies, "strategies"), default=None,
                   help='Table II strategies, e.g. "2-8" or "3,6"')
    p.add_argument("--seeds", type=arg_type(parse_seeds, "seeds"), default=None,
                   help='number of seeds (6 = seeds 0..5) or a list/range of seeds >= 0, "0-5", "3,7"')
    p.add_argument("--budget", type=arg_type(_positive_int, "budget"), default=None,
                   help="walking trials per run. A rerun may raise it (the stored runs are extended) but not lower "
                   "it below the trials a run already holds: that is refused (use another --out)")
    p.add_argument("--workers", type=arg_type(_positive_int, "workers"), default=None,
                   help="local worker processes (default: CPU count)")
    p.add_argument("--scheduler", default=None, help="Dask scheduler address tcp://host:port (instead of local workers)")
    p.add_argument("--out", required=True,
                   help="results folder (created; its store is resumed if it exists). One bench at a time per "
                   "folder: a second one exits saying which process holds it")
    p.add_argument("--env-kwargs", type=_json_dict, default=None,
                   help='JSON keyword arguments of gym.make, e.g. \'{"trial": {"n_steps": 6}}\' (checked against the env '
                   'before anything runs)')
    p.add_argument("--agent-kwargs", type=_json_dict, default=None,
                   help='JSON {agent: {kwarg: value}}, e.g. \'{"cmaes": {"popsize": 8}}\' (checked against each '
                   'agent before anything runs; a run holding no trials may be rerun with other settings)')
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--estimate", action="store_true",
                   help="run nothing: print the projected wall time on --workers from the run times stored in --out "
                   "(e.g. one seed of the same preset on a few strategies), scheduled longest first")
    p.add_argument("--report", action="store_true", help="write the report into --out afterwards")
    p.epilog = ("Ctrl-C (SIGINT) or SIGTERM stops the workers at once and marks the invocation 'interrupted'; "
                "run the same command again to resume.")
    add_hil_arguments(p)
    p.add_argument("--track", choices=TRACKS, default="optimisers",
                   help="optimisers: agents x strategies x seeds (default); hil: against a measured participant, "
                        "judged in experiment minutes; transfer: one set vs per-task vs contextual on held-out tasks")
    add_transfer_arguments(p)
    p.set_defaults(func=_bench)


def _add_report_parser(subparsers) -> None:
    p = subparsers.add_parser("report", help="write DIR/report.md and PNG figures from DIR's store",
                              description="Markdown report (Fig. 2, Table III, Fig. 3, convergence, normalised "
                              "score, rank-sum tests, time) with PNG figures, written into DIR (or --report-out). "
                              "The store is only read, so it may be on a read-only folder or filesystem.")
    p.add_argument("dir", help="a results folder written by exo-gym bench")
    p.add_argument("--targets", type=arg_type(parse_targets, "targets"), default=(0.05, 0.1, 0.2, 0.3),
                   help="torque reductions of the fixed-target table (fractions in (0, 1], comma-separated; "
                   "default 0.05,0.1,0.2,0.3)")
    p.add_argument("--report-out", default=None, metavar="FOLDER",
                   help="write report.md and the figures into FOLDER instead of DIR (created)")
    p.set_defaults(func=_report)


def config_from_args(args: argparse.Namespace) -> BenchConfig:
    """The preset (if any) with the explicitly given flags applied."""
    if wants_hil(args):
        return hil_config_from_args(args)
    preset = "quick" if args.quick else args.preset
    if args.quick and args.preset not in (None, "quick"):
        raise SystemExit("--quick and --preset paper contradict each other")
    base = PRESETS[preset] if preset else PRESETS["paper"].replace(preset=None)
    changes = given_flags(args)
    if args.agent_kwargs is None and "agents" in changes:
        changes["agent_kwargs"] = {k: v for k, v in base.agent_kwargs.items() if k in changes["agents"]}
    if changes and preset:
        changes["preset"] = f"{preset} (modified)"
    return base.replace(**changes)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def run_guarded(call: Callable[[], Any]) -> tuple[Any, int | None]:
    """``(call(), None)``, with SIGTERM stopping it like Ctrl-C; a store or configuration error, or an
    interrupt, is one ``exo-gym bench:`` line on stderr and ``(None, exit status)`` (2, or 130)."""
    from .store import StoreError

    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return call(), None
    except (StoreError, ValueError) as exc:
        print(f"exo-gym bench: {exc}", file=sys.stderr)
        return None, 2
    except KeyboardInterrupt:
        print("exo-gym bench: interrupted; run the same command again to resume", file=sys.stderr)
        return None, 130
    finally:
        signal.signal(signal.SIGTERM, previous)


def _bench(args: argparse.Namespace) -> int:
    if args.track == "transfer":
        from .transfer_cli import bench_transfer

        return bench_transfer(args)

    from .runner import run_benchmark

    try:
        config = config_from_args(args)
    except ValueError as exc:
        print(f"exo-gym bench: {exc}", file=sys.stderr)
        return 2
    if args.estimate:
        from .schedule import estimate_lines

        try:
            print("\n".join(estimate_lines(config, args.out, args.workers or os.cpu_count() or 1)))
        except (FileNotFoundError, ValueError) as exc:
            print(f"exo-gym bench --estimate: {exc}", file=sys.stderr)
            return 2
        return 0
    n_cells = len(config.cells())
    where = f"Dask scheduler {args.scheduler}" if args.scheduler else f"{args.workers or 'all CPU'} local workers"
    print(f"exo-gym bench: {n_cells} runs ({', '.join(config.agents)} x strategies {','.join(config.strategies)} x "
          f"{len(config.seeds)} seeds) of {config.budget} trials on {where} -> {args.out}", flush=True)
    summary, status = run_guarded(lambda: run_benchmark(
        config, args.out, workers=args.workers, scheduler=args.scheduler, progress=not args.no_progress,
        command=shlex.join(["exo-gym", *sys.argv[1:]])))
    if status is not None:
        return status
    print(f"{summary.n_done}/{summary.n_cells} runs done ({summary.n_already_done} were already done), "
          f"{summary.n_new_evaluations} new trials, {summary.n_replayed} replayed from the store, "
          f"{summary.wall_time:.1f} s wall time")
    for label, error in summary.failed:
        print(f"  failed: {label}: {error}", file=sys.stderr)
    if args.report:
        status = _write_report(args.out, None, (0.05, 0.1, 0.2, 0.3), "bench")
        if status:
            return status
    return 0 if summary.status == "done" else 1


def _write_report(directory: str, out: str | None, targets: Sequence[float], command: str) -> int:
    from pathlib import Path

    from .analysis import load_tables, run_table
    from .report import headline, write_report
    from .store import StoreError
    from .timing import idle_line, store_idle

    folder = Path(out if out is not None else directory)
    try:
        if out is None and not folder.is_dir():  # no results folder: write_report says so
            raise FileNotFoundError(f"no benchmark store at {folder} (run `exo-gym bench --out {folder}` first)")
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".exo-gym-write-test"
        probe.touch()
        probe.unlink()
    except FileNotFoundError as exc:
        print(f"exo-gym {command}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        hint = "" if out is not None else "; pass --report-out FOLDER to write it elsewhere"
        print(f"exo-gym {command}: cannot write report.md into {folder}: {exc.strerror or exc}{hint}", file=sys.stderr)
        return 2
    try:
        from .transfer_cli import report_transfer

        if not report_transfer(directory, folder)[1]:
            return 0  # a transfer-only folder
        path = write_report(directory, targets=targets, out=folder)
        tables = load_tables(directory)
        runs, idle = run_table(tables.trials), store_idle(tables.runs, tables.spans)
    except (StoreError, FileNotFoundError, ValueError) as exc:
        print(f"exo-gym {command}: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"exo-gym {command}: cannot write the report into {folder}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    print(f"report: {path}")
    print("\n".join(headline(runs)))
    print(idle_line(idle))
    return 0


def _report(args: argparse.Namespace) -> int:
    return _write_report(args.dir, args.report_out, args.targets, "report")


def build_parser() -> argparse.ArgumentParser:
    """The whole ``exo-gym`` tree: bench and report (here), then :data:`COMMANDS`, one subparser each."""
    from exo_gym.command_line import CommandsHelpFormatter, parser_kwargs

    parser = argparse.ArgumentParser(prog="exo-gym", description=__doc__, formatter_class=CommandsHelpFormatter)
    subparsers = parser.add_subparsers(dest="command", title="commands", metavar="COMMAND")
    subparsers.required = True
    _add_bench_parser(subparsers)
    _add_report_parser(subparsers)
    for name, module_name in COMMANDS:
        module = importlib.import_module(module_name)
        module.add_arguments(subparsers.add_parser(name, **parser_kwargs(module)))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The ``exo-gym`` console script; returns the exit status."""
    args = build_parser().parse_args(None if argv is None else list(argv))
    status = args.func(args)
    return int(status or 0)


if __name__ == "__main__":
    sys.exit(main())
