"""Measurements behind the transfer track's ``full`` preset (issue 24 §2): oracle convergence, cbo's cost.

    python tools/transfer_calibrate.py oracle [--strategy 3] [--seeds 0,1,2] [--budgets 30,60,120] [--tasks ...]
    python tools/transfer_calibrate.py cbo [--strategy 3] [--suite impaired] [--seeds 0,1] [--per-task 20]
        [--variants default,growth,growth-last]
    python tools/transfer_calibrate.py cbo-costs [--strategy 3] [--suite all] [--told 250,500,1000,2000,3000]
    python tools/transfer_calibrate.py units [--strategy 3] [--run optimum,oneset,cbo,matrix,heldout,adapt] [--budget B]

``oracle``: per task, the per-task CMA-ES oracle (the track's ``optimum`` unit: sigma0 0.3, the unit's seed)
run for the largest budget; its best feasible reduction [%] after each budget of ``--budgets`` (CMA-ES does not
read its budget, so a run's first B trials are the run of budget B). Printed per task and budget: the mean
and sd over the seeds, and the change of the mean from each budget to the next; a budget B is converged when
the change B -> 2B is below the seed sd at 2B.

``cbo``: each variant of cbo's options (:data:`VARIANTS`) trained as the track's ``context`` unit (the
suite's training tasks drawn at random, ``--per-task`` trials per training task); its own CPU time [s] (its
asks), its hyperparameter fits, and its zero-shot regret on the held-out tasks [points of reduction]: the
reduction of the per-task oracle (``--oracle-budget`` trials) minus that of ``recommend(obs)`` walked on the
task (an infeasible walk counts 0 %). Then the least-squares fit of
:data:`agents.benchmark.schedule.CBO_COSTS`' model to every ask logged (``warm0``, ``warm3``: a fit started
from the last values).

``cbo-costs``: cbo's parts timed at n told trials (the Sobol trials of a synthetic reward over the suite's
training tasks' observations, then one ask, one update of the GP, one fit from gpytorch's defaults and one
from the last values): the terms of :data:`agents.benchmark.schedule.CBO_COSTS`.

``units``: one unit of each kind of the ``full`` preset (strategy ``--strategy``, seed 0: an oracle, the
mean's one set, contextual runs, a matrix row, a held-out walk, a cold adaptation
by each optimiser) run in this process, its CPU time beside :func:`agents.benchmark.transfer.unit_seconds`'
estimate.

Times are this process's CPU time (load-independent, about the wall time on an idle core); run one at a time
on a shared machine, with one thread (``OMP_NUM_THREADS=1``, as a benchmark worker).
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

#: cbo option sets compared by ``cbo`` (name -> agents.make keyword arguments).
VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "growth": {"refit_growth": 0.2},
    "growth-last": {"refit_growth": 0.2, "fit_from_last": True},
    "batch": {"refit_growth": 0.2, "fit_from_last": True, "update_every": "K"},  # K: the training tasks
}


def _oracle_run(task: str, strategy: str, seed: int, budget: int) -> list[float]:
    """Best feasible reduction [%] after each trial of the track's optimum unit on ``task`` (-inf before one)."""
    import agents
    from agents.benchmark.transfer_tasks import TaskSetEnv

    env = TaskSetEnv([task], "sample", env_id="exo_gym/EnergyShaping-v0", env_kwargs={"strategy": strategy})
    best, best_red, curve = -np.inf, -np.inf, []

    def on_eval(ev: Any) -> None:
        nonlocal best, best_red
        red = ev.info.get("reduction")
        if ev.feasible and ev.reward > best and red is not None and np.isfinite(red):
            best, best_red = ev.reward, 100.0 * float(red)
        curve.append(best_red)

    agents.run(agents.make("cmaes", sigma0=0.3), env, budget=budget, seed=seed, on_error="raise", callback=on_eval)
    env.close()
    return curve


