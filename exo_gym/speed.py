"""``exo-gym speed``: the simulator's speed (a benchmark, not a test).

Prints, after warm-up, the median wall time of one gait step, of one full passive trial (10 steps from
the nominal state plus a one-sided Poincaré stability check, 12 more steps), of the same trial with the
energy-shaping law on (:func:`exo_gym.trial.evaluate`) and their ratio, the real-time factor, and the
compile time of a first call in a fresh process with an empty numba cache, and with a warm one.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from .command_line import positive_int
from .gait import nominal_gait, poincare_jacobian
from .simulation import SimOptions, simulate_step, walk
from .strategies import TABLE_III
from .trial import evaluate

#: The subcommand's one-line help (``exo-gym --help``).
HELP = "the simulator's speed: one step, one trial, a shaped trial"

_FIRST_CALL = (
    "import time; t = time.perf_counter(); import numpy as np; "
    "from exo_gym.simulation import simulate_step; from exo_gym.gait import REFERENCE_POST_IMPACT; "
    "simulate_step(REFERENCE_POST_IMPACT); print(time.perf_counter() - t)"
)


def _first_call(cache_dir: str) -> float:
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


def _median_time(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym speed``; sets ``func`` to :func:`run`."""
    ap.add_argument("--repeat", type=positive_int, default=30, help="timed repetitions (default 30)")
    ap.add_argument("--rtol", type=float, default=SimOptions().rtol, help="integrator rtol (default: SimOptions)")
    ap.add_argument("--no-compile", action="store_true", help="skip the fresh-process compile measurement")
    ap.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Measure and print the figures; returns the exit status."""
    opts = SimOptions(rtol=args.rtol, atol=args.rtol / 10, record=False)
    if not args.no_compile:
        with tempfile.TemporaryDirectory() as d:
            cold = _first_call(d)
            warm = _first_call(d)
        print(f"first call, empty numba cache : {cold:8.2f} s  (compile, once)")
        print(f"first call, warm numba cache  : {warm:8.2f} s  (every later process)")
    gait = nominal_gait()
    x = gait.state
    simulate_step(x, options=opts)  # warm-up
    trial(x, opts)
    step = _median_time(lambda: simulate_step(x, options=opts), args.repeat)
    rec = _median_time(lambda: simulate_step(x, options=SimOptions(rtol=args.rtol, atol=args.rtol / 10)), args.repeat)
    full = _median_time(lambda: trial(x, opts), max(3, args.repeat // 5))
    shaped = {}
    probes = (("strategy 1 (hand-tuned)", "1", None), ("strategy 6 at 1 (u = 0)", "6", None),
              ("strategy 6 at Table III (CMA-ES)", "6", TABLE_III["cmaes"]))
    for label, name, xs in probes:
        evaluate(name, xs)  # warm-up
        shaped[label] = (_median_time(lambda n=name, v=xs: evaluate(n, v), max(3, args.repeat // 5)), evaluate(name, xs))
    r = simulate_step(x, options=opts)
    print(f"integrator                    : Dormand-Prince 5(4), rtol {opts.rtol:g}, atol {opts.atol:g}")
    print(f"one step                      : {step * 1e3:8.3f} ms median  ({r.n_evals} dynamics evaluations, "
          f"{step / r.n_evals * 1e9:.0f} ns each)")
    print(f"one step with record          : {rec * 1e3:8.3f} ms median")
    print(f"one full trial (10 + 12 steps): {full * 1e3:8.1f} ms median  (max |eig| {trial(x, opts):.4f})")
    for label, (t, r) in shaped.items():
        print(f"shaped trial, {label:33s}: {t * 1e3:8.1f} ms median  ({t / full:.2f} x passive; {r.reason})")
    print(f"real-time factor              : {gait.period / step:8.1f} x  (simulated {gait.period:.4f} s per step)")
    return 0
