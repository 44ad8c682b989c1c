"""The right-hand side of one contact phase: q'' and the multipliers from the dynamics, the human PD
and the exoskeleton torque (none, the energy-shaping law (10), or a Python callable), and the
integrands of the running integrals (:data:`~exo_gym.kernels.layout.STATE`)."""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import numba as nb
import numpy as np

from ..errors import ArgumentError
from . import JIT
from .dynamics import dynamics_into
from .layout import N_Y, NZ, P_LF, P_SLOPE, Q_RES, Q_SAT, Q_TH, Q_U
from .linalg import cholesky_factor_into, cholesky_solve_factored
from .outcomes import NONFINITE, NOT_PD, OK
from .phases import FLAT, PHASES, TOE
from .shaping import make_shaping_workspace, shaping_law_into

__all__ = ["EXO_CALLBACK", "EXO_NONE", "EXO_SHAPING", "exo_callback", "make_workspace", "rhs_into"]

# exoskeleton torque modes: none, a Python callable, the energy-shaping law (10)
EXO_NONE, EXO_CALLBACK, EXO_SHAPING = 0, 1, 2

# the Python callable behind EXO_CALLBACK, per thread (set by exo_callback around a kernel call)
_EXO = threading.local()


@contextmanager
def exo_callback(fn: Callable | None) -> Iterator[None]:
    """Make ``fn(q, dq, phase) -> u (5,)`` the EXO_CALLBACK torque of this thread's kernel calls inside."""
    prev = getattr(_EXO, "fn", None)
    _EXO.fn = fn
    try:
        yield
    finally:
        _EXO.fn = prev


@nb.njit(**JIT)
def _exo_torque(q, dq, phase):
    """The Python callable of EXO_CALLBACK, called from compiled code (object mode)."""
    with nb.objmode(u="float64[:]"):
        u = _call_exo(q, dq, phase)
    return u


def _call_exo(q, dq, phase):
    u = np.asarray(_EXO.fn(q.copy(), dq.copy(), PHASES[phase]), dtype=np.float64)
    if u.shape != (5,) or not np.all(np.isfinite(u)):
        raise ArgumentError(f"exoskeleton torque must be 5 finite values [N m], got {u!r}")
    return u.copy()


@nb.njit(**JIT)
def make_workspace():
    """Scratch arrays of :func:`rhs_into`: (M (8, 8), hn (8,), Mr (6, 6), rr (6,), trig (4, 8), q (2, 8),
    the shaping law's scratch, the exoskeleton torque before saturation (5,))."""
    return (
        np.empty((8, 8)),
        np.empty(8),
        np.empty((NZ, NZ)),
        np.empty(NZ),
        np.empty((4, 8)),
        np.empty((2, 8)),
        make_shaping_workspace(),
        np.empty(5),
    )


