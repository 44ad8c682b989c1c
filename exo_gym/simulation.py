"""The hybrid walking step: heel contact -> foot-flat impact -> flat foot -> toe contact -> heel strike.

This is the typed Python API over the compiled kernels of :mod:`exo_gym.kernels`: one call of
:func:`simulate_step` integrates a whole step in compiled code (Dormand-Prince 5(4) with dense output
and event location, :mod:`exo_gym.kernels.integrator`) and returns a :class:`StepResult`.
:func:`walk` chains steps. A trial that falls is a result with a reason, never an exception.

Within a phase the state is ``y = (z, z', Q)``: the six reduced coordinates of :mod:`exo_gym.contact`,
their rates, and running integrals ``Q`` (integral of tau_h_j^2, of u_j^2 and the time spent
saturated), integrated with the dynamics so the cost (11) is exact to the integrator's order.

Phase ends (``design/MODEL.md``):

* heel -> flat: ``phi`` reaches the slope; foot-flat impact (plastic, ``phi' -> 0``).
* flat -> toe: the centre of pressure reaches the toe, ``lambda_phi + lf lambda_py`` crosses 0
  upward (the paper's ``|c_p| = l_f``); no velocity jump, the IRF moves to the toe.
* toe -> next step: the swing heel's height above the ground line through the toe crosses 0 downward
  ahead of the toe; plastic heel strike, then the legs are relabelled.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError
from .kernels.layout import N_DYN, N_Y, NZ, OPTIONS, Q_RES, RECORD, STATE, STATS
from .kernels.outcomes import OK, REASONS
from .kernels.rhs import EXO_CALLBACK, EXO_NONE, EXO_SHAPING, exo_callback, make_workspace, rhs_into
from .kernels.step import step_kernel
from .model import FLAT, HEEL, PHASES, TOE, BipedParams, HumanGains
from .shaping import ShapingParams

__all__ = [
    "REASONS",
    "RECORD_COLUMNS",
    "RECORD_FIELDS",
    "Exo",
    "ExoTorque",
    "SimOptions",
    "StepResult",
    "WalkResult",
    "reduced_to_state",
    "shaping_torque",
    "simulate_step",
    "state_to_reduced",
    "walk",
]


#: Columns of StepResult.record (:data:`~exo_gym.kernels.layout.RECORD`).
RECORD_COLUMNS = RECORD.columns
#: Blocks of StepResult.record by name (:meth:`StepResult.field`).
RECORD_FIELDS = tuple(RECORD.fields)


@dataclass(frozen=True)
class SimOptions:
    """Integrator tolerances and the bounds that end a trial.

    :param rtol, atol: relative / absolute tolerance on (z, z') per step (RMS norm, as scipy)
    :param t_max: time bound of one step [s]; no heel strike by then ends the trial
    :param h_max: largest integrator step [s] (events are looked for at step ends)
    :param hip_min: minimum hip height above the ground line [m]; None = 0.55 leg length
    :param knee_max: largest |stance knee angle| [rad]
    :param u_max: exoskeleton torque saturation per joint [N m] (inf = none)
    :param record: keep the per-step trajectory record (off for Poincaré perturbations)
    """

    rtol: float = 1e-6
    atol: float = 1e-7
    t_max: float = 2.0
    h_max: float = 0.01
    hip_min: float | None = None
    knee_max: float = 1.5
    u_max: float = math.inf
    record: bool = True

    def __post_init__(self) -> None:
        for name in ("rtol", "atol", "t_max", "h_max", "knee_max"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ArgumentError(f"SimOptions.{name} must be a finite positive number, got {v!r}")
        if not (self.u_max > 0):
            raise ArgumentError(f"SimOptions.u_max must be > 0, got {self.u_max!r}")
        if self.hip_min is not None and not (math.isfinite(self.hip_min) and self.hip_min >= 0):
            raise ArgumentError(f"SimOptions.hip_min must be a finite number >= 0 or None, got {self.hip_min!r}")

    def pack(self, params: BipedParams) -> NDArray[np.float64]:
        """The (9,) vector the kernels read (:data:`~exo_gym.kernels.layout.OPTIONS`); h0 = 1e-4 s."""
        hip_min = 0.55 * params.leg_length if self.hip_min is None else self.hip_min
        return OPTIONS.pack(rtol=self.rtol, atol=self.atol, t_max=self.t_max, h_max=self.h_max, hip_min=hip_min,
                            knee_max=self.knee_max, u_max=self.u_max, record=float(self.record), h0=1e-4)


# ---------------------------------------------------------------------------------------------------
# Python API

#: An exoskeleton torque: ``u = f(q, dq, phase)`` with q, dq (8,) and phase in ``PHASES``; returns
#: the five joint torques [N m] (joint order :data:`exo_gym.model.JOINTS`).
ExoTorque = Callable[[NDArray[np.float64], NDArray[np.float64], str], NDArray[np.float64]]
#: What drives the exoskeleton: None (passive), the energy-shaping law with its settings (compiled), or
#: a Python callable.
Exo = ShapingParams | ExoTorque | None


def _as_state(x: object, name: str = "state") -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.shape != (16,):
        raise ArgumentError(f"{name} must have shape (16,) = (q, dq), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def state_to_reduced(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 12 free coordinates (phi, joints, and their rates) of a post-impact state (16,)."""
    x = _as_state(x)
    return np.concatenate([x[2:8], x[10:16]])


def reduced_to_state(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Post-impact state (16,) with px = py = 0 from the 12 free coordinates."""
    r = np.asarray(r, dtype=np.float64)
    if r.shape != (12,):
        raise ArgumentError(f"reduced state must have shape (12,), got {r.shape}")
    x = np.zeros(16)
    x[2:8] = r[:6]
    x[10:16] = r[6:]
    return x


def shaping_torque(
    q: NDArray[np.float64],
    dq: NDArray[np.float64],
    phase: int | str,
    shaping: ShapingParams,
    params: BipedParams | None = None,
) -> tuple[NDArray[np.float64], float]:
    """The law (10) at one state: ``(u (5,) [N m], matching residual)``, unsaturated.

    ``q, dq`` (8,) in the phase's coordinates (heel at the origin in the heel and flat phases, the toe
    at the origin in the toe phase; in the flat phase ``phi`` is taken to be the slope). Raises a
    ValueError when M~ is not positive definite there."""
    params = BipedParams() if params is None else params
    ph = PHASES.index(phase) if phase in PHASES else phase
    if not isinstance(ph, (int, np.integer)) or ph not in (HEEL, FLAT, TOE):
        raise ArgumentError(f"phase must be one of {PHASES} or 0..2, got {phase!r}")
    q = np.asarray(q, dtype=np.float64)
    dq = np.asarray(dq, dtype=np.float64)
    if q.shape != (8,) or dq.shape != (8,) or not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
        raise ArgumentError(f"q and dq must be finite arrays of shape (8,), got {q.shape} and {dq.shape}")
    y = np.zeros(N_Y)
    y[:NZ] = q[2:]
    y[NZ:N_DYN] = dq[2:]
    g = np.zeros((3, 15))
    out = (np.empty(N_Y), np.empty(3), np.empty(5), np.empty(5))
    code = rhs_into(y, np.int64(ph), params.pack(), g, EXO_SHAPING, shaping.pack(params), np.inf, *out, make_workspace())
    if code != OK:
        raise ArgumentError(f"the law is undefined at this state: {REASONS[code]}")
    return out[3].copy(), float(np.sqrt(out[0][Q_RES]))


@dataclass(frozen=True)
class StepResult:
    """Outcome of one step.

    :param ok: True when the step ended in a heel strike
    :param reason: "ok" or why the step failed (:data:`~exo_gym.kernels.outcomes.REASONS`)
    :param duration: time of heel strike, or of the failure [s]
    :param phase_times: start of heel, flat and toe phases and the heel strike [s] (NaN if not reached)
    :param state_pre: full state (16,) just before heel strike (toe-phase coordinates, IRF at the toe)
    :param state_post: full state (16,) after heel strike and relabelling (the next step's start)
    :param impulse: heel-strike impulse on the swing heel [N s] (2,)
    :param tau_h_sq: integral of tau_h_j^2 over the step, per joint [N^2 m^2 s] (5,)
    :param u_sq: integral of u_j^2 over the step [N^2 m^2 s] (5,)
    :param saturated_time: time with any exoskeleton joint at its bound [s]
    :param u_abs_max: max |u_j| applied over the step [N m] (5,)
    :param u_request_max: max |u_j| the controller asked for, before saturation [N m] (5,)
    :param residual_sq: integral of the shaping law's squared matching residual [N^2 m^2 s]
    :param record: trajectory samples (n, len(RECORD_COLUMNS)) at the integrator's accepted steps
    :param n_evals: dynamics evaluations; ``n_steps``, ``n_rejected``: integrator steps
    """

    ok: bool
    reason: str
    code: int
    duration: float
    phase_times: NDArray[np.float64]
    state_pre: NDArray[np.float64]
    state_post: NDArray[np.float64]
    impulse: NDArray[np.float64]
    tau_h_sq: NDArray[np.float64]
    u_sq: NDArray[np.float64]
    saturated_time: float
    u_abs_max: NDArray[np.float64]
    u_request_max: NDArray[np.float64]
    residual_sq: float
    record: NDArray[np.float64] = field(repr=False)
    n_evals: int = 0
    n_steps: int = 0
    n_rejected: int = 0

    def column(self, name: str) -> NDArray[np.float64]:
        """One column of the record by name (:data:`RECORD_COLUMNS`, e.g. ``"q3"``, ``"lambda_phi"``), (n,)."""
        try:
            return self.record[:, RECORD.column(name)]
        except KeyError:
            raise ArgumentError(f"the record has no column {name!r}; its columns: {list(RECORD_COLUMNS)}") from None

    def field(self, name: str) -> NDArray[np.float64]:
        """One block of the record by name (:data:`RECORD_FIELDS`): (n,) for ``t``, ``phase`` and
        ``residual``, (n, size) for ``q``, ``dq`` (8), ``tau_h``, ``u`` (5) and ``lambda`` (3)."""
        if name not in RECORD.fields:
            raise ArgumentError(f"the record has no field {name!r}; its fields: {list(RECORD_FIELDS)}")
        f = RECORD[name]
        return self.record[:, f.offset] if f.size == 1 else self.record[:, f.slice]

    @property
    def times(self) -> NDArray[np.float64]:
        """(n,) sample times [s] from the step's start."""
        return self.field("t")

    @property
    def phases(self) -> NDArray[np.int64]:
        """(n,) contact phase of each sample (0 heel, 1 flat, 2 toe)."""
        return self.field("phase").astype(np.int64)

    @property
    def states(self) -> NDArray[np.float64]:
        """(n, 16) full states (q, dq) along the step, each in its phase's coordinates."""
        return self.record[:, RECORD.offset("q") : RECORD["dq"].slice.stop]

    @property
    def tau_h(self) -> NDArray[np.float64]:
        """(n, 5) human joint torques [N m]."""
        return self.field("tau_h")

    @property
    def u(self) -> NDArray[np.float64]:
        """(n, 5) exoskeleton joint torques applied [N m]."""
        return self.field("u")

    @property
    def events(self) -> list[tuple[float, str]]:
        """(time, name) of the phase transitions that happened."""
        names = ("step start", "foot flat", "toe off heel", "heel strike")
        return [(float(t), n) for t, n in zip(self.phase_times, names) if np.isfinite(t)]


def simulate_step(
    state: NDArray[np.float64],
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions | None = None,
    max_record: int = 20000,
) -> StepResult:
    """Simulate one step from a post-heel-strike state.

    :param state: (16,) = (q, dq) right after heel strike, px = py = dpx = dpy = 0 (heel at the origin)
    :param params: the biped (default :class:`~exo_gym.model.BipedParams`)
    :param gains: the human PD (default :class:`~exo_gym.model.HumanGains`)
    :param exo: None for the passive gait; :class:`~exo_gym.shaping.ShapingParams` for the
        energy-shaping law (10), evaluated in compiled code; or a Python callable
        ``u(q, dq, phase)`` (5,) [N m], called from the compiled loop (a few microseconds per call).
        Torques saturate at ``options.u_max``.
    :param options: :class:`SimOptions`
    """
    x = _as_state(state)
    if np.any(np.abs(x[[0, 1, 8, 9]]) > 1e-12):
        raise ArgumentError("a step starts with the stance heel at the origin: state[0, 1, 8, 9] must be 0")
    params = BipedParams() if params is None else params
    gains = HumanGains() if gains is None else gains
    options = SimOptions() if options is None else options
    for name, value, cls in (("params", params, BipedParams), ("gains", gains, HumanGains), ("options", options, SimOptions)):
        if not isinstance(value, cls):
            raise ArgumentError(f"{name} must be a {cls.__name__} or None, got {type(value).__name__}")
    p = params.pack()
    if isinstance(exo, ShapingParams):
        return _run_kernel(x, p, gains.pack(), EXO_SHAPING, exo.pack(params), options.pack(params), max_record)
    if exo is not None and not callable(exo):
        raise ArgumentError(f"exo must be ShapingParams, a callable u(q, dq, phase) or None, got {type(exo).__name__}")
    mode = EXO_NONE if exo is None else EXO_CALLBACK
    return _run_kernel(x, p, gains.pack(), mode, np.zeros((3, 1)), options.pack(params), max_record, exo)


def _run_kernel(
    x: NDArray[np.float64],
    p: NDArray[np.float64],
    g: NDArray[np.float64],
    mode: int,
    exo_par: NDArray[np.float64],
    opts: NDArray[np.float64],
    max_record: int,
    callback: ExoTorque | None = None,
) -> StepResult:
    """Run :func:`~exo_gym.kernels.step.step_kernel` on the packed vectors and unpack its outputs by name."""
    with exo_callback(callback):
        out = step_kernel(x[2:8].copy(), x[10:16].copy(), p, g, mode, exo_par, opts, int(max_record))
    code, t, t_phase, quad, x_pre, x_post, impulse, rec, stats = out
    y = np.concatenate([np.zeros(N_DYN), quad])  # the running integrals at the end, in STATE's layout
    st = STATS.unpack(stats)
    return StepResult(
        ok=code == OK,
        reason=REASONS[code],
        code=int(code),
        duration=float(t),
        phase_times=t_phase,
        state_pre=x_pre,
        state_post=x_post,
        impulse=impulse,
        tau_h_sq=y[STATE.slice("tau_h_sq")],
        u_sq=y[STATE.slice("u_sq")],
        saturated_time=float(y[STATE.offset("saturated")]),
        u_abs_max=st["u_abs_max"],
        u_request_max=st["u_request_max"],
        residual_sq=float(y[STATE.offset("residual_sq")]),
        record=rec,
        n_evals=int(st["evals"]),
        n_steps=int(st["accepted"]),
        n_rejected=int(st["rejected"]),
    )


@dataclass(frozen=True)
class WalkResult:
    """A walk of several steps: ``steps`` in order; ``ok`` when all of them ended in heel strike."""

    steps: list[StepResult]

    @property
    def ok(self) -> bool:
        return bool(self.steps) and self.steps[-1].ok

    @property
    def reason(self) -> str:
        return self.steps[-1].reason if self.steps else "no step"

    @property
    def n_completed(self) -> int:
        return sum(s.ok for s in self.steps)

    @property
    def final_state(self) -> NDArray[np.float64]:
        """Post-impact state after the last completed step (NaN when none completed)."""
        done = [s for s in self.steps if s.ok]
        return done[-1].state_post if done else np.full(16, np.nan)


def walk(
    state: NDArray[np.float64],
    n_steps: int = 10,
    params: BipedParams | None = None,
    gains: HumanGains | None = None,
    exo: Exo = None,
    options: SimOptions | None = None,
) -> WalkResult:
    """Walk ``n_steps`` steps from a post-heel-strike state; stops at the first failed step."""
    if not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise ArgumentError(f"n_steps must be a positive integer, got {n_steps!r}")
    steps: list[StepResult] = []
    x = _as_state(state)
    for _ in range(int(n_steps)):
        r = simulate_step(x, params, gains, exo, options)
        steps.append(r)
        if not r.ok:
            break
        x = r.state_post
    return WalkResult(steps)
