"""Normative human gait data and its kinematics in the 8-DOF model's coordinates (paper §IV-C3).

Two public formats are read into one :class:`GaitData`:

* **Fukuchi et al. 2018** (treadmill; PeerJ 6:e4640, CC BY 4.0): tab-separated ``WBDSnnwalkTkkang.txt``
  (joint and segment angles) and ``WBDSnnwalkTkkknt.txt`` (joint moments, GRF), one header line, then
  rows at uniform percent of the gait cycle (``Time`` 0..100, 101 rows), each side normalised to its
  own heel strike. Sagittal values are the ``*Z`` columns: angles in degrees, moments in N m/kg (both
  inferred from the magnitudes; the files state no units). The files carry no subject data: mass, leg
  length and speed are arguments (from the dataset's ``WBDSinfo``).
* **Embry et al. 2018** (incline; ``InclineExperiment.mat``, MATLAB v7.3 = HDF5, read with h5py):
  ``Gaitcycle/<subject>/<trial>/kinematics/jointangles/<side>/<joint>/x`` and
  ``.../kinetics/jointmoment/<side>/<joint>/x`` (sagittal component ``x``). Assumed layout (from public
  code that reads the file, not from its documentation): every dataset is (strides, 150) as h5py
  reads it (strides as rows), the 150 samples run from one heel strike to the next inclusive, angles
  are in degrees and moments in N mm/kg; ``cycles/<side>/time`` (strides, 150) [s] gives the stride
  times when present; ``subjectdetails`` is a 2 x k cell array of (name, value) references (a mass
  or weight entry [kg] and leg-length entries [mm] are used when found). Trial names give speed and
  incline: ``s1i10`` = 1 m/s, 10 deg uphill, ``s0x8d7x5`` = 0.8 m/s, 7.5 deg downhill (``x`` = decimal point).

Sign conventions. Both datasets use the clinical ones: hip flexion, knee flexion, ankle dorsiflexion and
pelvic anterior tilt positive (Plug-in Gait / Visual3D), foot pitch (Fukuchi ``FootAngleZ``) toe-up
positive from the horizontal; internal moments with knee extensor and ankle plantarflexor positive
(inferred for Fukuchi from the loading-response / terminal-swing / push-off pattern, assumed for Embry).
:class:`GaitData` holds each leg in the model's conventions, as if that leg were the stance leg
(``design/MODEL.md``: u(a) = (-sin a, cos a), walking toward -x, segment angles accumulate from phi):

=============  ===========================================  ====================================
GaitData       from the clinical angle                      model coordinate
=============  ===========================================  ====================================
``ankle``      + dorsiflexion                               theta_a = ankle[stance], theta_sa = -ankle[swing]
``knee``       - flexion                                    theta_k = knee[stance],  theta_sk = -knee[swing]
``hip``        + flexion (thigh relative to the pelvis)     theta_h = hip[stance] - hip[swing] (pelvis cancels)
``foot``       - foot pitch (toe down positive)             phi = foot[stance]
``pelvis``     + anterior tilt                              phi = pelvis - hip - knee - ankle (stance leg) when foot is absent
moments        knee + extensor, ankle - plantarflexor       the torque that increases theta_k / theta_a
=============  ===========================================  ====================================

Checked on Fukuchi WBDS01: the foot angle from the chain (pelvis, hip, knee, ankle) matches the measured
foot pitch within about a degree, so the mappings are consistent. Embry's own ``foot`` angle is not
read: its offset and sign are not documented where we could check them, while the chain uses only the
standard Plug-in Gait angles.

:func:`model_trajectory` turns one stride into q, q', q'' (n, 8) of the model, the contact phase and
the human torques on the model's joints, so that applying an exoskeleton law ``u = f(q, dq, phase)``
row by row is all that is left::

    traj = model_trajectory(load_fukuchi(".../WBDS01walkT05ang.txt", mass=74.3), stride_time=1.1)
    u = np.array([f(q, dq, name) for q, dq, name in zip(traj.q, traj.dq, traj.phase_names)])
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from .errors import ArgumentError, MissingDependencyError
from .model import FLAT, HEEL, PHASES, TOE, BipedParams
from .shaping import ShapingParams
from .simulation import shaping_torque
from .validation import positive, real

__all__ = [
    "GaitData",
    "ModelTrajectory",
    "embry_trials",
    "exo_torques",
    "leg_torques",
    "load_embry",
    "load_fukuchi",
    "model_trajectory",
    "parse_embry_trial",
]

DEG = math.pi / 180.0
#: Legs along GaitData's last axis: leg 0's heel strike starts the cycle.
LEGS = ("right", "left")


def _leg_array(name: str, value: object, shape: tuple[int, ...] | None) -> NDArray[np.float64]:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[2] != 2:
        raise ArgumentError(f"GaitData.{name} must have shape (strides, n, 2), got {arr.shape}")
    if shape is not None and arr.shape != shape:
        raise ArgumentError(f"GaitData.{name} must have shape {shape} like hip, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ArgumentError(f"GaitData.{name} must be finite (drop strides with missing samples)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class GaitData:
    """Normative gait of one condition, both legs on one time axis, in the model's conventions.

    Arrays are (strides, n, 2): stride, sample over the gait cycle, leg (:data:`LEGS`; leg 0's heel
    strike starts the cycle, leg 1 is on the same time axis). Angles [rad], moments [N m]; the sign
    conventions are the module docstring's table.

    :param condition: e.g. ``"WBDS01walkT05"`` or ``"AB01/s1i10"``
    :param percent: (n,) gait-cycle percentage of the samples, from 0 up to (not including) 100
    :param hip, knee, ankle: joint angles [rad]
    :param foot: stance-foot angle phi of each leg [rad], or None
    :param pelvis: pelvic tilt [rad] or None (used for phi when ``foot`` is None)
    :param knee_moment, ankle_moment: human joint moments [N m] or None
    :param mass: subject mass [kg] or None; ``leg_length``: [m] or None
    :param speed: walking speed [m/s] or None; ``incline``: ground incline [rad], positive uphill
    :param stride_time: (strides,) stride durations [s] or None
    :param source: "fukuchi", "embry" or another label
    """

    condition: str
    percent: NDArray[np.float64]
    hip: NDArray[np.float64]
    knee: NDArray[np.float64]
    ankle: NDArray[np.float64]
    foot: NDArray[np.float64] | None = None
    pelvis: NDArray[np.float64] | None = None
    knee_moment: NDArray[np.float64] | None = None
    ankle_moment: NDArray[np.float64] | None = None
    mass: float | None = None
    leg_length: float | None = None
    speed: float | None = None
    incline: float = 0.0
    stride_time: NDArray[np.float64] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        hip = _leg_array("hip", self.hip, None)
        object.__setattr__(self, "hip", hip)
        for name in ("knee", "ankle", "foot", "pelvis", "knee_moment", "ankle_moment"):
            value = getattr(self, name)
            if value is not None or name in ("knee", "ankle"):
                object.__setattr__(self, name, _leg_array(name, value, hip.shape))
        pc = np.asarray(self.percent, dtype=np.float64)
        if pc.shape != (hip.shape[1],):
            raise ArgumentError(f"GaitData.percent must have shape ({hip.shape[1]},), got {pc.shape}")
        if pc[0] != 0.0 or np.any(np.diff(pc) <= 0) or pc[-1] >= 100.0:
            raise ArgumentError("GaitData.percent must increase from 0 and stay below 100 (the cycle is periodic)")
        pc.setflags(write=False)
        object.__setattr__(self, "percent", pc)
        for name in ("mass", "leg_length", "speed"):
            if getattr(self, name) is not None:
                positive(f"GaitData.{name}", getattr(self, name))
        real("GaitData.incline [rad]", self.incline, low=-0.5, high=0.5, low_open=True, high_open=True)
        if self.stride_time is not None:
            st = np.asarray(self.stride_time, dtype=np.float64).reshape(-1)
            if st.shape != (hip.shape[0],) or not np.all(np.isfinite(st) & (st > 0)):
                raise ArgumentError(f"GaitData.stride_time must be {hip.shape[0]} positive durations [s], got {st!r}")
            object.__setattr__(self, "stride_time", st)

    @property
    def n_strides(self) -> int:
        return int(self.hip.shape[0])

    def mean(self) -> GaitData:
        """One stride: the mean over strides of every array."""
        changes: dict[str, object] = {}
        for name in ("hip", "knee", "ankle", "foot", "pelvis", "knee_moment", "ankle_moment"):
            v = getattr(self, name)
            if v is not None:
                changes[name] = v.mean(axis=0, keepdims=True)
        if self.stride_time is not None:
            changes["stride_time"] = np.array([self.stride_time.mean()])
        return replace(self, **changes)


# -- helpers -----------------------------------------------------------------------------------------


def _periodic_resample(
    values: NDArray[np.float64], pc_in: NDArray[np.float64], pc_out: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Linear periodic interpolation (period 100 %) along the last axis."""
    flat = values.reshape(-1, values.shape[-1])
    out = np.array([np.interp(pc_out, pc_in, row, period=100.0) for row in flat])
    return out.reshape(values.shape[:-1] + (pc_out.size,))


