"""``exo-gym bench TRACK``: run a benchmark track into a results folder's store (DIR/results.sqlite).

Tracks:

  optimisers  every agent on every strategy for every seed, a budget of trials each (the paper, §IV-C)
  hil         optimisers against a measured participant, with a budget of experiment minutes
  transfer    one parameter set for all tasks vs per-task optima vs contextual agents, on held-out tasks

Flags given explicitly override the preset's values (the default preset is the full one: paper, or
full for transfer). Run again with the same --out to resume a killed or extended benchmark: stored trials
are replayed, not repeated. --workers 1 runs in this process; more run in local worker processes (a lost
worker is replaced and its unit rerun from the store); --scheduler runs on a Dask cluster. Ctrl-C
(SIGINT) or SIGTERM stops the workers at once and marks the invocation interrupted.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import sys
from collections.abc import Callable, Mapping
from typing import Any

from . import args as cli_args

NAME = "bench"
HELP = "run a benchmark track (optimisers, hil, transfer) into DIR's results store"


def _agent_names() -> tuple[str, ...]:
    import agents

    return tuple(agents.available())


def _contextual_agents() -> tuple[str, ...]:
    import agents
    from agents.common.registry import factory

    return tuple(a for a in agents.available() if getattr(factory(a), "contextual", False))


def _suite(text: str) -> str:
    """One suite name of the transfer track."""
    from exo_gym import tasks

    names = cli_args.choice_list(lambda: tasks.SUITES, "suite")(text)
    if len(names) != 1:
        raise argparse.ArgumentTypeError(f"one suite, got {text!r}")
    return names[0]


def _seconds_list(text: str) -> tuple[float, ...]:
    """``"60,120"`` -> (60.0, 120.0): positive, finite seconds, none repeated."""
    return tuple(cli_args.positive_float(t) for t in cli_args.name_list(text))


def _show(value: Any) -> str:
    if isinstance(value, (tuple, list)):
        return ",".join(map(str, value))
    if isinstance(value, Mapping):
        import json

        return json.dumps(value) if value else "{}"
    return str(value)


def _preset_help(text: str, presets: Mapping[str, Any], field: str) -> str:
    """``text`` and the field's value in each preset (the flag's default)."""
    values = "; ".join(f"{name}: {_show(getattr(cfg, field))}" for name, cfg in presets.items())
    return f"{text} (default: the preset's, {values})".replace("%", "%%")


def _common(p: argparse.ArgumentParser, presets: Mapping[str, Any], default: str, quick: str) -> None:
    p.add_argument("--out", type=cli_args.out_folder, required=True,
                   help="results folder (created; its store is resumed if it exists). One bench invocation at a "
                   "time per folder: a second one exits saying which process holds it")
    p.add_argument("--preset", choices=sorted(presets), default=default, help="the settings to start from")
    p.add_argument("--quick", action="store_true", help=f"same as --preset quick: {quick}")
    p.add_argument("--strategies", type=cli_args.strategies, default=None,
                   help=_preset_help('Table II strategies, e.g. "2-8" or "3,6"', presets, "strategies"))
    p.add_argument("--seeds", type=cli_args.seeds, default=None,
                   help=_preset_help('a number of seeds (6 = seeds 0..5) or a list/range, "0-5", "3,7"', presets,
                                     "seeds"))
    p.add_argument("--env-kwargs", type=cli_args.json_object, default=None,
                   help=_preset_help('JSON keyword arguments of gym.make, e.g. \'{"trial": {"n_steps": 6}}\' (checked '
                                     'the env before anything runs)', presets, "env_kwargs"))
    p.add_argument("--agent-kwargs", type=cli_args.json_object, default=None,
                   help=_preset_help('JSON {agent: {kwarg: value}}, e.g. \'{"cmaes": {"popsize": 8}}\' (checked '
                                     'against each agent before anything runs)', presets, "agent_kwargs"))
    p.add_argument("--workers", type=cli_args.bounded_int(1, 1024), default=None,
                   help="1: in this process; more: local worker processes (default: the CPU count, "
                   f"{os.cpu_count() or 1} here)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="a Dask scheduler tcp://host:port: run on that cluster instead of local workers")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--report", action="store_true", help="write the report into --out afterwards")


def _estimate_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--estimate", action="store_true",
                   help="run nothing: print the cost model's projected wall time on --workers (scheduled longest "
                   "first) and, when --out holds runs (e.g. one seed of the same preset on a few strategies), the "
                   "projection from their measured times")


def _add_optimisers(sub: argparse._SubParsersAction, formatter: type) -> None:
    from agents.benchmark.config import PRESETS

    q = PRESETS["quick"]
    p = sub.add_parser("optimisers", help="agents x strategies x seeds, a budget of trials each",
                       description="Every agent on every strategy for every seed, --budget trials each; the "
                       "report compares them (Fig. 2, Table III, Fig. 3, convergence, scores, tests).",
                       formatter_class=formatter)
    _common(p, PRESETS, "paper", f"{','.join(q.agents)} x strategies {','.join(q.strategies)} x "
            f"{len(q.seeds)} seeds x {q.budget} trials ({len(q.cells()) * q.budget} trials, a few minutes on 2 cores)")
    p.add_argument("--agents", type=cli_args.choice_list(_agent_names, "agent"), default=None,
                   help=_preset_help("comma-separated agent names (agents.available())", PRESETS, "agents"))
    p.add_argument("--budget", type=cli_args.budget, default=None,
                   help=_preset_help("trials per run. A rerun may raise it (the stored runs are extended) but not "
                                     "lower it below the trials a run already holds", PRESETS, "budget"))
    _estimate_flag(p)
    p.set_defaults(track="optimisers")


def _add_hil(sub: argparse._SubParsersAction, formatter: type) -> None:
    from agents.benchmark.hil import HIL_PRESETS

    q = HIL_PRESETS["quick"]
    p = sub.add_parser("hil", help="optimisers against a measured participant, in experiment minutes",
                       description="Every agent at every evaluation time against a measured participant (metabolic "
                       "or torque), for --minutes of experiment per run; one noise-free cmaes@reference run per "
                       "strategy finds the optimum the runs are judged against.", formatter_class=formatter)
    _common(p, HIL_PRESETS, "paper", f"{','.join(q.agents)} on strategy {','.join(q.strategies)}, {len(q.seeds)} "
            f"seeds, {q.measurement} at {','.join(f'{t:g}' for t in q.evaluation_times)} s for {q.minutes:g} min, "
            f"reference {q.reference_budget} trials, env {_show(q.env_kwargs)}")
    p.add_argument("--agents", type=cli_args.choice_list(_agent_names, "agent"), default=None,
                   help=_preset_help("comma-separated agent names", HIL_PRESETS, "agents"))
    p.add_argument("--measurement", choices=("metabolic", "torque"), default=None,
                   help=_preset_help("what is measured", HIL_PRESETS, "measurement"))
    p.add_argument("--evaluation-times", type=_seconds_list, default=None,
                   help=_preset_help('fixed evaluation times [s], e.g. "60,120"', HIL_PRESETS, "evaluation_times"))
    p.add_argument("--minutes", type=cli_args.positive_float, default=None,
                   help=_preset_help("experiment time per run [min]", HIL_PRESETS, "minutes"))
    p.add_argument("--reference-budget", type=cli_args.bounded_int(0, cli_args.MAX_BUDGET), default=None,
                   help=_preset_help("trials of the noise-free reference CMA-ES per strategy (0: none)", HIL_PRESETS,
                                     "reference_budget"))
    _estimate_flag(p)
    p.set_defaults(track="hil")


def _add_transfer(sub: argparse._SubParsersAction, formatter: type) -> None:
    from agents.benchmark.transfer import TRANSFER_PRESETS

    q = TRANSFER_PRESETS["quick"]
    p = sub.add_parser("transfer", help="one set vs per-task vs contextual, on held-out tasks",
                       description="Is one parameter set task-invariant? Per-task CMA-ES optima, one set for all "
                       "training tasks, contextual agents, each walked on held-out tasks, then adaptation runs "
                       "from each prediction; the report is DIR/transfer.md.", formatter_class=formatter)
    _common(p, TRANSFER_PRESETS, "full", f"suite {q.suite}, strategies {','.join(q.strategies)}, {len(q.seeds)} "
            f"seed, budget {q.budget}, adaptation {q.adapt_budget}, contextual {','.join(q.context_agents)}")
    p.add_argument("--suite", type=_suite, default=None,
                   help=_preset_help("task suite with a train/held-out split", TRANSFER_PRESETS, "suite"))
    p.add_argument("--agents", type=cli_args.choice_list(_contextual_agents, "contextual agent"), default=None,
                   help=_preset_help("contextual agents (the task is their observation)", TRANSFER_PRESETS,
                                     "context_agents"))
    p.add_argument("--budget", type=cli_args.bounded_int(2, cli_args.MAX_BUDGET), default=None,
                   help=_preset_help("candidates of each one-set run (and, per training task, trials of each "
                                     "contextual run)", TRANSFER_PRESETS, "budget"))
    p.add_argument("--oracle-budget", type=cli_args.bounded_int(2, cli_args.MAX_BUDGET), default=None,
                   help=_preset_help("trials of each per-task CMA-ES run (the oracles; the preset's None: --budget)",
                                     TRANSFER_PRESETS, "oracle_budget"))
    p.add_argument("--adapt-budget", type=cli_args.bounded_int(2, cli_args.MAX_BUDGET), default=None,
                   help=_preset_help("trials of each adaptation run", TRANSFER_PRESETS, "adapt_budget"))
    p.add_argument("--cvar-alpha", type=cli_args.bounded_float(0.0, 1.0), default=None,
                   help=_preset_help("CVaR's tail fraction of the one-set criterion oneset-cvar", TRANSFER_PRESETS,
                                     "cvar_alpha"))
    p.add_argument("--estimate", action="store_true",
                   help="run nothing: print the plan (units, trials and CPU per kind) and the projected wall time on "
                   "--workers, from the calibrated unit costs")
    p.set_defaults(track="transfer")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The tracks of ``exo-gym bench``, one sub-command each with its flags and defaults."""
    from . import HelpFormatter

    sub = parser.add_subparsers(dest="track", title="tracks", metavar="TRACK")
    sub.required = True
    _add_optimisers(sub, HelpFormatter)
    _add_hil(sub, HelpFormatter)
    _add_transfer(sub, HelpFormatter)


