"""Against the reference limit cycle of the same biped (read from ../shared, skipped when absent)."""

import numpy as np
import pytest

from exo_gym.biped import Biped
from exo_gym.model import BipedParams

SLOPE = 0.095


def _phase(x):
    if abs(x[0]) > 1e-9:
        return "toe"
    return "flat" if abs(x[2] - SLOPE) < 1e-7 else "heel"


def _times(xs):
    """The file stores no time column: dt ~ (dq . dq_mid) / |dq_mid|^2 between samples."""
    q, dq = xs[:, :8], xs[:, 8:]
    mid = 0.5 * (dq[1:] + dq[:-1])
    dt = np.einsum("ij,ij->i", np.diff(q, axis=0), mid) / np.einsum("ij,ij->i", mid, mid)
    return np.concatenate([[0.0], np.cumsum(dt)])


def _residuals(xs, biped, lf):
    """Unactuated-direction residual of M q'' + C dq + N in heel and toe contact (N m)."""
    t = _times(xs)
    out = {"heel": [], "toe": []}
    step = xs[:564]
    for i in range(1, len(step) - 1):
        ph = _phase(step[i])
        if ph == "flat" or _phase(step[i - 1]) != ph or _phase(step[i + 1]) != ph or t[i + 1] - t[i - 1] < 1e-9:
            continue
        q, dq = step[i, :8], step[i, 8:]
        qdd = (step[i + 1, 8:] - step[i - 1, 8:]) / (t[i + 1] - t[i - 1])
        f = biped.mass_matrix(q) @ qdd + biped.coriolis_vector(q, dq) + biped.gravity(q)
        if ph == "heel":
            out[ph].append(f[2])
        else:  # the free direction of the toe contact: E's phi column
            out[ph].append(-lf * np.sin(q[2]) * f[0] + lf * np.cos(q[2]) * f[1] + f[2])
    return {k: np.abs(v) for k, v in out.items()}


def test_model_explains_reference_accelerations(reference_cycle):
    p = BipedParams()
    res = _residuals(reference_cycle, Biped(p), p.lf)
    wrong = _residuals(reference_cycle, Biped(p.replace(thigh_mass=1.1 * p.thigh_mass)), p.lf)
    for ph in ("heel", "toe"):
        assert len(res[ph]) > 100
        # finite-difference accelerations from non-uniform samples limit the residual, not the model
        assert np.median(res[ph]) < 0.01, (ph, np.median(res[ph]))
        assert np.median(wrong[ph]) > 10 * np.median(res[ph])


def test_nominal_gait_close_to_reference(reference_cycle, gait):
    xs = reference_cycle
    t = _times(xs)
    strikes = [i for i in range(1, len(xs)) if _phase(xs[i - 1]) == "toe" and _phase(xs[i]) == "heel"]
    i_end = strikes[0] - 1
    period = t[i_end] - t[0]
    biped = Biped()
    pre = xs[i_end, :8]
    sw = biped.points(pre)["swing_heel"] - biped.params.lf * np.array([np.cos(SLOPE), np.sin(SLOPE)])
    length = float(np.hypot(*sw))
    assert period == pytest.approx(0.54, abs=0.01)  # MODEL.md
    assert gait.period == pytest.approx(period, rel=0.05)
    assert gait.step_length == pytest.approx(length, rel=0.08)
    assert gait.speed == pytest.approx(length / period, rel=0.05)
    # the post-impact state starts from the same neighbourhood
    assert np.max(np.abs(gait.state[:8] - xs[0, :8])) < 0.05
