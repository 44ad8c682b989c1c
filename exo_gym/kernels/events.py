"""The end event of each contact phase, the failure checks of a state, and one record row."""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT
from .contact import embed, ground_height
from .dynamics import points
from .layout import (
    N_DYN,
    NZ,
    O_HIP_MIN,
    O_KNEE_MAX,
    P_LF,
    P_SLOPE,
    REC_DQ,
    REC_LAM,
    REC_PHASE,
    REC_Q,
    REC_RES,
    REC_T,
    REC_TH,
    REC_U,
)
from .outcomes import HIP_LOW, KNEE_FOLD, NONFINITE, OK
from .phases import FLAT, HEEL, TOE

__all__ = ["check", "crossed", "event_at", "write_row"]


@nb.njit(**JIT)
def event_at(y, phase, p, lam):
    """Event function of the phase (its zero ends the phase) and a side value: for the toe phase the
    swing heel's x relative to the toe (negative = ahead). ``lam`` must hold the multipliers at ``y``."""
    if phase == HEEL:
        return y[0] - p[P_SLOPE], 0.0
    if phase == FLAT:
        return lam[2] + p[P_LF] * lam[1], 0.0
    q, _ = embed(y[:NZ], y[NZ:N_DYN], phase, p)
    pts = points(q, p)
    return ground_height(pts[6], pts[7], p[P_SLOPE]), pts[6, 0] - pts[7, 0]


@nb.njit(**JIT)
def crossed(g0, g1, phase):
    if phase == TOE:
        return g0 > 0.0 and g1 <= 0.0
    return g0 < 0.0 and g1 >= 0.0


@nb.njit(**JIT)
def check(y, phase, p, opts):
    """Failure code for the state (OK when none)."""
    for i in range(N_DYN):
        if not np.isfinite(y[i]):
            return NONFINITE
    if abs(y[2]) > opts[O_KNEE_MAX]:
        return KNEE_FOLD
    q, _ = embed(y[:NZ], y[NZ:N_DYN], phase, p)
    pts = points(q, p)
    origin = pts[7] if phase == TOE else pts[0]
    if ground_height(pts[3], origin, p[P_SLOPE]) < opts[O_HIP_MIN]:
        return HIP_LOW
    return OK


@nb.njit(**JIT)
def write_row(rec, n, t, y, phase, p, lam, tau_h, u, res2):
    """Append a record row for ``y`` with its already evaluated lambda, tau_h, u and squared residual."""
    if n >= rec.shape[0]:
        return n
    q, dq = embed(y[:NZ], y[NZ:N_DYN], phase, p)
    rec[n, REC_T] = t
    rec[n, REC_PHASE] = phase
    rec[n, REC_Q : REC_Q + 8] = q
    rec[n, REC_DQ : REC_DQ + 8] = dq
    rec[n, REC_TH : REC_TH + 5] = tau_h
    rec[n, REC_U : REC_U + 5] = u
    rec[n, REC_LAM : REC_LAM + 3] = lam
    rec[n, REC_RES] = np.sqrt(res2)
    return n + 1