#: Per track, ``{flag dest: config field}`` of the flags a user may give (None: not given).
_FIELDS: dict[str, dict[str, str]] = {
    "optimisers": {"agents": "agents", "strategies": "strategies", "seeds": "seeds", "budget": "budget",
                   "env_kwargs": "env_kwargs", "agent_kwargs": "agent_kwargs"},
    "hil": {"agents": "agents", "strategies": "strategies", "seeds": "seeds", "env_kwargs": "env_kwargs",
            "agent_kwargs": "agent_kwargs", "measurement": "measurement", "evaluation_times": "evaluation_times",
            "minutes": "minutes", "reference_budget": "reference_budget"},
    "transfer": {"agents": "context_agents", "strategies": "strategies", "seeds": "seeds", "budget": "budget",
                 "env_kwargs": "env_kwargs", "agent_kwargs": "agent_kwargs", "suite": "suite",
                 "adapt_budget": "adapt_budget", "cvar_alpha": "cvar_alpha", "oracle_budget": "oracle_budget"},
}


def config_from_args(args: argparse.Namespace) -> Any:
    """The track's preset (``--quick``: quick) with the explicitly given flags applied.

    :raises ArgumentError: ``--quick`` with another ``--preset``, or settings the track's config refuses
    """
    from agents.benchmark.config import PRESETS
    from agents.benchmark.hil import HIL_PRESETS
    from agents.benchmark.transfer import TRANSFER_PRESETS
    from exo_gym.errors import ArgumentError

    presets = {"optimisers": PRESETS, "hil": HIL_PRESETS, "transfer": TRANSFER_PRESETS}[args.track]
    default = "full" if args.track == "transfer" else "paper"
    if args.quick and args.preset not in ("quick", default):
        raise ArgumentError(f"--quick and --preset {args.preset} contradict each other")
    name = "quick" if args.quick else args.preset
    base = presets[name]
    changes: dict[str, Any] = {}
    for dest, field in _FIELDS[args.track].items():
        value = getattr(args, dest, None)
        if value is not None:
            changes[field] = tuple(value) if isinstance(value, list) else value
    if args.agent_kwargs is None and args.agents is not None:  # the preset's settings of the agents kept
        changes["agent_kwargs"] = {k: v for k, v in base.agent_kwargs.items() if k in args.agents}
    if changes:
        changes["preset"] = f"{base.preset} (modified)"
    return base.replace(**changes)