def _legs(
    right: NDArray[np.float64], left: NDArray[np.float64], pc: NDArray[np.float64], shift: float = 50.0
) -> NDArray[np.float64]:
    """(strides, n, 2): the right leg as given, the left leg moved from its own cycle onto the right's
    (its heel strike assumed at ``shift`` % of the right's cycle)."""
    left_on_right = _periodic_resample(left, pc, (pc - shift) % 100.0)
    return np.stack([right, left_on_right], axis=-1)


# -- Fukuchi -----------------------------------------------------------------------------------------

_FUKUCHI_ANG = {
    "hip": "HipAngleZ",
    "knee": "KneeAngleZ",
    "ankle": "AnkleAngleZ",
    "foot": "FootAngleZ",
    "pelvis": "PelvisAngleZ",
}
_FUKUCHI_KNT = {"knee_moment": "KneeMomentZ", "ankle_moment": "AnkleMomentZ"}
#: Clinical value -> model convention (module docstring): the sign of each quantity.
_SIGN = {"hip": 1.0, "knee": -1.0, "ankle": 1.0, "foot": -1.0, "pelvis": 1.0, "knee_moment": 1.0, "ankle_moment": -1.0}


def _read_table(path: Path, kind: str) -> tuple[list[str], NDArray[np.float64]]:
    try:
        with open(path, encoding="ascii") as fh:
            header = fh.readline().rstrip("\r\n").split("\t")
            with warnings.catch_warnings():  # a file with no rows is refused below, not warned about
                warnings.simplefilter("ignore", UserWarning)
                data = np.loadtxt(fh, delimiter="\t", ndmin=2)
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise ArgumentError(
            f"{path} is not a Fukuchi {kind} file (tab-separated, one header line, numbers): {exc}"
        ) from None
    if not header or header[0] != "Time" or data.shape[1] != len(header):
        raise ArgumentError(
            f"{path} is not a Fukuchi {kind} file: expected a 'Time' column first and one value per header column"
        )
    t = data[:, 0]
    if data.shape[0] < 5 or t[0] != 0.0 or t[-1] != 100.0 or not np.allclose(np.diff(t), t[1] - t[0]):
        raise ArgumentError(
            f"{path} is not a Fukuchi {kind} file: 'Time' must run uniformly from 0 to 100 (% of the gait cycle)"
        )
    if not np.all(np.isfinite(data)):
        raise ArgumentError(f"{path} has non-finite values")
    return header, data


