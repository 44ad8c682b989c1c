"""Subjects for the biped from body height, mass and sex: de Leva (1996) anthropometric tables.

de Leva, P. (1996) "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters", J. Biomech.
29(9):1223-1230, Table 4 (mean young adults: male 1.741 m / 73.0 kg, female 1.735 m / 61.99 kg). The
table gives, per segment, its mass as a fraction of body mass, its length (here as a fraction of the
table's mean stature), its centre of mass (COM) as a fraction of the length from the proximal end and
its radius of gyration about the COM as a fraction of the length.

Mapping onto the planar 7-body biped (:class:`~exo_gym.model.BipedParams`):

- ``lt`` = thigh (hip joint centre -> knee joint centre), ``ls`` = shank (knee joint centre -> lateral
  malleolus), both in proportion to height; ``foot_length`` (heel -> toe tip) likewise.
- ``la`` (heel -> ankle, perpendicular to the sole) = :data:`ANKLE_HEIGHT` x height (Winter 2009,
  "Biomechanics and Motor Control of Human Movement", anthropometry figure: 0.039 H); ``lf`` (heel ->
  the toe pivot along the sole) = :data:`TOE_PIVOT` x foot length, the model's 0.2 m of a male de Leva
  foot at the model's height (the pivot is the ball of the foot, not the toe tip).
- ``hip_mass`` = everything above the hips (head, trunk, both arms) = body mass minus both legs.
- The model puts the shank and thigh COM at the segment middle and the foot COM half-way up the
  heel -> ankle line (:meth:`BipedParams.bodies <exo_gym.model.BipedParams.bodies>`); de Leva's COMs are elsewhere
  (thigh 41 %/36 % of its length from the hip, male/female). We keep the model's layout and give each segment the
  inertia *about the model's COM point* of the real segment, by the parallel-axis theorem,
  ``I = m (r_g L)^2 + m d^2`` with ``d`` the distance between de Leva's COM and the model's point
  (for the foot: the COM lies ``c L_foot`` ahead of the heel along the sole, so ``d = c L_foot``).
  So the second moment about that point is the real one; the COM itself (and so the segment's
  gravity torque) is off by ``d``, 5-14 % of the shank / thigh length (``exo-gym de-leva``).
- The radius of gyration is de Leva's "sagittal" column (the "transverse" one differs by <= 6 % for
  the leg segments).

de Leva's table holds means only; :data:`PROPORTION_LIMITS` bounds the ``proportions`` multipliers
and :func:`population` draws them with :data:`PROPORTION_SD`, our choice in the range of the
coefficients of variation anthropometric surveys report (a few % for segment lengths, about 10 %
for segment masses).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .errors import ArgumentError, ArgumentTypeError
from .model import BipedParams
from .validation import integer, real

__all__ = [
    "ANKLE_HEIGHT",
    "DE_LEVA",
    "FUKUCHI_SUBJECTS",
    "PROPORTION_KEYS",
    "PROPORTION_LIMITS",
    "PROPORTION_SD",
    "SEXES",
    "TOE_PIVOT",
    "Segment",
    "Subject",
    "model_comparison",
    "population",
    "subject_params",
]

SEXES = ("male", "female")


@dataclass(frozen=True)
class Segment:
    """One row of de Leva's Table 4 (fractions, dimensionless).

    :param mass: segment mass / body mass
    :param length: segment length / stature of the table's mean subject (0.0 where not needed)
    :param com: COM distance from the proximal end / segment length
    :param gyration: radius of gyration about the COM (sagittal column) / segment length
    """

    mass: float
    length: float = 0.0
    com: float = 0.0
    gyration: float = 0.0


def _table(stature_mm: float, rows: dict[str, tuple[float, float, float, float]]) -> Mapping[str, Segment]:
    """Rows of (mass %, length mm, COM %, radius of gyration %) -> fractions."""
    return MappingProxyType(
        {k: Segment(m / 100, length / stature_mm, c / 100, r / 100) for k, (m, length, c, r) in rows.items()}
    )


#: de Leva (1996) Table 4. Per sex: head, trunk (with neck), upper arm, forearm, hand (each one side,
#: length/COM not used here) and thigh, shank, foot (each one side).
DE_LEVA: Mapping[str, Mapping[str, Segment]] = MappingProxyType(
    {
        "male": _table(
            1741.0,
            {
                "head": (6.94, 0, 0, 0),
                "trunk": (43.46, 0, 0, 0),
                "upper_arm": (2.71, 0, 0, 0),
                "forearm": (1.62, 0, 0, 0),
                "hand": (0.61, 0, 0, 0),
                "thigh": (14.16, 422.2, 40.95, 32.9),
                "shank": (4.33, 434.0, 44.59, 25.5),
                "foot": (1.37, 258.1, 44.15, 25.7),
            },
        ),
        "female": _table(
            1735.0,
            {
                "head": (6.68, 0, 0, 0),
                "trunk": (42.57, 0, 0, 0),
                "upper_arm": (2.55, 0, 0, 0),
                "forearm": (1.38, 0, 0, 0),
                "hand": (0.56, 0, 0, 0),
                "thigh": (14.78, 368.5, 36.12, 36.9),
                "shank": (4.81, 432.3, 44.16, 27.1),
                "foot": (1.29, 228.3, 40.14, 29.9),
            },
        ),
    }
)

#: Heel -> ankle height perpendicular to the sole, as a fraction of stature (Winter 2009).
ANKLE_HEIGHT = 0.039
#: Heel -> toe pivot (ball of the foot) along the sole, as a fraction of the foot length: the model's
#: lf = 0.2 m over de Leva's male foot at the model's leg length (0.2 / 0.2581).
TOE_PIVOT = 0.775

#: Keys of ``proportions``: multipliers of de Leva's segment lengths and masses (both legs alike).
PROPORTION_KEYS = ("thigh_length", "shank_length", "foot_length", "thigh_mass", "shank_mass", "foot_mass")
#: Allowed range of every multiplier.
PROPORTION_LIMITS = (0.8, 1.2)
#: Standard deviation of the multipliers in :func:`population` (lengths, masses); draws are clipped to
#: +-2 sd.
PROPORTION_SD = MappingProxyType({k: (0.04 if k.endswith("_length") else 0.08) for k in PROPORTION_KEYS})

_HEIGHT_RANGE = (1.2, 2.3)  # accepted by subject_params [m]
_MASS_RANGE = (25.0, 200.0)  # accepted by subject_params [kg]


def _check_proportions(proportions: Mapping[str, float] | None) -> dict[str, float]:
    if proportions is None:
        return {k: 1.0 for k in PROPORTION_KEYS}
    if not isinstance(proportions, Mapping):
        raise ArgumentTypeError(f"proportions must be a mapping of {PROPORTION_KEYS} to floats, got {proportions!r}")
    unknown = set(proportions) - set(PROPORTION_KEYS)
    if unknown:
        raise ArgumentError(f"proportions: unknown keys {sorted(unknown)}; known: {PROPORTION_KEYS}")
    out = {k: 1.0 for k in PROPORTION_KEYS}
    lo, hi = PROPORTION_LIMITS
    for k, v in proportions.items():
        out[k] = real(f"proportions[{k!r}]", v, low=lo, high=hi)
    return out


def _check_sex(sex: str) -> str:
    if sex not in SEXES:
        raise ArgumentError(f"sex must be one of {SEXES}, got {sex!r}")
    return sex


def subject_params(
    height: float, mass: float, sex: str = "male", proportions: Mapping[str, float] | None = None
) -> BipedParams:
    """The biped of a subject (see the module docstring for the mapping).

    :param height: stature [m], 1.2-2.3
    :param mass: body mass [kg], 25-200
    :param sex: ``"male"`` or ``"female"`` (which de Leva table)
    :param proportions: multipliers of segment lengths / masses (:data:`PROPORTION_KEYS`, each within
        :data:`PROPORTION_LIMITS`); the upper body takes up the mass the legs gain or lose
    :returns: the subject's :class:`~exo_gym.model.BipedParams` (model default slope and g)
    """
    height = real("height [m]", height, low=_HEIGHT_RANGE[0], high=_HEIGHT_RANGE[1])
    mass = real("mass [kg]", mass, low=_MASS_RANGE[0], high=_MASS_RANGE[1])
    table = DE_LEVA[_check_sex(sex)]
    p = _check_proportions(proportions)
    seg: dict[str, tuple[float, float]] = {}  # (mass [kg], length [m])
    inertia: dict[str, float] = {}  # about the model's COM point [kg m^2]
    for name in ("thigh", "shank", "foot"):
        row = table[name]
        m = row.mass * mass * p[f"{name}_mass"]
        length = row.length * height * p[f"{name}_length"]
        # distance between de Leva's COM and the model's COM point: the middle of the shank / thigh;
        # for the foot the point above the heel, while the real COM is row.com of the way to the toe
        d = row.com * length if name == "foot" else abs(0.5 - row.com) * length
        seg[name] = (m, length)
        inertia[name] = m * ((row.gyration * length) ** 2 + d**2)
    hip_mass = mass - 2 * sum(m for m, _ in seg.values())
    if hip_mass <= 0:  # unreachable within PROPORTION_LIMITS (legs are < 45 % of body mass)
        raise ArgumentError(f"proportions leave no upper-body mass ({hip_mass:.2f} kg)")
    return BipedParams(
        foot_mass=seg["foot"][0],
        shank_mass=seg["shank"][0],
        thigh_mass=seg["thigh"][0],
        hip_mass=hip_mass,
        foot_inertia=inertia["foot"],
        shank_inertia=inertia["shank"],
        thigh_inertia=inertia["thigh"],
        la=ANKLE_HEIGHT * height,
        lf=TOE_PIVOT * seg["foot"][1],
        ls=seg["shank"][1],
        lt=seg["thigh"][1],
    )


@dataclass(frozen=True)
class Subject:
    """A person: name, sex, stature [m], body mass [kg] and segment proportions (:data:`PROPORTION_KEYS`).

    ``estimated`` names the fields that are estimates rather than measurements.
    """

    name: str
    sex: str
    height: float
    mass: float
    proportions: Mapping[str, float] = field(default_factory=dict)
    estimated: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ArgumentError(f"name must be a non-empty string, got {self.name!r}")
        _check_sex(self.sex)
        real("height [m]", self.height, low=_HEIGHT_RANGE[0], high=_HEIGHT_RANGE[1])
        real("mass [kg]", self.mass, low=_MASS_RANGE[0], high=_MASS_RANGE[1])
        object.__setattr__(self, "proportions", MappingProxyType(dict(self.proportions)))
        _check_proportions(self.proportions)

    @property
    def bmi(self) -> float:
        """Body-mass index [kg/m^2]."""
        return self.mass / self.height**2

    def params(self) -> BipedParams:
        """The subject's biped (:func:`subject_params`)."""
        return subject_params(self.height, self.mass, self.sex, self.proportions)


