"""The compiled Dormand-Prince 5(4) integrator of one contact phase, with dense output and event location.

The Butcher tableau, the embedded error weights and the quartic dense-output matrix are those of
:class:`scipy.integrate.RK45` (the same method as ``solve_ivp(method="RK45")``: Dormand and Prince's
coefficients and Shampine's dense output, written here as the exact fractions, so that importing exo_gym
does not import scipy.integrate, about half a second of every process's start; ``tests/test_simulation.py``
checks them bit for bit against scipy's), so the numbers are scipy's; only the loop is compiled here,
because a Python-level step costs tens of microseconds and a walking step takes hundreds of them (the
model guide's decisions, "A compiled integrator"). The step-size rule is
scipy's too: RMS error norm over ``atol + rtol * max(|y|, |y_new|)``, safety 0.9, factors in [0.2, 10].
"""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT
from .events import check, crossed, event_at, write_row
from .layout import (
    N_DYN,
    N_Y,
    O_ATOL,
    O_H0,
    O_HMAX,
    O_RECORD,
    O_RTOL,
    O_TMAX,
    O_UMAX,
    Q_RES,
    S_ACCEPTED,
    S_EVALS,
    S_REJECTED,
    S_UABS,
    S_UREQ,
)
from .outcomes import NOT_PD, OK, STEP_UNDERFLOW, SWING_BELOW, TIMEOUT
from .phases import FLAT, TOE
from .rhs import EXO_SHAPING, rhs_into
from .shaping import shaped_inertia_is_pd