@nb.njit(**JIT)
def rhs_into(y, phase, p, gains, exo_mode, exo_par, u_max, dy, lam, tau_h, u, ws):
    """Fill dy/dt (N_Y,), lambda (3,), tau_h (5,) and u (5,) at ``y`` in ``phase``; no allocation
    unless the exoskeleton is a Python callback. ``ws`` from :func:`make_workspace`. Returns OK, or
    NOT_PD when the shaping law's closed-loop inertia is not positive definite (dy is then NaN)."""
    M, hn, Mr, rr, trig, qq, sws, u_req = ws
    q = qq[0]
    dq = qq[1]
    lf = p[P_LF]
    phi = y[0]
    w0 = y[NZ]
    for i in range(NZ):
        q[2 + i] = y[i]
        dq[2 + i] = y[NZ + i]
    if phase == FLAT:
        q[2] = p[P_SLOPE]
        dq[2] = 0.0
        phi = q[2]
        w0 = 0.0
    if phase == TOE:
        cph = np.cos(phi)
        sph = np.sin(phi)
        q[0] = lf * cph
        q[1] = lf * sph
        dq[0] = -lf * sph * w0
        dq[1] = lf * cph * w0
    else:
        cph = 1.0
        sph = 0.0
        q[0] = 0.0
        q[1] = 0.0
        dq[0] = 0.0
        dq[1] = 0.0
    dynamics_into(q, dq, p, M, hn, trig)
    # hn = -(C dq + N) - M E' z' (the toe phase's E' z' = (bx, by, 0...)), and the reduced system
    # Mr = E^T M E, rr = E^T hn before any torque
    for i in range(8):
        hn[i] = -hn[i]
    if phase == TOE:
        bx = -lf * cph * w0 * w0
        by = -lf * sph * w0 * w0
        for i in range(8):
            hn[i] -= M[i, 0] * bx + M[i, 1] * by
    for i in range(NZ):
        for j in range(NZ):
            Mr[i, j] = M[2 + i, 2 + j]
        rr[i] = hn[2 + i]
    off = 0
    if phase == TOE:
        # E's phi column is (-lf sin, lf cos, 1, 0...)
        e0 = -lf * sph
        e1 = lf * cph
        for j in range(NZ):
            col = e0 * M[0, 2 + j] + e1 * M[1, 2 + j]
            Mr[0, j] += col
            Mr[j, 0] += col
        Mr[0, 0] += e0 * e0 * M[0, 0] + e1 * e1 * M[1, 1]
        rr[0] += e0 * hn[0] + e1 * hn[1]
    elif phase == FLAT:
        off = 1
        rr[0] = 0.0
    for j in range(5):
        tau_h[j] = -gains[phase, j] * (q[3 + j] - gains[phase, 10 + j]) - gains[phase, 5 + j] * dq[3 + j]
        u[j] = 0.0
    factored = False
    res2 = 0.0
    if exo_mode == EXO_SHAPING:
        status, res2 = shaping_law_into(phase, exo_par, q, dq, p, M, trig, Mr, rr, u, sws[0], sws[1], sws[2])
        if status != 0:
            for i in range(N_Y):
                dy[i] = np.nan
            return NOT_PD if status == 1 else NONFINITE
        factored = True
    elif exo_mode == EXO_CALLBACK:
        ue = _exo_torque(q, dq, phase)
        for j in range(5):
            u[j] = ue[j]
    sat = 0.0
    for j in range(5):
        u_req[j] = u[j]
        if u[j] > u_max:
            u[j] = u_max
            sat = 1.0
        elif u[j] < -u_max:
            u[j] = -u_max
            sat = 1.0
    # add the joint torques: hn = tau - C dq - N - M E' z'
    for j in range(5):
        hn[3 + j] += tau_h[j] + u[j]
        rr[1 + j] += tau_h[j] + u[j]
    if not factored and not cholesky_factor_into(Mr, NZ, off):
        for i in range(N_Y):
            dy[i] = np.nan
        return NONFINITE
    cholesky_solve_factored(Mr, rr, NZ, off)
    # q'' into dq (reused), lambda = rows 0..2 of r - M q''
    qdd = dq
    # (hn already holds r - M E' z', so only the E z'' part of q'' enters here)
    qdd[0] = -lf * sph * rr[0] if phase == TOE else 0.0
    qdd[1] = lf * cph * rr[0] if phase == TOE else 0.0
    for i in range(NZ):
        qdd[2 + i] = rr[i]
    for i in range(3):
        s = hn[i]
        for j in range(8):
            s -= M[i, j] * qdd[j]
        lam[i] = s
    if phase != FLAT:
        lam[2] = 0.0
    for i in range(NZ):
        dy[i] = y[NZ + i]
        dy[NZ + i] = rr[i]
    if phase == FLAT:
        dy[0] = 0.0
    for j in range(5):
        dy[Q_TH + j] = tau_h[j] * tau_h[j]
        dy[Q_U + j] = u[j] * u[j]
    dy[Q_SAT] = sat
    dy[Q_RES] = res2
    return OK
