"""``exo-gym speed``: the simulator's speed (timings, not a test).

Prints, after warm-up, the median wall time of one gait step, of one full passive trial (10 steps from
the nominal state plus a one-sided Poincaré stability check, 12 more steps), of trials with the
energy-shaping law on (``method="fixed"`` and ``"newton"``) and their ratio to the passive one, the
real-time factor, the compile time of a first call in a fresh process with an empty numba cache and with
a warm one, one strategy-3 trial through the Gymnasium environment against MuJoCo's Walker2d-v5
simulating the same walking time, and four shaped points by method and rtol (1e-6, 1e-4): time, steps,
reduction against the limit cycle's at rtol 1e-6, and the residual ||P(x) - x|| of the scored step's start.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile

from . import args as cli_args

NAME = "speed"
HELP = "the simulator's speed: one step, one trial, a shaped trial"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym speed``."""
    from exo_gym.simulation import SimOptions

    parser.add_argument("--repeat", type=cli_args.bounded_int(1, 10_000), default=30, help="timed repetitions")
    parser.add_argument("--rtol", type=cli_args.positive_float, default=SimOptions().rtol, help="integrator rtol")
    parser.add_argument("--no-compile", action="store_true", help="skip the fresh-process compile measurement")


def _line(label: str, text: str) -> None:
    print(f"{label:<50s}: {text}")


def run(args: argparse.Namespace) -> int:
    """Measure and print the figures; returns the exit status."""
    from exo_gym.gait import nominal_gait
    from exo_gym.simulation import SimOptions, simulate_step
    from exo_gym.speed import MUJOCO_SECONDS, env_vs_mujoco, first_call_time, four_points, median_time, trial
    from exo_gym.strategies import TABLE_III
    from exo_gym.trial import evaluate
    from exo_gym.trial_config import METHODS, TrialConfig

    opts = SimOptions(rtol=args.rtol, atol=args.rtol / 10, record=False)
    if not args.no_compile:
        with tempfile.TemporaryDirectory() as d:
            cold = first_call_time(d)
            warm = first_call_time(d)
        _line("first call, empty numba cache", f"{cold:8.2f} s  (compile, once)")
        _line("first call, warm numba cache", f"{warm:8.2f} s  (every later process)")
    gait = nominal_gait()
    x = gait.state
    simulate_step(x, options=opts)  # warm-up
    trial(x, opts)
    step = median_time(lambda: simulate_step(x, options=opts), args.repeat)
    rec = median_time(lambda: simulate_step(x, options=SimOptions(rtol=args.rtol, atol=args.rtol / 10)), args.repeat)
    full = median_time(lambda: trial(x, opts), max(3, args.repeat // 5))
    shaped = {}
    probes = (("strategy 1 (hand-tuned)", "1", None), ("strategy 6 at 1 (u = 0)", "6", None),
              ("strategy 6 at Table III (CMA-ES)", "6", TABLE_III["cmaes"]))
    for label, name, xs in probes:
        configs = {m: TrialConfig(method=m) for m in METHODS}
        results = {m: evaluate(name, xs, config=configs[m]) for m in METHODS}  # also the warm-up
        times: dict[str, list[float]] = {m: [] for m in METHODS}
        for _ in range(max(3, args.repeat // 5)):  # the two methods interleaved
            for m in METHODS:
                times[m].append(median_time(lambda n=name, v=xs, c=configs[m]: evaluate(n, v, config=c), 1))
        for m in METHODS:
            shaped[f"{label}, {m}"] = (statistics.median(times[m]), results[m])
    versus = env_vs_mujoco(args.repeat)
    points = four_points(max(3, args.repeat // 10))
    r = simulate_step(x, options=opts)
    _line("integrator", f"Dormand-Prince 5(4), rtol {opts.rtol:g}, atol {opts.atol:g}")
    _line("one step", f"{step * 1e3:8.3f} ms median  ({r.n_evals} dynamics evaluations, {step / r.n_evals * 1e9:.0f} ns each)")
    _line("one step with record", f"{rec * 1e3:8.3f} ms median")
    _line("one full passive trial (10 + 12 steps)", f"{full * 1e3:8.1f} ms median  (max |eig| {trial(x, opts):.4f})")
    for label, (t, r) in shaped.items():
        _line(f"trial, {label}", f"{t * 1e3:8.1f} ms median  ({t / full:.2f} x passive; {r.steps_walked} steps; "
              f"reduction {r.reduction:.6f}, max |eig| {r.max_abs_eigenvalue:.4f}; {r.reason})")
    mj = versus["mujoco"]
    for m in METHODS:
        t = versus[m]
        ratio = f"{t / mj:.2f} x MuJoCo" if math.isfinite(mj) else "no MuJoCo"
        _line(f"env strategy-3 trial, {m}", f"{t * 1e3:8.1f} ms median  ({versus[f'steps {m}']:.0f} steps; {ratio})")
    if math.isfinite(mj):
        _line(f"MuJoCo Walker2d-v5, {MUJOCO_SECONDS:g} s of mj_step", f"{mj * 1e3:8.1f} ms median")
    else:
        _line("MuJoCo Walker2d-v5", 'not measured (pip install "exo_gym[speed]" brings mujoco)')
    for label, variant, t, delta, r in points:
        _line(f"issue 16 point {label}, {variant}", f"{t * 1e3:8.1f} ms median  ({r.steps_walked} steps; reduction "
              f"{r.reduction:.6f}, {delta:+.1e} from newton 1e-6; residual {r.fixed_point_residual:.0e}; {r.reason})")
    _line("real-time factor", f"{gait.period / step:8.1f} x  (simulated {gait.period:.4f} s per step)")
    return 0