# rows 1..5: the stages' A; row 6: the weights B (the first-same-as-last stage is y_new)
RK_AB = np.array([
    [0, 0, 0, 0, 0, 0],
    [1 / 5, 0, 0, 0, 0, 0],
    [3 / 40, 9 / 40, 0, 0, 0, 0],
    [44 / 45, -56 / 15, 32 / 9, 0, 0, 0],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0, 0],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656, 0],
    [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84],
], dtype=np.float64)
RK_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40], dtype=np.float64)  # (7,)
RK_P = np.array([  # (7, 4)
    [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
    [0, 0, 0, 0],
    [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
    [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
    [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
    [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
    [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
], dtype=np.float64)
N_STAGES = 6
ERROR_EXPONENT = -1.0 / 5.0
SAFETY = 0.9
MIN_FACTOR = 0.2
MAX_FACTOR = 10.0


@nb.njit(**JIT)
def step_factor(err_norm, rejected_before):
    """Multiplier of the step size after a step with this error norm."""
    if err_norm == 0.0:
        f = MAX_FACTOR
    elif err_norm < 1.0:
        f = min(MAX_FACTOR, SAFETY * err_norm**ERROR_EXPONENT)
    else:
        f = max(MIN_FACTOR, SAFETY * err_norm**ERROR_EXPONENT)
    if rejected_before and err_norm < 1.0:
        f = min(1.0, f)
    return f


@nb.njit(**JIT)
def dense_coefficients(K):
    """Q = K^T P (n, 4) of the quartic interpolant, from the 7 stage derivatives K (7, n)."""
    n = K.shape[1]
    Q = np.zeros((n, 4))
    for i in range(n):
        for s in range(7):
            for j in range(4):
                Q[i, j] += K[s, i] * RK_P[s, j]
    return Q


@nb.njit(**JIT)
def dense_eval(y0, h, Q, theta):
    """y(t0 + theta h) from the interpolant of the step [t0, t0 + h], 0 <= theta <= 1."""
    p1 = theta
    p2 = p1 * theta
    p3 = p2 * theta
    p4 = p3 * theta
    out = np.empty_like(y0)
    for i in range(y0.shape[0]):
        out[i] = y0[i] + h * (Q[i, 0] * p1 + Q[i, 1] * p2 + Q[i, 2] * p3 + Q[i, 3] * p4)
    return out


@nb.njit(**JIT)
def integrate_phase(t0, y0, phase, p, gains, exo_mode, exo_par, opts, rec, n_rec, stats, out, ws):
    """Integrate one phase until its event. Returns (code, t, y, n_rec).

    ``stats`` (:data:`~exo_gym.kernels.layout.STATS`) is updated in place. ``rhs_into`` is called only
    here and in :func:`~exo_gym.kernels.step.step_kernel` (every compiled caller re-optimises it: compile time)."""
    rtol, atol, t_max, h_max, u_max = opts[O_RTOL], opts[O_ATOL], opts[O_TMAX], opts[O_HMAX], opts[O_UMAX]
    record = opts[O_RECORD] > 0.0
    t = t0
    y = y0.copy()
    dy_s, lam, tau_h, u = out
    K = np.zeros((N_STAGES + 1, N_Y))
    ys = np.empty(N_Y)
    y_new = np.empty(N_Y)
    if rhs_into(y, phase, p, gains, exo_mode, exo_par, u_max, K[0], lam, tau_h, u, ws) != OK:
        return NOT_PD, t, y, n_rec
    g0, _ = event_at(y, phase, p, lam)
    # the phase may be over at its start (e.g. phi >= slope right after heel strike)
    if phase == TOE:
        if g0 <= 0.0:
            return SWING_BELOW, t, y, n_rec
    elif g0 >= 0.0:
        return OK, t, y, n_rec
    stats[S_EVALS] += 1
    u_req = ws[7]
    shaping = exo_mode == EXO_SHAPING
    h = min(opts[O_H0], h_max)
    rejected = False
    while True:
        if t >= t_max:
            return TIMEOUT, t, y, n_rec
        h = min(h, h_max, t_max - t + 1e-12)
        if h < 1e-12:
            return STEP_UNDERFLOW, t, y, n_rec
        # stages 1..6; the last one (row B of the tableau) is y_new itself (first-same-as-last)
        status = OK
        for s in range(1, N_STAGES + 1):
            for i in range(N_Y):
                acc = 0.0
                for j in range(s):
                    acc += RK_AB[s, j] * K[j, i]
                ys[i] = y[i] + h * acc
            status = rhs_into(ys, phase, p, gains, exo_mode, exo_par, u_max, K[s], lam, tau_h, u, ws)
            if status != OK:
                break
        if status != OK:
            return status, t, y, n_rec
        y_new[:] = ys
        stats[S_EVALS] += N_STAGES
        en = 0.0
        for i in range(N_DYN):
            e = 0.0
            for s in range(N_STAGES + 1):
                e += RK_E[s] * K[s, i]
            e *= h / (atol + rtol * max(abs(y[i]), abs(y_new[i])))
            en += e * e
        en = np.sqrt(en / N_DYN)
        if not np.isfinite(en):
            en = 1e10
        if en >= 1.0:
            stats[S_REJECTED] += 1
            h *= step_factor(en, rejected)
            rejected = True
            continue
        stats[S_ACCEPTED] += 1
        for j in range(5):
            stats[S_UABS + j] = max(stats[S_UABS + j], abs(u[j]))
            stats[S_UREQ + j] = max(stats[S_UREQ + j], abs(u_req[j]))
        # the paper's eig(M~) > 0 along the trajectory (ws[0] holds M at y_new)
        if shaping and not shaped_inertia_is_pd(ws[0], exo_par, phase, ws[6][3]):
            return NOT_PD, t + h, y_new.copy(), n_rec
        # the last stage was evaluated at y_new: lam, tau_h and u hold its values
        g1, side = event_at(y_new, phase, p, lam)
        if phase == TOE and g0 < 0.0 and g1 >= 0.0 and side < 0.0:
            return SWING_BELOW, t + h, y_new.copy(), n_rec
        if crossed(g0, g1, phase):
            Q = dense_coefficients(K)
            # Illinois (modified regula falsi) on theta in [0, 1]
            a, b, ga, gb = 0.0, 1.0, g0, g1
            side_ = 0
            theta = 1.0
            for _ in range(100):
                theta = (a * gb - b * ga) / (gb - ga)
                yt = dense_eval(y, h, Q, theta)
                if phase == FLAT:  # the centre-of-pressure event needs the multipliers at yt
                    rhs_into(yt, phase, p, gains, exo_mode, exo_par, u_max, dy_s, lam, tau_h, u, ws)
                gt, _ = event_at(yt, phase, p, lam)
                if gt == 0.0:
                    break
                if (gt > 0.0) == (gb > 0.0):
                    b, gb = theta, gt
                    if side_ == -1:
                        ga *= 0.5
                    side_ = -1
                else:
                    a, ga = theta, gt
                    if side_ == 1:
                        gb *= 0.5
                    side_ = 1
                if (b - a) * h < 1e-14:
                    break
            y_ev = dense_eval(y, h, Q, theta)
            t_ev = t + theta * h
            code = check(y_ev, phase, p, opts)
            if record:
                rhs_into(y_ev, phase, p, gains, exo_mode, exo_par, u_max, dy_s, lam, tau_h, u, ws)
                n_rec = write_row(rec, n_rec, t_ev, y_ev, phase, p, lam, tau_h, u, dy_s[Q_RES])
            return code, t_ev, y_ev, n_rec
        t += h
        y[:] = y_new
        K[0] = K[N_STAGES]
        g0 = g1
        code = check(y, phase, p, opts)
        if record:
            n_rec = write_row(rec, n_rec, t, y, phase, p, lam, tau_h, u, K[0, Q_RES])
        if code != OK:
            return code, t, y, n_rec
        h *= step_factor(en, rejected)
        rejected = False
