"""Physical parameters of the 8-DOF biped and of the human's set-point PD controller.

All quantities are SI (kg, m, s, rad, N·m). The defaults are those of ``design/MODEL.md``, which were
checked against the reference limit cycle of the same biped.

The biped is a planar kinematic chain from the stance heel to the swing heel with six rigid segments,
each at an absolute angle ``alpha_k`` from the vertical (``u(a) = (-sin a, cos a)``)::

    segment 0  heel -> ankle           length  la   alpha_0 = phi
    segment 1  ankle -> knee           length  ls   alpha_1 = alpha_0 + theta_a
    segment 2  knee -> hip             length  lt   alpha_2 = alpha_1 + theta_k
    segment 3  hip -> swing knee       length -lt   alpha_3 = alpha_2 + theta_h
    segment 4  swing knee -> s. ankle  length -ls   alpha_4 = alpha_3 + theta_sk
    segment 5  swing ankle -> s. heel  length -la   alpha_5 = alpha_4 + theta_sa

Every body's centre of mass is ``heel + sum_k c_k u(alpha_k)`` with constant coefficients ``c_k``;
``BipedParams.chain()`` reduces the bodies to the two constants the dynamics needs:
``b = sum_i m_i c_i`` (6,) and ``D = sum_i m_i c_i c_i^T + diag(I_seg)`` (6, 6).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from .errors import ArgumentError
from .kernels.layout import MODEL
from .kernels.phases import FLAT, HEEL, PHASES, TOE
from .validation import positive, real

__all__ = ["FLAT", "HEEL", "JOINTS", "PHASES", "TOE", "BipedParams", "HumanGains"]

#: The five actuated joints, in the order of q[3:8].
JOINTS = ("stance_ankle", "stance_knee", "hip", "swing_knee", "swing_ankle")

@dataclass(frozen=True)
class BipedParams:
    """Bodies, lengths and environment of the biped (SI units).

    :param foot_mass: mass of each foot, its COM at the middle of the heel-ankle segment [kg]
    :param shank_mass, thigh_mass: mass of each shank / thigh, COM at the middle [kg]
    :param shank_inertia, thigh_inertia: inertia about the segment COM [kg m^2]
    :param hip_mass: upper body as a point mass at the hip [kg]
    :param foot_inertia: inertia of each foot about its COM [kg m^2]
    :param la: heel-to-ankle distance, perpendicular to the sole [m]
    :param lf: heel-to-toe distance along the sole [m]
    :param ls, lt: shank and thigh lengths [m]
    :param slope: ground slope [rad]; the biped walks downhill toward -x
    :param g: gravitational acceleration [m/s^2]
    """

    foot_mass: float = 1.0
    shank_mass: float = 4.053
    thigh_mass: float = 9.457
    hip_mass: float = 31.73
    foot_inertia: float = 0.0
    shank_inertia: float = 0.0369
    thigh_inertia: float = 0.1995
    la: float = 0.07
    lf: float = 0.2
    ls: float = 0.428
    lt: float = 0.428
    slope: float = 0.095
    g: float = 9.81

    def __post_init__(self) -> None:
        for name in ("foot_mass", "shank_mass", "thigh_mass", "la", "lf", "ls", "lt", "g"):
            positive(name, getattr(self, name))
        for name in ("hip_mass", "foot_inertia", "shank_inertia", "thigh_inertia"):
            positive(name, getattr(self, name), zero=True)
        real("slope [rad]", self.slope, low=-0.5, high=0.5, low_open=True, high_open=True)

    @property
    def total_mass(self) -> float:
        """m [kg]."""
        return 2 * (self.foot_mass + self.shank_mass + self.thigh_mass) + self.hip_mass

    @property
    def leg_length(self) -> float:
        """l = ls + lt [m]."""
        return self.ls + self.lt

    @property
    def mgl(self) -> float:
        """m g l [N m], the torque scale of the cost (11)."""
        return self.total_mass * self.g * self.leg_length

    def replace(self, **changes: float) -> BipedParams:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)

    def scaled(self, mass: float = 1.0, length: float = 1.0) -> BipedParams:
        """Geometric scaling: masses by ``mass``, lengths by ``length``, inertias by mass*length^2."""
        positive("mass scale", mass)
        positive("length scale", length)
        inertia = mass * length**2
        return self.replace(
            foot_mass=self.foot_mass * mass,
            shank_mass=self.shank_mass * mass,
            thigh_mass=self.thigh_mass * mass,
            hip_mass=self.hip_mass * mass,
            foot_inertia=self.foot_inertia * inertia,
            shank_inertia=self.shank_inertia * inertia,
            thigh_inertia=self.thigh_inertia * inertia,
            la=self.la * length,
            lf=self.lf * length,
            ls=self.ls * length,
            lt=self.lt * length,
        )

    def bodies(self) -> list[tuple[str, float, float, int, NDArray[np.float64]]]:
        """(name, mass, inertia about COM, segment it rotates with, COM coefficients c (6,))."""
        la, ls, lt = self.la, self.ls, self.lt
        c = np.zeros((7, 6))
        c[0, 0] = la / 2  # stance foot
        c[1, :2] = la, ls / 2  # stance shank
        c[2, :3] = la, ls, lt / 2  # stance thigh
        c[3, :3] = la, ls, lt  # hip / upper body
        c[4, :4] = la, ls, lt, -lt / 2  # swing thigh
        c[5, :5] = la, ls, lt, -lt, -ls / 2  # swing shank
        c[6, :6] = la, ls, lt, -lt, -ls, -la / 2  # swing foot
        rows = [
            ("stance_foot", self.foot_mass, self.foot_inertia, 0),
            ("stance_shank", self.shank_mass, self.shank_inertia, 1),
            ("stance_thigh", self.thigh_mass, self.thigh_inertia, 2),
            ("hip", self.hip_mass, 0.0, 2),
            ("swing_thigh", self.thigh_mass, self.thigh_inertia, 3),
            ("swing_shank", self.shank_mass, self.shank_inertia, 4),
            ("swing_foot", self.foot_mass, self.foot_inertia, 5),
        ]
        return [(name, m, inertia, seg, c[i]) for i, (name, m, inertia, seg) in enumerate(rows)]

    def chain(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The chain constants ``b`` (6,) [kg m] and ``D`` (6, 6) [kg m^2] (see module docstring)."""
        b = np.zeros(6)
        D = np.zeros((6, 6))
        for _, m, inertia, seg, c in self.bodies():
            b += m * c
            D += m * np.outer(c, c)
            D[seg, seg] += inertia
        return b, D

    def pack(self) -> NDArray[np.float64]:
        """The float64 vector (49,) the compiled kernels read (:data:`~exo_gym.kernels.layout.MODEL`)."""
        b, D = self.chain()
        return MODEL.pack(g=self.g, slope=self.slope, la=self.la, ls=self.ls, lt=self.lt, lf=self.lf,
                          m=self.total_mass, b=b, d=D)