def _raise_interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _guarded(call: Callable[[], Any]) -> Any:
    """``call()`` with SIGTERM stopping it as Ctrl-C does; an interrupt says how to resume."""
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        return call()
    except KeyboardInterrupt:
        print("exo-gym bench: interrupted; run the same command again to resume", file=sys.stderr)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)


def _describe(config: Any, track: str) -> str:
    from exo_gym.validation import count

    if track == "transfer":
        return (f"suite {config.suite}, strategies {','.join(config.strategies)}, {count(len(config.seeds), 'seed')}, budget "
                f"{config.budget}, adaptation {config.adapt_budget}, contextual {','.join(config.context_agents) or '-'}"
                f", adaptation by {','.join(config.adapt_agents)}")
    cells = config.cells()
    what = (f"{count(len(cells), 'run')} ({', '.join(config.agents)} x strategies {','.join(config.strategies)} x "
            f"{count(len(config.seeds), 'seed')})")
    if track == "hil":
        return (f"{what}, {config.measurement} at {','.join(f'{t:g}' for t in config.evaluation_times)} s for "
                f"{config.minutes:g} min, {sum(c.budget for c in cells)} trials")
    return f"{what} of {config.budget} trials"


def run(args: argparse.Namespace) -> int:
    """Run the track; returns the exit status (0 done, 1 some unit failed)."""
    from agents.benchmark.driver import run_track
    from agents.benchmark.progress import COMPILE_NOTICE, compiled

    config = config_from_args(args)
    out = str(args.out)
    if getattr(args, "estimate", False):
        workers = args.workers or os.cpu_count() or 1
        if args.track == "transfer":
            from agents.benchmark.transfer_estimate import estimate_lines as transfer_lines

            print("\n".join(transfer_lines(config, workers)))
        else:
            from agents.benchmark.schedule import estimate_lines

            print("\n".join(estimate_lines(config, out, workers)))
        return 0
    workers = args.workers or os.cpu_count() or 1
    where = (f"Dask scheduler {args.scheduler}" if args.scheduler
             else "this process" if workers == 1 else f"{workers} local workers")

    def ready() -> None:  # the back-end is up: a bad or unreachable scheduler is the error line alone
        print(f"exo-gym bench {args.track}: {_describe(config, args.track)} on {where} -> {out}", flush=True)
        if args.scheduler is None and not compiled():
            print(f"exo-gym bench: {COMPILE_NOTICE}", flush=True)

    summary = _guarded(lambda: run_track(config, out, workers=args.workers, scheduler=args.scheduler,
                                         progress=not args.no_progress, on_ready=ready,
                                         command=shlex.join(["exo-gym", *sys.argv[1:]])))
    print(f"{summary.n_done}/{summary.n_units} units done ({summary.n_already_done} were already done), "
          f"{summary.n_new_trials} new trials, {summary.n_replayed} replayed from the store, "
          f"{summary.wall_time:.1f} s wall time")
    if summary.n_retried:
        print(f"  {summary.n_retried} units rerun after a lost worker (see the store's retries table)")
    for key, error in summary.failed:
        print(f"  failed: {key}: {error}", file=sys.stderr)
    if args.report:
        from .report import write_reports

        status = write_reports(out, None, (0.05, 0.1, 0.2, 0.3))
        if status:
            return status
    return 0 if summary.status == "done" else 1