#: The three subjects of the Fukuchi et al. 2018 subset in ``shared/data/fukuchi2018`` (its README,
#: "Subject" table: mass from the dataset's WBDSinfo, sex and height from the dataset paper). WBDS03's
#: sex and height are not in the data: height is estimated from its leg length (0.94 m) with the mean
#: leg-length / height ratio of WBDS01-02 (0.5175), and the male table is assumed.
FUKUCHI_SUBJECTS: tuple[Subject, ...] = (
    Subject("WBDS01", "male", 1.725, 74.3),
    Subject("WBDS02", "female", 1.668, 52.9),
    Subject("WBDS03", "male", 1.816, 75.85, estimated=("sex", "height")),
)

#: Stature distribution per sex for :func:`population` (mean, sd, min, max) [m]; BMI range [kg/m^2].
_STATURE = {"male": (1.76, 0.07, 1.60, 1.95), "female": (1.63, 0.065, 1.50, 1.80)}
_BMI = (23.5, 3.0, 18.5, 30.0)


def _clipped_normal(rng: np.random.Generator, mean: float, sd: float, lo: float, hi: float) -> float:
    return float(np.clip(rng.normal(mean, sd), lo, hi))


def population(n: int, seed: int) -> list[Subject]:
    """``n`` synthetic adults, reproducible per ``seed``.

    Sex alternates (male first); stature is normal per sex and clipped (male 1.60-1.95 m, female
    1.50-1.80 m), BMI normal (23.5 +- 3) clipped to 18.5-30, and each proportion multiplier normal
    around 1 with :data:`PROPORTION_SD`, clipped to +-2 sd. Names are ``M01``, ``F02``, ...
    """
    n = integer("n", n, low=0)
    rng = np.random.default_rng(integer("seed", seed))
    subjects = []
    for i in range(n):
        sex = SEXES[i % 2]
        height = round(_clipped_normal(rng, *_STATURE[sex]), 3)
        bmi = _clipped_normal(rng, *_BMI)
        props = {k: round(_clipped_normal(rng, 1.0, sd, 1 - 2 * sd, 1 + 2 * sd), 3) for k, sd in PROPORTION_SD.items()}
        name = f"{sex[0].upper()}{i + 1:02d}"
        subjects.append(Subject(name, sex, height, round(bmi * height**2, 2), props))
    return subjects


