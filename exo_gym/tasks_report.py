"""The tables of ``exo-gym tasks``: every suite's tasks (:func:`~exo_gym.tasks_report.table`), and one shaping
point across a suite's tasks (:func:`~exo_gym.tasks_report.spread`)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from . import tasks as tasks_module
from .cost import step_cost
from .errors import ArgumentError
from .limit_cycle import PRECISE
from .simulation import simulate_step, state_to_reduced
from .strategies import TABLE_III, get_strategy
from .tasks import KINDS, Task, failed_tasks, suite
from .trial import evaluate
from .validation import count

__all__ = ["spread", "table"]


def _passive_step(task: Task) -> tuple[float, float]:
    """(cost (11), ||P(x) - x||_inf in the 12 free coordinates) of one step from the shipped state."""
    res = simulate_step(task.state, task.params, task.gains, None, PRECISE)
    if not res.ok:
        return float("nan"), float("inf")
    cost = float(step_cost(res, task.params).sum())
    resid = float(np.max(np.abs(state_to_reduced(res.state_post) - state_to_reduced(task.state))))
    return cost, resid


def table(suites: Sequence[str] | None = None) -> str:
    """The table of the built-in suites ``suites`` (default: every kind, and the summary of suite
    ``"all"`` and of the failed tasks), from the shipped data plus one step per task.

    :raises ArgumentError: an unknown suite name (the message lists the known ones)
    """
    head = (f"{'task':<28}{'split':<10}{'subject':<9}{'slope':>8}{'speed':>8}{'period':>8}{'step':>8}"
            f"{'|eig|':>7}{'J pass':>9}{'|P(x)-x|':>10}")
    units = f"{'':<28}{'':<10}{'':<9}{'rad':>8}{'m/s':>8}{'s':>8}{'m':>8}{'':>7}{'':>9}{'':>10}"
    if suites is not None:
        known = tasks_module.SUITES
        unknown = [name for name in suites if name not in known]
        if unknown:
            raise ArgumentError(f"unknown suite {', '.join(map(repr, unknown))}; known: {', '.join(known)}")
    lines = []
    for kind in KINDS if suites is None else suites:
        tasks, held = suite(kind), {t.name for t in suite(kind, "held-out")}
        lines += ["", f"suite {kind!r}: {count(len(tasks), 'task')} ({len(held)} held out)", head, units]
        for t in tasks:
            cost, resid = _passive_step(t)
            lines.append(
                f"{t.name:<28}{'held-out' if t.name in held else 'train':<10}{t.subject:<9}{t.slope:+8.3f}"
                f"{t.speed:8.3f}{t.period:8.3f}{t.step_length:8.3f}{t.max_abs_eig:7.3f}{cost:9.5f}{resid:10.1e}"
            )
    if suites is not None:
        return "\n".join(lines[1:])
    every = suite("all")
    slopes = [t.slope for t in every]
    lines += [
        "",
        f"suite 'all': {len(every)} tasks ({len(suite('all', 'held-out'))} held out), "
        f"{len({t.subject for t in every})} subjects, slopes {min(slopes):+.3f} to {max(slopes):+.3f} rad, "
        f"speeds {min(t.speed for t in every):.3f} to {max(t.speed for t in every):.3f} m/s, "
        f"max |eig| <= {max(t.max_abs_eig for t in every):.3f}",
    ]
    failed = failed_tasks()
    lines.append(f"failed to synthesise: {len(failed)}")
    lines += [f"  {r.get('name')} ({r.get('kind')}): {r.get('reason')}" for r in failed]
    return "\n".join(lines[1:])


def spread(suite_name: str = "subjects", strategy: int = 6, point: str = "cmaes") -> str:
    """Torque reduction of one fixed shaping point (Table III's ``point`` for strategy 6) on every
    task of a suite, and its spread."""
    s = get_strategy(strategy)
    x = TABLE_III[point]
    lines = [f"strategy {s.name}, Table III {point} point, on suite {suite_name!r}:",
             f"{'task':<28}{'subject':<9}{'feasible':<10}{'reduction':>10}"]
    red = []
    for t in suite(suite_name):
        r = evaluate(s, x, task=t)
        row = f"{t.name:<28}{t.subject:<9}{r.feasible!s:<10}"
        if r.feasible:
            red.append(100 * r.reduction)
            lines.append(f"{row}{100 * r.reduction:9.1f} %")
        else:
            lines.append(f"{row}{'-':>10}    {r.reason}")
    n = len(suite(suite_name))
    if red:
        a = np.array(red)
        lines.append(f"feasible on {len(a)}/{n}; reduction min {a.min():.1f} %, max {a.max():.1f} %, "
                     f"mean {a.mean():.1f} %, sd {a.std(ddof=1) if len(a) > 1 else 0.0:.1f} points")
    else:
        lines.append(f"feasible on 0/{n}")
    lines.append("the same point on scaled copies of the model (Task.scaled(slope, mass_scale, leg_scale)):")
    for mass, leg in ((0.7, 1.0), (1.0, 1.0), (1.4, 1.0), (1.0, 0.85), (1.0, 1.15)):
        r = evaluate(s, x, task=Task.scaled(0.095, mass, leg))
        what = f"{100 * r.reduction:.3f} %" if r.feasible else f"infeasible ({r.reason})"
        lines.append(f"  mass_scale {mass:<5} leg_scale {leg:<5} {what}")
    return "\n".join(lines)
