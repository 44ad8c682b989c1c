"""Metabolic cost of one simulated step after Faraji, Wu & Ijspeert (Sci. Rep. 8:10998, 2018).

``E_walking = E_3LP + E_CR + E_GC + E_WS`` [J per step], adapted to the planar 8-DOF biped as the paper
(§IV-C2, eq. 14) and issue 7 state. Every term is computed from a completed step's record
(:attr:`StepResult.record <exo_gym.simulation.StepResult.record>`, rows at the integrator's accepted steps, phase coordinates as simulated):

* **E_3LP** (swing and body dynamics) = (P_swing + P_body) / eta, where ``P_x`` is the sum of the
  positive sample-to-sample increments of the mechanical energy (kinetic + potential) of a group of
  bodies over the step. *Swing* is the swing leg (swing thigh, shank and foot); *body* is everything
  else (stance foot, shank, thigh and the hip / upper-body mass), so swing + body = T + V of the model.
  Energies are taken in one frame per step (the toe-phase rows are shifted back by the toe's position,
  so moving the origin to the toe makes no jump). The record holds the state just before heel strike
  and the state right after the foot-flat impact, so impact losses never count as increments. The sum
  converges to the integral of max(0, dE/dt) as the sampling is refined (the record's steps are ~1 ms).
* **E_CR** (COM velocity redirection at impact) = 1/2 m (v d / h)^2 / eta, at the step's first row
  (right after heel strike): ``v`` the horizontal speed of the whole-body COM, ``d`` the horizontal
  distance from the hip to the stance heel, ``h`` the hip height above the stance heel.
* **E_GC** (ground clearance) = m_leg g (h_legCOM / h) 2 dh / eta: ``m_leg`` the mass of one leg
  (thigh + shank + foot), ``h_legCOM`` the height of that leg's COM above the sole and ``h`` the hip
  height, both for the straight leg standing (la + ls/2 ... from :class:`~exo_gym.model.BipedParams`), and ``dh`` the
  swing foot's actual peak lift: the largest height, over the step, of the lower of the swing heel and
  swing toe above the ground line (zero if the foot never rises).
* **E_WS** (weight support by the stance knee) = sum over the record of
  ``l_t m g cos(beta) sin(theta/2) Phi(|theta'| / omega_max) omega_max dt`` (trapezoidal rule over the
  sample times): ``beta`` the angle of the stance leg (stance ankle -> hip) to the vertical, ``theta``
  the stance knee flexion ``max(-theta_k, 0)`` (a hyperextended knee needs no support torque),
  ``theta'`` its rate, ``omega_max`` = 16 rad/s and ``Phi`` the Alexander-Minetti curve, clipped to
  ``0 <= v <= 1``. ``Phi`` already maps a torque and speed to a *metabolic* power, so this term is not
  divided by eta.

E_3LP, E_CR and E_GC are mechanical work and are divided by the muscle efficiency eta = 0.25. The
energy terms count all mechanical energy changes, whether the human or the exoskeleton supplied them
(the paper's metric). Per distance: J/kg/m = E / (m L) and cost of transport E / (m g L), with L the
step length (:func:`exo_gym.gait.step_length`). A step that did not end in heel strike has no step
length and no complete record: :func:`metabolic_cost` raises ValueError naming the reason.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ArgumentError
from .gait import step_length
from .model import TOE, BipedParams
from .simulation import StepResult
from .validation import positive, real

__all__ = [
    "ETA",
    "OMEGA_MAX",
    "MetabolicCost",
    "alexander_minetti",
    "body_energies",
    "collision_cost",
    "ground_clearance_cost",
    "leg_com_height",
    "metabolic_cost",
    "positive_increments",
    "swing_body_cost",
    "weight_support_cost",
]

#: Muscle efficiency of positive mechanical work (paper §IV-C2).
ETA = 0.25
#: Maximum knee angular speed of the Alexander-Minetti curve [rad/s].
OMEGA_MAX = 16.0

#: Indices of the swing-leg bodies in :meth:`BipedParams.bodies <exo_gym.model.BipedParams.bodies>` (swing thigh, shank, foot).
SWING_BODIES = (4, 5, 6)


def _array(x: ArrayLike, name: str, ndim: int = 1) -> NDArray[np.float64]:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim != ndim:
        raise ArgumentError(f"{name} must be a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} must be finite")
    return arr


# -- the four terms as pure functions ----------------------------------------------------------------


def alexander_minetti(v: ArrayLike) -> NDArray[np.float64]:
    """Phi(v) = (0.054 + 0.506 v + 2.46 v^2) / (1 - 1.13 v + 12.8 v^2 - 1.64 v^3), dimensionless.

    ``v`` = shortening speed / maximum speed, clipped to [0, 1] (the curve's range); Phi(0) = 0.054 is
    the isometric cost."""
    v = np.clip(np.asarray(v, dtype=np.float64), 0.0, 1.0)
    return (0.054 + 0.506 * v + 2.46 * v**2) / (1.0 - 1.13 * v + 12.8 * v**2 - 1.64 * v**3)


def positive_increments(energy: ArrayLike) -> float:
    """Sum of the positive sample-to-sample increments of ``energy`` (n,) [J]."""
    e = _array(energy, "energy")
    return float(np.sum(np.clip(np.diff(e), 0.0, None)))


def swing_body_cost(swing_energy: ArrayLike, body_energy: ArrayLike, eta: float = ETA) -> float:
    """E_3LP [J]: positive increments of the swing and body mechanical energies (n,) each, over eta."""
    eta = positive("eta", eta)
    return (positive_increments(swing_energy) + positive_increments(body_energy)) / eta


def collision_cost(mass: float, speed: float, d: float, h: float, eta: float = ETA) -> float:
    """E_CR = 1/2 m (v d / h)^2 / eta [J]: mass [kg], horizontal COM speed [m/s], horizontal
    hip-to-stance-foot distance d [m] and hip height h [m]."""
    mass, h, eta = positive("mass", mass), positive("hip height h", h), positive("eta", eta)
    speed, d = real("speed", speed), real("d", d)
    return 0.5 * mass * (speed * d / h) ** 2 / eta


def ground_clearance_cost(
    leg_mass: float, g: float, leg_com: float, hip_height: float, lift: float, eta: float = ETA
) -> float:
    """E_GC = m_leg g (h_legCOM / h) 2 dh / eta [J]: leg mass [kg], g [m/s^2], leg COM height and hip
    height of the straight leg [m], swing foot peak lift dh >= 0 [m]."""
    leg_mass, g = positive("leg_mass", leg_mass), positive("g", g)
    leg_com, hip_height, eta = positive("leg_com", leg_com), positive("hip_height", hip_height), positive("eta", eta)
    lift = positive("lift [m]", lift, zero=True)
    return leg_mass * g * (leg_com / hip_height) * 2.0 * lift / eta


def weight_support_cost(
    t: ArrayLike,
    beta: ArrayLike,
    knee_flexion: ArrayLike,
    knee_rate: ArrayLike,
    thigh_length: float,
    mass: float,
    g: float,
    omega_max: float = OMEGA_MAX,
) -> float:
    """E_WS [J]: trapezoidal integral over ``t`` (n,) [s] of
    ``l_t m g cos(beta) sin(theta/2) Phi(|theta'| / omega_max) omega_max``.

    :param beta: stance leg angle to the vertical (n,) [rad]
    :param knee_flexion: stance knee flexion theta (n,) [rad]; negative values (hyperextension) count as 0
    :param knee_rate: d theta / dt (n,) [rad/s]
    """
    t = _array(t, "t")
    beta, theta, rate = (
        _array(a, n) for a, n in ((beta, "beta"), (knee_flexion, "knee_flexion"), (knee_rate, "knee_rate"))
    )
    if not (beta.shape == theta.shape == rate.shape == t.shape):
        raise ArgumentError(
            f"t, beta, knee_flexion, knee_rate must have one shape, got {t.shape}, {beta.shape}, {theta.shape}, {rate.shape}"
        )
    if np.any(np.diff(t) < 0):
        raise ArgumentError("t must be non-decreasing")
    lt, mass, g, omega_max = (
        positive(n, v) for n, v in (("thigh_length", thigh_length), ("mass", mass), ("g", g), ("omega_max", omega_max))
    )
    power = lt * mass * g * np.cos(beta) * np.sin(np.clip(theta, 0.0, None) / 2.0)
    power = power * alexander_minetti(np.abs(rate) / omega_max) * omega_max
    return float(np.sum(0.5 * (power[1:] + power[:-1]) * np.diff(t)))


# -- from the model ----------------------------------------------------------------------------------


def leg_com_height(params: BipedParams) -> float:
    """Height above the sole of one straight, vertical leg's COM (foot, shank, thigh) [m]."""
    p = params
    m = p.foot_mass + p.shank_mass + p.thigh_mass
    return (p.foot_mass * p.la / 2 + p.shank_mass * (p.la + p.ls / 2) + p.thigh_mass * (p.la + p.ls + p.lt / 2)) / m


def _u(a: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.stack([-np.sin(a), np.cos(a)], axis=-1)


def _frame_offset(phases: NDArray[np.int64], params: BipedParams) -> NDArray[np.float64]:
    """(n, 2) shift that puts toe-phase rows (origin at the toe) in the step's heel frame [m]."""
    off = np.zeros((phases.size, 2))
    off[phases == TOE] = -params.lf * np.array([math.cos(params.slope), math.sin(params.slope)])
    return off


def body_energies(
    q: ArrayLike, dq: ArrayLike, params: BipedParams, offset: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Mechanical energy (kinetic + potential) of each body of :meth:`BipedParams.bodies <exo_gym.model.BipedParams.bodies>` (n, 7) [J].

    :param q, dq: (n, 8) configurations and rates
    :param offset: (n, 2) shift of the origin per row [m] (potential energy only); default none
    """
    q, dq = _array(q, "q", 2), _array(dq, "dq", 2)
    if q.shape != dq.shape or q.shape[1] != 8:
        raise ArgumentError(f"q and dq must both have shape (n, 8), got {q.shape} and {dq.shape}")
    alpha = q[:, 2:3] + np.concatenate([np.zeros((len(q), 1)), np.cumsum(q[:, 3:], axis=1)], axis=1)
    rate = dq[:, 2:3] + np.concatenate([np.zeros((len(q), 1)), np.cumsum(dq[:, 3:], axis=1)], axis=1)
    u = _u(alpha)  # (n, 6, 2)
    du = np.stack([-np.cos(alpha), -np.sin(alpha)], axis=-1) * rate[..., None]
    y0 = q[:, 1] if offset is None else q[:, 1] + np.asarray(offset, dtype=np.float64)[:, 1]
    out = np.empty((len(q), 7))
    for i, (_, m, inertia, seg, c) in enumerate(params.bodies()):
        y = y0 + u[:, :, 1] @ c
        v = dq[:, :2] + np.einsum("k,nkj->nj", c, du)
        out[:, i] = 0.5 * m * np.sum(v**2, axis=1) + 0.5 * inertia * rate[:, seg] ** 2 + m * params.g * y
    return out


def _com_velocity(q: NDArray[np.float64], dq: NDArray[np.float64], params: BipedParams) -> NDArray[np.float64]:
    """Whole-body COM velocity (n, 2) [m/s] of configurations q and rates dq (n, 8)."""
    alpha = q[:, 2:3] + np.concatenate([np.zeros((len(q), 1)), np.cumsum(q[:, 3:], axis=1)], axis=1)
    rate = dq[:, 2:3] + np.concatenate([np.zeros((len(q), 1)), np.cumsum(dq[:, 3:], axis=1)], axis=1)
    du = np.stack([-np.cos(alpha), -np.sin(alpha)], axis=-1) * rate[..., None]
    b, _ = params.chain()
    return dq[:, :2] + np.einsum("k,nkj->nj", b, du) / params.total_mass


@dataclass(frozen=True)
class MetabolicCost:
    """Metabolic cost of one step (Faraji et al. 2018, adapted; see the module docstring).

    :param e_3lp, e_cr, e_gc, e_ws: the four terms [J]
    :param total: their sum E_walking [J]
    :param per_kg_m: total / (m L) [J/(kg m)]
    :param cost_of_transport: total / (m g L), dimensionless
    :param step_length: L [m]
    :param mass: m [kg]
    :param swing_work, body_work: positive increments of the swing / body mechanical energy [J] (before eta)
    :param peak_lift: swing foot's peak lift dh [m]
    """

    e_3lp: float
    e_cr: float
    e_gc: float
    e_ws: float
    total: float
    per_kg_m: float
    cost_of_transport: float
    step_length: float
    mass: float
    swing_work: float
    body_work: float
    peak_lift: float

    def as_dict(self) -> dict[str, float]:
        """The fields as plain floats (for ``info`` and the benchmark store)."""
        return {k: float(v) for k, v in asdict(self).items()}


def metabolic_cost(
    step: StepResult, params: BipedParams | None = None, eta: float = ETA, omega_max: float = OMEGA_MAX
) -> MetabolicCost:
    """E_walking of one completed step with its record.

    :param step: a :class:`~exo_gym.simulation.StepResult` simulated with ``SimOptions(record=True)`` (the default)
    :param params: the biped it was simulated with (default :class:`~exo_gym.model.BipedParams`)
    :raises ValueError: when the step failed (the reason is in the message), has no record, or the
        record is not of the 8-DOF model
    """
    if not isinstance(step, StepResult):
        raise ArgumentError(f"step must be a StepResult, got {type(step).__name__}")
    params = BipedParams() if params is None else params
    if not isinstance(params, BipedParams):
        raise ArgumentError(f"params must be a BipedParams or None, got {type(params).__name__}")
    if not step.ok:
        raise ArgumentError(f"metabolic cost needs a completed step; this step failed: {step.reason}")
    rec = step.record
    if rec.ndim != 2 or rec.shape[0] < 2:
        raise ArgumentError("metabolic cost needs the step's record: simulate with SimOptions(record=True)")
    eta, omega_max = positive("eta", eta), positive("omega_max", omega_max)
    t, phases = step.times, step.phases
    q, dq = step.field("q"), step.field("dq")
    offset = _frame_offset(phases, params)
    m, g = params.total_mass, params.g

    # E_3LP
    energies = body_energies(q, dq, params, offset)
    swing = energies[:, list(SWING_BODIES)].sum(axis=1)
    body = energies.sum(axis=1) - swing
    swing_work, body_work = positive_increments(swing), positive_increments(body)
    e_3lp = (swing_work + body_work) / eta

    # geometry along the step (points in each row's own frame; only differences are used)
    alpha = q[:, 2:3] + np.concatenate([np.zeros((len(q), 1)), np.cumsum(q[:, 3:], axis=1)], axis=1)
    u = _u(alpha)
    heel = q[:, :2]
    ankle = heel + params.la * u[:, 0]
    hip = ankle + params.ls * u[:, 1] + params.lt * u[:, 2]
    swing_heel = hip - params.lt * u[:, 3] - params.ls * u[:, 4] - params.la * u[:, 5]
    swing_toe = swing_heel - params.lf * np.stack([np.cos(alpha[:, 5]), np.sin(alpha[:, 5])], axis=1)

    # E_CR at the step's first row (heel phase, heel at the origin)
    com_v = _com_velocity(q[:1], dq[:1], params)[0]
    d0 = abs(hip[0, 0] - heel[0, 0])
    h0 = hip[0, 1] - heel[0, 1]
    e_cr = collision_cost(m, abs(com_v[0]), d0, h0, eta)

    # E_GC: peak of the lower of swing heel / toe above the ground line through the contact point
    s = params.slope

    def height(p: NDArray[np.float64]) -> NDArray[np.float64]:
        return p[:, 1] * math.cos(s) - p[:, 0] * math.sin(s)

    lift = max(0.0, float(np.max(np.minimum(height(swing_heel), height(swing_toe)))))
    leg_mass = params.foot_mass + params.shank_mass + params.thigh_mass
    e_gc = ground_clearance_cost(leg_mass, g, leg_com_height(params), params.la + params.ls + params.lt, lift, eta)

    # E_WS
    leg = hip - ankle
    beta = np.arctan2(-leg[:, 0], leg[:, 1])
    e_ws = weight_support_cost(t, beta, -q[:, 4], -dq[:, 4], params.lt, m, g, omega_max)

    total = e_3lp + e_cr + e_gc + e_ws
    L = step_length(step, params)
    return MetabolicCost(
        e_3lp=e_3lp,
        e_cr=e_cr,
        e_gc=e_gc,
        e_ws=e_ws,
        total=total,
        per_kg_m=total / (m * L),
        cost_of_transport=total / (m * g * L),
        step_length=L,
        mass=m,
        swing_work=swing_work,
        body_work=body_work,
        peak_lift=lift,
    )
