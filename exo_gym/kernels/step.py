"""The hybrid step in compiled code: heel contact, foot-flat impact, flat foot, toe contact, heel strike."""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT
from .contact import embed, foot_flat_impact, heel_strike_impact, relabel
from .dynamics import points
from .events import check, write_row
from .integrator import integrate_phase
from .layout import N_DYN, N_QUAD, N_REC, N_STATS, N_Y, NZ, O_RECORD, O_UMAX, P_SLOPE, Q_RES
from .outcomes import BACKWARD, OK
from .phases import FLAT, HEEL, TOE
from .rhs import make_workspace, rhs_into

__all__ = ["step_kernel"]


@nb.njit(**JIT)
def step_kernel(z0, dz0, p, gains, exo_mode, exo_par, opts, max_rec):
    """One hybrid step from a post-impact reduced state z0, dz0 (6,) (:func:`exo_gym.simulation.simulate_step`).

    Returns (code, duration [s], phase start times (4,), running integrals (N_QUAD,), state before and
    after heel strike (16,), heel-strike impulse (2,), record (n, N_REC), statistics (N_STATS,))."""
    rec = np.zeros((max_rec if opts[O_RECORD] > 0.0 else 0, N_REC))
    stats = np.zeros(N_STATS)
    t_phase = np.full(4, np.nan)  # start of heel, flat, toe; heel strike
    quad = np.zeros(N_QUAD)
    x_pre = np.full(16, np.nan)
    x_post = np.full(16, np.nan)
    impulse = np.full(2, np.nan)
    ws = make_workspace()
    out = (np.empty(N_Y), np.empty(3), np.empty(5), np.empty(5))
    # phases as run-time int64 values: literal constants would compile extra specialisations
    heel = np.int64(HEEL)
    flat = np.int64(FLAT)
    u_max = opts[O_UMAX]
    y = np.zeros(N_Y)
    y[:NZ] = z0
    y[NZ:N_DYN] = dz0
    t = 0.0
    n_rec = 0
    t_phase[0] = 0.0
    dy_s, lam, tau_h, u = out
    if opts[O_RECORD] > 0.0:
        rhs_into(y, heel, p, gains, exo_mode, exo_par, u_max, dy_s, lam, tau_h, u, ws)
        n_rec = write_row(rec, n_rec, t, y, heel, p, lam, tau_h, u, dy_s[Q_RES])
    code = check(y, heel, p, opts)
    if code != OK:
        return code, t, t_phase, quad, x_pre, x_post, impulse, rec[:n_rec].copy(), stats
    for phase in range(3):  # HEEL, FLAT, TOE
        code, t, y, n_rec = integrate_phase(t, y, phase, p, gains, exo_mode, exo_par, opts, rec, n_rec, stats, out, ws)
        if code != OK:
            quad[:] = y[N_DYN:]
            return code, t, t_phase, quad, x_pre, x_post, impulse, rec[:n_rec].copy(), stats
        q, dq = embed(y[:NZ], y[NZ:N_DYN], phase, p)
        if phase == HEEL:
            # foot-flat impact; the reduced state keeps phi = slope, phi' = 0
            q[2] = p[P_SLOPE]
            dq = foot_flat_impact(q, dq, p)
            y[0] = p[P_SLOPE]
            y[NZ:N_DYN] = dq[2:]
            y[NZ] = 0.0
            if opts[O_RECORD] > 0.0:
                rhs_into(y, flat, p, gains, exo_mode, exo_par, u_max, dy_s, lam, tau_h, u, ws)
                n_rec = write_row(rec, n_rec, t, y, flat, p, lam, tau_h, u, dy_s[Q_RES])
        elif phase == TOE:
            x_pre[:8] = q
            x_pre[8:] = dq
            pts = points(q, p)
            if pts[6, 0] - pts[7, 0] > 0.0:
                quad[:] = y[N_DYN:]
                return BACKWARD, t, t_phase, quad, x_pre, x_post, impulse, rec[:n_rec].copy(), stats
            dq_plus, imp = heel_strike_impact(q, dq, p)
            impulse[:] = imp
            qn, dqn = relabel(q, dq_plus)
            x_post[:8] = qn
            x_post[8:] = dqn
        t_phase[phase + 1] = t
    quad[:] = y[N_DYN:]
    return OK, t, t_phase, quad, x_pre, x_post, impulse, rec[:n_rec].copy(), stats
