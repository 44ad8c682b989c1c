"""
Walk with a hand-written exoskeleton torque
===========================================

Walk the nominal gait with a hand-written exoskeleton torque and compare the human's effort: a small
virtual spring at the stance knee during flat foot, against walking without the exoskeleton. The
figure shows the human's stance-knee torque over the last step of each walk.

Run: ``python examples/plot_walk_with_exo_torque.py [--steps N] [--stiffness K]``
"""

import argparse
from functools import partial

import matplotlib.pyplot as plt
import numpy as np

from exo_gym import JOINTS, BipedParams, SimOptions, nominal_gait, walk


def knee_assist(q: np.ndarray, dq: np.ndarray, phase: str, stiffness: float = 60.0) -> np.ndarray:
    """A small virtual spring [N m/rad] at the stance knee during flat foot [N m]; nothing elsewhere."""
    u = np.zeros(5)
    if phase == "flat":
        u[1] = -stiffness * (q[4] + 0.06)
    return u


def main() -> None:
    parser = argparse.ArgumentParser(description="Walk the nominal gait with a hand-written exoskeleton torque.")
    parser.add_argument("--steps", type=int, default=10, help="walking steps per walk (default 10)")
    parser.add_argument("--stiffness", type=float, default=60.0,
                        help="the knee spring's stiffness [N m/rad] (default 60)")
    args = parser.parse_args()
    if args.steps < 1:
        parser.error(f"--steps must be >= 1, got {args.steps}")
    params = BipedParams()
    gait = nominal_gait(params)
    print("passive gait:", gait.summary())
    options = SimOptions(u_max=50.0)
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for name, exo in (("passive", None), ("knee assist", partial(knee_assist, stiffness=args.stiffness))):
        w = walk(gait.state, args.steps, params, exo=exo, options=options)
        last = w.steps[-1]
        if not w.ok:
            print(f"{name:12s}: fell after {w.n_completed} steps ({w.reason})")
            continue
        cost = last.tau_h_sq / (last.duration * params.mgl**2)
        print(
            f"{name:12s}: period {last.duration:.4f} s, cost (11) {cost.sum():.5f}, "
            f"max |u| {last.u_abs_max.max():5.1f} N m, per joint "
            + ", ".join(f"{j} {c:.1e}" for j, c in zip(JOINTS, cost))
        )
        ax.plot(last.times - last.times[0], last.tau_h[:, JOINTS.index("stance_knee")], label=name)
    ax.set(xlabel="time in the last step [s]", ylabel="human stance-knee torque [N m]")
    ax.legend()
    fig.tight_layout()
    plt.show()


if __name__ == "__main__":
    main()