def oracle(args: argparse.Namespace) -> None:
    budgets = sorted(args.budgets)
    spreads, changes = [], []
    print(f"strategy {args.strategy}, seeds {args.seeds}: best feasible reduction [%] at budget B, mean (sd) "
          "over seeds; d = mean(B) - mean(previous B)")
    for task in args.tasks:
        t0 = time.process_time()
        curves = [_oracle_run(task, args.strategy, s, budgets[-1]) for s in args.seeds]
        cells = []
        prev = None
        for b in budgets:
            vals = [c[b - 1] for c in curves]
            finite = [v for v in vals if np.isfinite(v)]
            m = statistics.fmean(finite) if finite else float("nan")
            sd = statistics.stdev(finite) if len(finite) > 1 else float("nan")
            d = "" if prev is None else f" d {m - prev:+.2f}"
            if prev is not None:
                changes.append((b, m - prev, sd))
            spreads.append((b, sd))
            cells.append(f"B{b}: {m:6.2f} ({sd:4.2f}){d}")
            prev = m
        print(f"{task:26s} " + " | ".join(cells) + f"   [CPU {1000 * (time.process_time() - t0) / (len(args.seeds) * budgets[-1]):.0f} ms per trial]", flush=True)
    print("summary over tasks: per budget B, mean |d| (previous budget -> B) and mean seed sd at B")
    for b in budgets[1:]:
        ds = [abs(d) for bb, d, _ in changes if bb == b and np.isfinite(d)]
        sds = [sd for bb, sd in spreads if bb == b and np.isfinite(sd)]
        below = sum(1 for bb, d, sd in changes if bb == b and abs(d) < sd)
        print(f"  B{b}: mean |d| {statistics.fmean(ds):.2f}, mean sd {statistics.fmean(sds):.2f}, "
              f"|d| < sd on {below}/{len(ds)} tasks")


def _walk(task: str, strategy: str, action: Sequence[float], seed: int) -> float:
    """Reduction [%] of ``action`` walked on ``task`` (0 if infeasible: the exoskeleton is switched off)."""
    import gymnasium as gym

    env = gym.make("exo_gym/EnergyShaping-v0", strategy=strategy, task=task)
    env.reset(seed=seed)
    _, _, _, _, info = env.step(np.asarray(action, dtype=np.float32))
    env.close()
    red = info.get("reduction")
    return 100.0 * float(red) if info.get("feasible", True) and red is not None and np.isfinite(red) else 0.0


def _timed_ask(agent: Any, log: list[tuple[int, float, bool, bool]]) -> None:
    """Wrap ``agent.ask`` to log (told trials, CPU seconds, GP updated, hyperparameters fitted) per ask."""
    ask = agent.ask

    def timed(n: int, obs: Any = None) -> Any:
        told, held, fits = len(agent._y), agent._n_fitted, agent.n_hyperparameter_fits
        t0 = time.process_time()
        out = ask(n, obs)
        log.append((told, time.process_time() - t0, agent._n_fitted != held, agent.n_hyperparameter_fits != fits))
        return out

    agent.ask = timed


def _fit_costs(logs: dict[str, list[tuple[int, float, bool, bool]]]) -> dict[str, float]:
    """Least squares of :data:`agents.benchmark.schedule.CBO_COSTS`' model to the logged GP asks (m = n / 1000)."""
    rows, ys = [], []
    for name, log in logs.items():
        warm = bool(VARIANTS[name].get("fit_from_last"))
        first = True
        for n, sec, updated, fitted in log:
            if not updated and n < 2:
                continue  # a Sobol point
            m = n / 1000
            cold_fit = fitted and (first or not warm)
            warm_fit = fitted and not cold_fit
            first = first and not fitted
            rows.append([1.0, m**2, updated, updated * m**3, cold_fit, cold_fit * m**3, warm_fit, warm_fit * m**3])
            ys.append(sec)
    coef, *_ = np.linalg.lstsq(np.array(rows, dtype=float), np.array(ys), rcond=None)
    names = ["ask0", "ask2", "update0", "update3", "fit0", "fit3", "warm0", "warm3"]
    return dict(zip(names, (float(c) for c in coef)))