def _column(header: list[str], data: NDArray[np.float64], name: str, path: Path) -> NDArray[np.float64]:
    if name not in header:
        raise ArgumentError(f"{path} is not a Fukuchi file of the expected kind: no column {name!r}")
    return data[:-1, header.index(name)]  # the last row (100 %) repeats the first


def load_fukuchi(
    path: str | Path,
    knt_path: str | Path | None = None,
    mass: float | None = None,
    leg_length: float | None = None,
    speed: float | None = None,
) -> GaitData:
    """One Fukuchi et al. 2018 trial (``WBDSnnwalkTkkang.txt``, and its ``knt.txt`` beside it).

    :param path: the ``*ang.txt`` file
    :param knt_path: the moments file; default the same name with ``knt.txt``, if it exists
    :param mass: subject mass [kg]; needed to turn the moments from N m/kg into N m (without it the
        moments are left out)
    :param leg_length: [m], for scaling the model; ``speed``: treadmill speed [m/s]
    :raises ValueError: when a file is not of this format (names the problem)
    """
    path = Path(path)
    header, data = _read_table(path, "angle")
    pc = data[:-1, 0]
    legs: dict[str, NDArray[np.float64]] = {}
    for key, col in _FUKUCHI_ANG.items():
        r = _column(header, data, "R" + col, path)
        l = _column(header, data, "L" + col, path)
        legs[key] = _SIGN[key] * DEG * _legs(r[None], l[None], pc)
    if knt_path is None:
        guess = path.with_name(path.name.replace("ang.txt", "knt.txt"))
        knt_path = guess if guess != path and guess.is_file() else None
    if knt_path is not None and mass is not None:
        kh, kd = _read_table(Path(knt_path), "moment")
        if kd.shape[0] != data.shape[0]:
            raise ArgumentError(f"{knt_path} has {kd.shape[0]} rows, the angle file {data.shape[0]}")
        for key, col in _FUKUCHI_KNT.items():
            r = _column(kh, kd, "R" + col, Path(knt_path))
            l = _column(kh, kd, "L" + col, Path(knt_path))
            legs[key] = _SIGN[key] * mass * _legs(r[None], l[None], pc)  # N m/kg -> N m
    condition = path.name[:-7] if path.name.endswith("ang.txt") else path.stem
    return GaitData(
        condition=condition, percent=pc, mass=mass, leg_length=leg_length, speed=speed, source="fukuchi", **legs
    )