def model_comparison() -> str:
    """de Leva's male biped at the model's leg length and mass beside the model (MODEL.md)."""
    model = BipedParams()
    male = DE_LEVA["male"]
    height = model.leg_length / (male["thigh"].length + male["shank"].length)
    ours = subject_params(height, model.total_mass, "male")
    lines = [
        f"de Leva male biped for the model's leg length {model.leg_length:.3f} m (height {height:.3f} m) "
        f"and mass {model.total_mass:.2f} kg, beside the model (MODEL.md):",
        f"{'field':<14}{'model':>10}{'de Leva':>10}{'ratio':>8}",
    ]
    for name in ("foot_mass", "shank_mass", "thigh_mass", "hip_mass", "foot_inertia", "shank_inertia",
                 "thigh_inertia", "la", "lf", "ls", "lt"):
        a, b = getattr(model, name), getattr(ours, name)
        ratio = f"{b / a:8.3f}" if a else f"{'-':>8}"
        lines.append(f"{name:<14}{a:10.4f}{b:10.4f}{ratio}")
    lines.append("COM moved to the segment middle, by d / L:")
    for sex in SEXES:
        t = DE_LEVA[sex]
        lines.append(f"  {sex:<7} thigh {abs(0.5 - t['thigh'].com):.1%}  shank {abs(0.5 - t['shank'].com):.1%}")
    return "\n".join(lines)