def cbo(args: argparse.Namespace) -> None:
    import agents
    from agents.benchmark.transfer import _observations
    from agents.benchmark.transfer_tasks import TaskSetEnv
    from exo_gym.tasks import suite

    train = [t.name for t in suite(args.suite, "train")]
    held = [t.name for t in suite(args.suite, "held-out")]
    spec = {"env_id": "exo_gym/EnergyShaping-v0", "env_kwargs": {}}
    obs = _observations(held, spec, args.strategy)
    oracle_red: dict[tuple[str, int], float] = {}
    for t in held:
        for s in args.seeds:
            c = _oracle_run(t, args.strategy, s, args.oracle_budget)
            oracle_red[(t, s)] = max(c[-1], 0.0)
    print(f"suite {args.suite} ({len(train)} train, {len(held)} held-out), strategy {args.strategy}, "
          f"{args.per_task} trials per training task, oracle {args.oracle_budget} trials, seeds {args.seeds}")
    print("oracle reduction [%] per held-out task, mean over seeds: "
          + ", ".join(f"{t} {statistics.fmean(oracle_red[(t, s)] for s in args.seeds):.2f}" for t in held))
    budget = args.per_task * len(train)
    logs: dict[str, list[tuple[int, float, bool, bool]]] = {}
    for name in args.variants:
        cpus, fits, regrets = [], [], []
        logs[name] = []
        for s in args.seeds:
            env = TaskSetEnv(train, "sample", env_id=spec["env_id"], env_kwargs={"strategy": args.strategy})
            options = dict(VARIANTS[name])
            if options.get("update_every") == "K":
                options["update_every"] = len(train)
            agent = agents.make("cbo", **options)
            log: list[tuple[int, float, bool, bool]] = []
            _timed_ask(agent, log)
            agents.run(agent, env, budget=budget, seed=s, on_error="raise")
            cpus.append(sum(sec for _, sec, _, _ in log))
            logs[name] += log
            fits.append(agent.n_hyperparameter_fits)
            for t, o in zip(held, obs):
                regrets.append(oracle_red[(t, s)] - _walk(t, args.strategy, agent.recommend(o), s))
            env.close()
        print(f"{name:12s} {VARIANTS[name]}: agent CPU {statistics.fmean(cpus):.1f} s per run of {budget} trials, "
              f"{statistics.fmean(fits):.0f} fits, zero-shot regret {statistics.fmean(regrets):.2f} +- "
              f"{statistics.stdev(regrets) / len(regrets) ** 0.5:.2f} points (mean +- se over {len(regrets)} task x "
              f"seed); per task x seed: {' '.join(f'{r:.2f}' for r in regrets)}", flush=True)
    costs = _fit_costs(logs)
    print("CBO_COSTS fit (s, m = told / 1000): " + ", ".join(f"{k} {v:.4g}" for k, v in costs.items()))


def cbo_costs(args: argparse.Namespace) -> None:
    """Time cbo's parts at n told trials (a synthetic reward, the suite's training tasks' observations)."""
    import gymnasium as gym

    import agents
    from agents.benchmark.transfer import _observations
    from exo_gym.strategies import get_strategy
    from exo_gym.tasks import suite

    train = [t.name for t in suite(args.suite, "train")]
    obs = _observations(train, {"env_id": "exo_gym/EnergyShaping-v0", "env_kwargs": {}}, args.strategy)
    d = get_strategy(args.strategy).dim
    env = gym.make("exo_gym/EnergyShaping-v0", strategy=args.strategy)
    rng = np.random.default_rng(0)
    print(f"cbo's parts [s of CPU] on strategy {args.strategy} ({d} parameters), {len(train)} contexts of suite "
          f"{args.suite} ({obs.shape[1]} features)")
    for n in args.told:
        agent = agents.make("cbo", seed=0, n_initial_points=n + 10, refit_growth=1e9)
        agent.setup(env.action_space, env.observation_space, observation=obs[0])
        w = rng.normal(size=(obs.shape[1], d)) * 0.3
        for i in range(n):  # Sobol points told a smooth reward of (action, context) with an infeasible floor
            o = obs[rng.integers(len(obs))]
            a = agent.ask(1, o[None])[0]
            r = -1.0 + 0.5 * np.exp(-np.sum((a / env.action_space.high - o @ w) ** 2))
            agent.tell([a], [r if r > -1.2 else -3.0], [{"feasible": r > -1.2}])
        agent.n_initial_points = 0

        def step(tell: bool, agent: Any = agent) -> float:
            o = obs[rng.integers(len(obs))]
            t0 = time.process_time()
            if not tell:
                agent._best_action(o, "ucb")
                return time.process_time() - t0
            a = agent.ask(1, o[None])[0]
            sec = time.process_time() - t0
            agent.tell([a], [-1.0], [{"feasible": True}])
            return sec

        cold = step(True)  # update + cold fit + ask
        agent.refit_growth = 1e9
        update = step(True)  # update + ask
        ask = statistics.fmean(step(False) for _ in range(3))  # the UCB's optimisation only (the GP held)
        agent.fit_from_last, agent.refit_growth = True, 0.0
        warm = step(True)  # update + warm fit + ask
        print(f"n {n:5d}: ask {ask:.3f}, update {update - ask:.3f}, cold fit {cold - update:.3f}, "
              f"warm fit {warm - update:.3f}", flush=True)