# -- Embry -------------------------------------------------------------------------------------------

_TRIAL = re.compile(r"^s(\d+(?:x\d+)?)([id])(\d+(?:x\d+)?)$")


def parse_embry_trial(name: str) -> tuple[float, float]:
    """(speed [m/s], incline [rad], positive uphill) from an Embry trial name such as ``s0x8d7x5``."""
    m = _TRIAL.match(name)
    if not m:
        raise ArgumentError(f"not an Embry trial name (like 's1i10' or 's0x8d7x5'): {name!r}")
    speed = float(m.group(1).replace("x", "."))
    incline = float(m.group(3).replace("x", ".")) * DEG
    return speed, incline if m.group(2) == "i" else -incline


def _h5():
    try:
        import h5py
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError("reading the Embry dataset needs h5py (pip install h5py)") from exc
    return h5py


def _open_gaitcycle(path: str | Path):
    h5py = _h5()
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise ArgumentError(f"{path} is not an HDF5 / MATLAB v7.3 file: {exc}") from None
    if "Gaitcycle" not in f:
        f.close()
        raise ArgumentError(f"{path} is not an Embry InclineExperiment file: no 'Gaitcycle' group")
    return f


def embry_trials(path: str | Path) -> dict[str, list[str]]:
    """Subjects and their trial names in an ``InclineExperiment.mat``."""
    with _open_gaitcycle(path) as f:
        return {s: [t for t in f["Gaitcycle"][s] if t != "subjectdetails"] for s in f["Gaitcycle"]}


