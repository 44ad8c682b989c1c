"""The simulator's speed, measured for ``exo-gym speed`` (timings, not a test).

Prints, after warm-up, the median wall time of one gait step, of one full passive trial (10 steps from
the nominal state plus a one-sided Poincaré stability check, 12 more steps), of trials with the
energy-shaping law on (:func:`exo_gym.trial.evaluate`, ``method="fixed"`` and ``"newton"``) and their
ratio to the passive one, the real-time factor, the compile time of a first call in a fresh process with
an empty numba cache and with a warm one, and issue 16's comparison: one strategy-3 trial through the
Gymnasium environment (a random action of magnitude 0.2 around identity) with either trial method,
against MuJoCo's Walker2d-v5 simulating the same walking time (:data:`MUJOCO_SECONDS` of ``mj_step``),
timed interleaved in one loop, and issue 16's four shaped points (:data:`FOUR_POINTS`) by method and
rtol (1e-6, 1e-4): time, steps, reduction against the limit cycle's at rtol 1e-6, and the residual
``||P(x) - x||`` of the scored step's start.
"""

from __future__ import annotations

import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

from .limit_cycle import poincare_jacobian
from .simulation import SimOptions, simulate_step, walk
from .strategies import TABLE_III, get_strategy
from .trial import TrialResult, evaluate
from .trial_config import METHODS, SATURATION, TrialConfig

#: Simulated time of the MuJoCo reference [s]: a trial's 10 steps of the passive gait (period 0.556 s),
#: rounded as in issue 16.
MUJOCO_SECONDS = 5.5
#: The env trial's actions: identity plus a uniform draw of this magnitude per coordinate (action units).
ACTION_MAGNITUDE = 0.2

_FIRST_CALL = (
    "import time; t = time.perf_counter(); import numpy as np; "
    "from exo_gym.simulation import simulate_step; from exo_gym.gait import REFERENCE_POST_IMPACT; "
    "simulate_step(REFERENCE_POST_IMPACT); print(time.perf_counter() - t)"
)


def first_call_time(cache_dir: str) -> float:
    """Wall time [s] of the first :func:`~exo_gym.simulation.simulate_step` in a fresh process whose numba cache
    is ``cache_dir``."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    out = subprocess.run([sys.executable, "-c", _FIRST_CALL], env=env, capture_output=True, text=True, check=True)
    return float(out.stdout.strip().splitlines()[-1])


def trial(state: np.ndarray, options: SimOptions, n_steps: int = 10) -> float:
    """10 steps, then the max |eigenvalue| of the one-sided Poincaré Jacobian at the last state."""
    w = walk(state, n_steps, options=options)
    if not w.ok:
        return float("nan")
    x = w.final_state
    image = simulate_step(x, options=options).state_post
    J = poincare_jacobian(
        x, options=options, eps=1e-6, central=False, image=np.concatenate([image[2:8], image[10:16]])
    )
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def median_time(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time [s] of ``repeat`` calls of ``fn``."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _mujoco_walker() -> Callable[[], None] | None:
    """One run of MuJoCo's Walker2d-v5 over :data:`MUJOCO_SECONDS` by ``mj_step`` (None without mujoco)."""
    try:
        import mujoco

        walker = gym.make("Walker2d-v5")
    except (ImportError, gym.error.DependencyNotInstalled):
        return None
    walker.reset(seed=0)
    model, data = walker.unwrapped.model, walker.unwrapped.data
    n = round(MUJOCO_SECONDS / model.opt.timestep)

    def run() -> None:
        mujoco.mj_resetData(model, data)
        for _ in range(n):
            mujoco.mj_step(model, data)

    return run


def env_vs_mujoco(repeat: int, seed: int = 0) -> dict[str, float]:
    """Median wall time [s] of one strategy-3 env trial per trial method and of the MuJoCo run
    (``"mujoco"``, NaN without mujoco), interleaved in one loop; ``"steps <method>"`` the median of
    the trial's simulated steps."""
    envs = {m: gym.make("exo_gym/EnergyShaping-S3-v0", trial=TrialConfig(method=m)) for m in METHODS}
    rng = np.random.default_rng(seed)
    a0 = next(iter(envs.values())).unwrapped.params_to_action(get_strategy(3).default)
    actions = [np.clip(a0 + rng.uniform(-ACTION_MAGNITUDE, ACTION_MAGNITUDE, a0.shape), -1, 1) for _ in range(repeat)]
    mj = _mujoco_walker()
    times: dict[str, list[float]] = {m: [] for m in (*METHODS, "mujoco")}
    steps: dict[str, list[int]] = {m: [] for m in METHODS}
    for k, a in enumerate([actions[0], *actions]):  # the first round is a warm-up
        for m, env in envs.items():
            env.reset(seed=seed)
            t0 = time.perf_counter()
            env.step(a)
            if k:
                times[m].append(time.perf_counter() - t0)
                steps[m].append(env.unwrapped.last_trial.steps_walked)
        if mj is not None:
            t0 = time.perf_counter()
            mj()
            if k:
                times["mujoco"].append(time.perf_counter() - t0)
    out = {m: statistics.median(v) if v else math.nan for m, v in times.items()}
    out.update({f"steps {m}": statistics.median(v) for m, v in steps.items()})
    return out


#: Issue 16's four shaped points: (label, strategy, parameters).
FOUR_POINTS = (
    ("6 Table III CMA-ES", "6", TABLE_III["cmaes"]),
    ("6 Table III BO", "6", TABLE_III["bo"]),
    ("3 (1.1, 1.1, 1.1, 0.9)", "3", (1.1, 1.1, 1.1, 0.9)),
    ("3 (0.9, 0.95, 1.1, 1.05)", "3", (0.9, 0.95, 1.1, 1.05)),
)


def four_points(repeat: int) -> list[tuple[str, str, float, float, TrialResult]]:
    """Issue 16's four points by method and rtol (1e-6, 1e-4): (point, "method rtol", median wall
    time [s], its reduction minus the newton rtol-1e-6 reduction, the result), timed interleaved."""
    variants = {f"{m} {rt:g}": TrialConfig(method=m, options=SimOptions(rtol=rt, atol=rt / 10, u_max=SATURATION))
                for m in METHODS for rt in (1e-6, 1e-4)}
    rows = []
    for label, name, xs in FOUR_POINTS:
        results = {k: evaluate(name, xs, config=c) for k, c in variants.items()}
        times: dict[str, list[float]] = {k: [] for k in variants}
        for _ in range(repeat):
            for k, c in variants.items():
                times[k].append(median_time(lambda n=name, v=xs, c=c: evaluate(n, v, config=c), 1))
        best = results["newton 1e-06"].reduction
        rows += [(label, k, statistics.median(times[k]), r.reduction - best, r) for k, r in results.items()]
    return rows