def _gain_array(name: str, value: object) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == (5,):
        arr = np.tile(arr, (3, 1))
    if arr.shape != (3, 5):
        raise ArgumentError(f"{name} must have shape (5,) (all phases) or (3, 5) (heel, flat, toe), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"{name} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class HumanGains:
    """The human's set-point PD: ``tau_h = -Kp (theta - theta_bar) - Kd theta_dot`` on the five joints.

    Each field is (5,) for one gain set in every phase (the default, as in the paper) or (3, 5) for
    heel, flat and toe rows. Joint order: :data:`JOINTS`.

    :param kp: stiffness [N m/rad], >= 0
    :param kd: damping [N m s/rad], >= 0
    :param setpoint: equilibrium angles theta_bar [rad]
    """

    kp: NDArray[np.float64] = field(default_factory=lambda: np.array([600.707, 583.375, 192.528, 192.010, 149.603]))
    kd: NDArray[np.float64] = field(default_factory=lambda: np.array([20.394, 21.035, 34.994, 18.920, 0.795]))
    setpoint: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0017, -0.0576, -0.4976, 0.1978, -0.2498]))

    def __post_init__(self) -> None:
        for name in ("kp", "kd", "setpoint"):
            arr = _gain_array(name, getattr(self, name))
            if name != "setpoint" and np.any(arr < 0):
                raise ArgumentError(f"{name} must be >= 0, got {arr.tolist()}")
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @classmethod
    def per_phase(cls) -> HumanGains:
        """The per-phase fit of the reference cycle (MODEL.md, second table)."""
        return cls(
            kp=np.array(
                [
                    [529.286, 569.207, 179.433, 158.757, 150.475],
                    [607.324, 593.384, 207.365, 230.935, 141.365],
                    [600.707, 583.375, 192.528, 192.010, 149.603],
                ]
            ),
            kd=np.array(
                [
                    [21.323, 21.064, 39.882, 16.734, 0.802],
                    [22.003, 23.353, 42.121, 26.018, 2.387],
                    [20.394, 21.035, 34.994, 18.920, 0.795],
                ]
            ),
            setpoint=np.array(
                [
                    [0.0118, -0.0463, -0.5229, 0.2069, -0.2482],
                    [0.0049, -0.0550, -0.4912, 0.1808, -0.2464],
                    [0.0017, -0.0576, -0.4976, 0.1978, -0.2498],
                ]
            ),
        )

    @property
    def is_per_phase(self) -> bool:
        """True when the three phases do not share one gain set."""
        return any(not np.all(getattr(self, n) == getattr(self, n)[0]) for n in ("kp", "kd", "setpoint"))

    def pack(self) -> NDArray[np.float64]:
        """(3, 15) rows of (Kp, Kd, theta_bar) per phase, for the kernels."""
        return np.ascontiguousarray(np.hstack([self.kp, self.kd, self.setpoint]))

    def key(self) -> tuple[float, ...]:
        """A hashable key (for caches)."""
        return tuple(self.pack().ravel().tolist())