def units(args: argparse.Namespace) -> None:
    import tempfile

    from agents.benchmark.store import Store
    from agents.benchmark.transfer import TRANSFER_PRESETS, phase1_units, phase2_units, run_unit, unit_seconds

    full = TRANSFER_PRESETS["full"]
    config = full.replace(strategies=(args.strategy,), seeds=(0,), budget=args.budget or full.budget,
                          oracle_budget=full.oracle_budget)
    folder = tempfile.mkdtemp(prefix="transfer-units-")
    store = Store(folder)

    def run(u: Any) -> dict[str, Any]:
        uid = store.ensure_unit(track="transfer", key=u.key, phase=u.phase, kind=u.kind, method=u.method,
                                strategy=u.strategy, seed=u.seed, task=u.task, spec=u.spec, invocation_id=None)
        t0, w0 = time.process_time(), time.perf_counter()
        out = run_unit(u, uid, [], ("store", folder))
        cpu, wall = time.process_time() - t0, time.perf_counter() - w0
        print(f"{u.key:52s} estimate {unit_seconds(u):7.1f} s, measured CPU {cpu:7.1f} s (wall {wall:.0f} s under "
              f"this load; {out['status']}{'' if out['error'] is None else ': ' + out['error']})", flush=True)
        return out

    wanted = [w for w in ("optimum", "oneset|s{s}|seed0|mean") if w.split("|")[0] in args.run]
    wanted += [f"context|s{{s}}|seed0|{a}" for a in args.run if a in config.context_agents]
    results = {}
    for u in phase1_units(config):
        if any(u.key.startswith(w.format(s=args.strategy)) for w in wanted):
            wanted = [w for w in wanted if not u.key.startswith(w.format(s=args.strategy))]
            results[u.key] = run(u)["result"]
    done = {k: v for k, v in results.items() if v is not None}
    wanted2 = [w for w in ("matrix", "heldout|", "adapt|*|cold", "adapt|*|cold|bo-optuna") if w.split("|")[0] in args.run]
    for u in phase2_units(config, done):
        kind = u.key.split("|")[0]
        tag = {"matrix": "matrix", "heldout": "heldout|"}.get(kind) or (
            "adapt|*|cold" + ("" if u.spec["agent"] == "cmaes" else "|bo-optuna") if u.method == "cold" else None)
        if tag in wanted2:
            wanted2.remove(tag)
            run(u)


def _csv(kind: type) -> Any:
    return lambda s: [kind(x) for x in s.split(",") if x]


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="what", required=True)
    o = sub.add_parser("oracle")
    o.add_argument("--strategy", default="3")
    o.add_argument("--seeds", type=_csv(int), default=[0, 1, 2])
    o.add_argument("--budgets", type=_csv(int), default=[30, 60, 120])
    o.add_argument("--tasks", type=_csv(str), default=["slope-0.040", "slope+0.120", "slope+0.000-speed+10%",
                                                       "slope+0.150-speed+10%", "subject-M01", "subject-WBDS03",
                                                       "impaired-ankle50", "impaired-swing_knee60"])
    c = sub.add_parser("cbo")
    c.add_argument("--strategy", default="3")
    c.add_argument("--suite", default="impaired")
    c.add_argument("--seeds", type=_csv(int), default=[0, 1])
    c.add_argument("--per-task", type=int, default=20)
    c.add_argument("--oracle-budget", type=int, default=60)
    c.add_argument("--variants", type=_csv(str), default=list(VARIANTS))
    k = sub.add_parser("cbo-costs")
    k.add_argument("--strategy", default="3")
    k.add_argument("--suite", default="all")
    k.add_argument("--told", type=_csv(int), default=[250, 500, 1000, 2000, 3000])
    u = sub.add_parser("units")
    u.add_argument("--strategy", default="3")
    u.add_argument("--budget", type=int, default=None, help="another one-set budget (contextual: x 64 trials)")
    u.add_argument("--run", type=_csv(str), default=["optimum", "oneset", "cbo", "matrix", "heldout", "adapt"],
                   help="the units to run: optimum, oneset (the mean's), a contextual agent's name, matrix, heldout "
                   "(the mean's one set walked), adapt (a cold start by each optimiser)")
    args = p.parse_args(argv)
    {"oracle": oracle, "cbo": cbo, "cbo-costs": cbo_costs, "units": units}[args.what](args)


if __name__ == "__main__":
    main()