def _subject_details(f, group) -> dict[str, float]:
    """Name -> value of the ``subjectdetails`` cell array; empty when it is absent or unreadable."""
    out: dict[str, float] = {}
    if "subjectdetails" not in group:
        return out
    try:
        ds = group["subjectdetails"]
        refs = ds[()]
        if refs.ndim != 2 or refs.shape[0] != 2:
            return out
        for j in range(refs.shape[1]):
            raw = np.asarray(f[refs[0, j]][()]).ravel()
            name = "".join(chr(int(c)) for c in raw).strip().lower()
            value = np.asarray(f[refs[1, j]][()], dtype=np.float64).ravel()
            if value.size == 1 and np.isfinite(value[0]):
                out[name] = float(value[0])
    except (KeyError, TypeError, ValueError, OSError):
        return {}
    return out


def _sagittal(group, side: str, joint: str, where: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(group[side][joint]["x"][()], dtype=np.float64)
    except KeyError:
        raise ArgumentError(f"Embry file lacks {where}/{side}/{joint}/x") from None
    if arr.ndim != 2:
        raise ArgumentError(f"{where}/{side}/{joint}/x must be (strides, samples), got shape {arr.shape}")
    return arr


def load_embry(
    path: str | Path,
    subject: str,
    trial: str,
    mass: float | None = None,
    leg_length: float | None = None,
) -> GaitData:
    """One subject and trial of Embry et al. 2018's ``InclineExperiment.mat`` (layout: module docstring).

    Strides with a non-finite sample are dropped; right and left strides are paired by index (the
    shorter list sets the count) and the left leg is moved onto the right's cycle by half a cycle.

    :param mass: override (or supply) the subject's mass [kg]
    :param leg_length: override (or supply) the subject's leg length [m]
    :raises ValueError: for a file of another format, a missing subject / trial / group (named), or
        moments without a known mass
    """
    with _open_gaitcycle(path) as f:
        gc = f["Gaitcycle"]
        if subject not in gc:
            raise ArgumentError(f"no subject {subject!r} in {path}; subjects: {sorted(gc)}")
        sg = gc[subject]
        if trial not in sg:
            raise ArgumentError(
                f"no trial {trial!r} for {subject} in {path}; trials: {sorted(k for k in sg if k != 'subjectdetails')}"
            )
        details = _subject_details(f, sg)
        tg = sg[trial]
        try:
            angles = tg["kinematics"]["jointangles"]
        except KeyError:
            raise ArgumentError(f"{subject}/{trial} has no kinematics/jointangles group") from None
        raw: dict[str, dict[str, NDArray[np.float64]]] = {}
        for side in LEGS:
            raw[side] = {
                j: _sagittal(angles, side, j, f"{trial}/kinematics/jointangles")
                for j in ("hip", "knee", "ankle", "pelvis")
            }
        moments = tg["kinetics"]["jointmoment"] if "kinetics" in tg and "jointmoment" in tg["kinetics"] else None
        if moments is not None:
            for side in LEGS:
                for j in ("knee", "ankle"):
                    raw[side][j + "_moment"] = _sagittal(moments, side, j, f"{trial}/kinetics/jointmoment")
        times = {}
        if "cycles" in tg:
            for side in LEGS:
                if side in tg["cycles"] and "time" in tg["cycles"][side]:
                    times[side] = np.asarray(tg["cycles"][side]["time"][()], dtype=np.float64)
    if mass is None:
        mass = next((v for k, v in details.items() if "mass" in k or "weight" in k), None)
    if leg_length is None:
        legs_mm = [v for k, v in details.items() if "leg" in k and "length" in k]
        leg_length = float(np.mean(legs_mm)) / 1000.0 if legs_mm else None
    n_samples = {a.shape[1] for side in LEGS for a in raw[side].values()}
    if len(n_samples) != 1:
        raise ArgumentError(f"{subject}/{trial}: datasets disagree on samples per stride: {sorted(n_samples)}")
    n = n_samples.pop()
    pc = np.linspace(0.0, 100.0, n)[:-1]  # heel strike to heel strike inclusive; drop the repeat
    good = {}
    for side in LEGS:
        stack = np.stack(list(raw[side].values()))  # (k, strides, n)
        good[side] = np.flatnonzero(np.all(np.isfinite(stack), axis=(0, 2)))
    count = min(good["right"].size, good["left"].size)
    if count == 0:
        raise ArgumentError(f"{subject}/{trial}: no stride with finite samples on both legs")
    sel = {side: good[side][:count] for side in LEGS}
    fields: dict[str, NDArray[np.float64]] = {}
    for key in raw["right"]:
        r = raw["right"][key][sel["right"]][:, :-1]
        l = raw["left"][key][sel["left"]][:, :-1]
        if key.endswith("_moment"):
            if mass is None:
                raise ArgumentError(f"{subject}/{trial}: moments are per kg; pass mass= (no mass in subjectdetails)")
            scale = mass / 1000.0  # N mm/kg -> N m
        else:
            scale = DEG
        fields[key] = _SIGN[key] * scale * _legs(r, l, pc)
    stride_time = None
    if "right" in times and times["right"].ndim == 2 and times["right"].shape[0] > int(sel["right"].max()):
        t = times["right"][sel["right"]]
        stride_time = t[:, -1] - t[:, 0]
    speed, incline = parse_embry_trial(trial)
    return GaitData(
        condition=f"{subject}/{trial}",
        percent=pc,
        mass=mass,
        leg_length=leg_length,
        speed=speed,
        incline=incline,
        stride_time=stride_time,
        source="embry",
        **fields,
    )


# -- the model's trajectory ----------------------------------------------------------------------------


@dataclass(frozen=True)
class ModelTrajectory:
    """One stride of data in the model's coordinates (everything (n, ...) over the samples).

    :param condition: the data's condition
    :param percent: (n,) gait-cycle percentage; ``t`` (n,) time from the cycle's heel strike [s]
    :param q, dq, ddq: (n, 8) configuration, rates and accelerations, satisfying the phase's contact
        constraint (heel / flat: stance heel at the origin; flat: phi = slope; toe: origin at the toe)
    :param phase: (n,) contact phase HEEL / FLAT / TOE; ``stance`` (n,) stance leg index (:data:`LEGS`)
    :param tau_human: (n, 5) the human's joint moments on the model's joints [N m] (model signs, joint
        order :data:`exo_gym.model.JOINTS`), NaN where the data has none (always at the hip: the
        model's inter-thigh hip torque is not a human hip moment)
    :param params: the model scaled to the subject, slope set from the incline
    :param stride_time: [s]
    """

    condition: str
    percent: NDArray[np.float64]
    t: NDArray[np.float64]
    q: NDArray[np.float64]
    dq: NDArray[np.float64]
    ddq: NDArray[np.float64]
    phase: NDArray[np.int64]
    stance: NDArray[np.int64]
    tau_human: NDArray[np.float64]
    params: BipedParams
    stride_time: float

    @property
    def phase_names(self) -> tuple[str, ...]:
        """The phases as the names an :data:`exo_gym.simulation.ExoTorque` receives."""
        return tuple(PHASES[p] for p in self.phase)


def _contact_phases(
    phi: NDArray[np.float64],
    pc: NDArray[np.float64],
    slope: float,
    tol: float,
    bounds: tuple[float, float] | None,
    split: float,
) -> NDArray[np.int64]:
    """HEEL / FLAT / TOE per sample, per step (the halves [0, split) and [split, 100))."""
    phase = np.full(pc.size, TOE, dtype=np.int64)
    for start, end in ((0.0, split), (split, 100.0)):
        idx = np.flatnonzero((pc >= start) & (pc < end))
        if idx.size == 0:
            continue
        if bounds is not None:
            rel = pc[idx] - start
            phase[idx] = np.where(rel < bounds[0], HEEL, np.where(rel < bounds[1], FLAT, TOE))
            continue
        f = phi[idx]
        flat = np.flatnonzero(f >= slope - tol)
        i_flat = flat[0] if flat.size else idx.size
        after = np.flatnonzero(f[i_flat:] > slope + tol)
        i_toe = i_flat + after[0] if after.size else idx.size
        phase[idx[:i_flat]] = HEEL
        phase[idx[i_flat:i_toe]] = FLAT
        phase[idx[i_toe:]] = TOE
    return phase


def model_trajectory(
    data: GaitData,
    stride: int = 0,
    stride_time: float | None = None,
    params: BipedParams | None = None,
    phase_bounds: tuple[float, float] | None = None,
    flat_tolerance: float = 2.0 * DEG,
    use_foot: bool = True,
    split: float = 50.0,
) -> ModelTrajectory:
    """q, q', q'' (n, 8) of the model over one stride of ``data``, with contact phases and human torques.

    Each leg's angles are fitted with a periodic cubic spline over the stride (``CubicSpline``,
    ``bc_type="periodic"``) and differentiated; leg 0 stands from 0 to ``split`` % and leg 1 from
    ``split`` to 100 % (the model has no double support: heel strike hands the stance over). Within each
    step the stance foot angle phi sets the phase: heel contact until phi first comes within
    ``flat_tolerance`` of the slope, flat foot until it exceeds the slope by more than that, then toe
    contact; in the flat phase phi is set to the slope (rates 0). ``phase_bounds`` = (foot flat, heel off)
    in % after each step's heel strike overrides this.

    :param stride: which stride of ``data`` (see also :meth:`GaitData.mean`)
    :param stride_time: [s]; default the data's stride time (Embry); required when the data has none (Fukuchi)
    :param params: the model before scaling (default :class:`~exo_gym.model.BipedParams`); it is scaled by the subject's
        mass and leg length when known and gets ``slope = -incline``
    :param use_foot: phi from the measured foot angle when present (else from pelvis + hip, knee, ankle)
    :raises ValueError: for a missing stride time, a bad stride index, no way to get phi, or bad bounds
    """
    if not isinstance(data, GaitData):
        raise ArgumentError(f"data must be a GaitData, got {type(data).__name__}")
    if not (isinstance(stride, (int, np.integer)) and 0 <= stride < data.n_strides):
        raise ArgumentError(f"stride must be an index in [0, {data.n_strides}), got {stride!r}")
    if stride_time is None and data.stride_time is not None:
        stride_time = float(data.stride_time[stride])
    if stride_time is None:
        raise ArgumentError("stride_time must be a positive duration [s] (the data has none), got None")
    stride_time = positive("stride_time [s]", stride_time)
    if not 0.0 < split < 100.0:
        raise ArgumentError(f"split must be in (0, 100) %, got {split!r}")
    if phase_bounds is not None and not (0.0 <= phase_bounds[0] <= phase_bounds[1] <= min(split, 100 - split)):
        raise ArgumentError(f"phase_bounds must be 0 <= foot flat <= heel off <= step length in %, got {phase_bounds!r}")
    base = BipedParams() if params is None else params
    if not isinstance(base, BipedParams):
        raise ArgumentError(f"params must be a BipedParams or None, got {type(base).__name__}")
    scaled = base.scaled(
        mass=1.0 if data.mass is None else data.mass / base.total_mass,
        length=1.0 if data.leg_length is None else data.leg_length / base.leg_length,
    ).replace(slope=0.0 - data.incline)

    pc = data.percent
    t = pc / 100.0 * stride_time
    knots = np.append(t, stride_time)

    def spline(a: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """(value, rate, acceleration) (n, 2) of a leg signal (n, 2)."""
        cs = CubicSpline(knots, np.vstack([a, a[:1]]), bc_type="periodic")
        return cs(t), cs(t, 1), cs(t, 2)

    hip, knee, ankle = (spline(getattr(data, n)[stride]) for n in ("hip", "knee", "ankle"))
    if use_foot and data.foot is not None:
        foot = spline(data.foot[stride])
    elif data.pelvis is not None:
        pelvis = spline(data.pelvis[stride])
        foot = tuple(pelvis[k] - hip[k] - knee[k] - ankle[k] for k in range(3))
    else:
        raise ArgumentError("the stance foot angle phi needs the foot angle or the pelvic tilt; the data has neither")

    n = pc.size
    stance = np.where(pc < split, 0, 1).astype(np.int64)
    rows = np.arange(n)
    st, sw = stance, 1 - stance
    q, dq, ddq = np.zeros((n, 8)), np.zeros((n, 8)), np.zeros((n, 8))
    for k, out in enumerate((q, dq, ddq)):
        out[:, 2] = foot[k][rows, st]
        out[:, 3] = ankle[k][rows, st]
        out[:, 4] = knee[k][rows, st]
        out[:, 5] = hip[k][rows, st] - hip[k][rows, sw]
        out[:, 6] = -knee[k][rows, sw]
        out[:, 7] = -ankle[k][rows, sw]

    slope = scaled.slope
    phase = _contact_phases(q[:, 2], pc, slope, float(flat_tolerance), phase_bounds, split)
    flat = phase == FLAT
    q[flat, 2], dq[flat, 2], ddq[flat, 2] = slope, 0.0, 0.0
    toe = phase == TOE
    lf = scaled.lf
    ph, w, a = q[toe, 2], dq[toe, 2], ddq[toe, 2]
    c, s = np.cos(ph), np.sin(ph)
    q[toe, 0], q[toe, 1] = lf * c, lf * s
    dq[toe, 0], dq[toe, 1] = -lf * s * w, lf * c * w
    ddq[toe, 0], ddq[toe, 1] = -lf * (c * w**2 + s * a), lf * (-s * w**2 + c * a)

    tau = np.full((n, 5), np.nan)
    if data.ankle_moment is not None:
        am = data.ankle_moment[stride]
        tau[:, 0] = am[rows, st]
        tau[:, 4] = -am[rows, sw]
    if data.knee_moment is not None:
        km = data.knee_moment[stride]
        tau[:, 1] = km[rows, st]
        tau[:, 3] = -km[rows, sw]
    return ModelTrajectory(
        condition=data.condition,
        percent=pc.copy(),
        t=t,
        q=q,
        dq=dq,
        ddq=ddq,
        phase=phase,
        stance=stance,
        tau_human=tau,
        params=scaled,
        stride_time=float(stride_time),
    )


def exo_torques(traj: ModelTrajectory, shaping: ShapingParams) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Law (10) along a trajectory: u (n, 5) [N m] (model joints, unsaturated) and the matching
    residual (n,); NaN at the samples where the closed-loop inertia M~ is not positive definite."""
    if not isinstance(shaping, ShapingParams):
        raise ArgumentError(f"shaping must be ShapingParams, got {type(shaping).__name__}")
    n = traj.q.shape[0]
    u = np.full((n, 5), np.nan)
    res = np.full(n, np.nan)
    for i in range(n):
        try:
            u[i], res[i] = shaping_torque(traj.q[i], traj.dq[i], int(traj.phase[i]), shaping, traj.params)
        except ValueError:
            continue
    return u, res


def leg_torques(traj: ModelTrajectory, torques: NDArray[np.float64]) -> NDArray[np.float64]:
    """Leg 0's (ankle, knee) torques (n, 2) over the whole cycle from model-joint torques (n, 5): the
    stance joints while it stands, the swing joints (sign flipped) while it swings; positive = ankle
    dorsiflexion and knee extension (the paper's Fig. 4 convention)."""
    torques = np.asarray(torques, dtype=np.float64)
    if torques.shape != (traj.q.shape[0], 5):
        raise ArgumentError(f"torques must have shape {(traj.q.shape[0], 5)}, got {torques.shape}")
    standing = traj.stance == 0
    ankle = np.where(standing, torques[:, 0], -torques[:, 4])
    knee = np.where(standing, torques[:, 1], -torques[:, 3])
    return np.stack([ankle, knee], axis=1)
