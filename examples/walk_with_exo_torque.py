"""Walk the nominal gait with a hand-written exoskeleton torque and compare the human's effort.

Run: python examples/walk_with_exo_torque.py   (about 2 s after the first compile)
"""

import numpy as np

from exo_gym import JOINTS, BipedParams, SimOptions, nominal_gait, walk


def knee_assist(q: np.ndarray, dq: np.ndarray, phase: str) -> np.ndarray:
    """A small virtual spring at the stance knee during flat foot [N m]; nothing elsewhere."""
    u = np.zeros(5)
    if phase == "flat":
        u[1] = -60.0 * (q[4] + 0.06)
    return u


def main() -> None:
    params = BipedParams()
    gait = nominal_gait(params)
    print("passive gait:", gait.summary())
    options = SimOptions(u_max=50.0)
    for name, exo in (("passive", None), ("knee assist", knee_assist)):
        w = walk(gait.state, 10, params, exo=exo, options=options)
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


if __name__ == "__main__":
    main()
