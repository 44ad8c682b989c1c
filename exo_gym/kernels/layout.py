"""Every packed vector the compiled kernels exchange, declared once: the layouts and their offsets.

A :class:`Layout` is an ordered list of named fields, each a number of float64 entries; offsets follow
from the order. The module-level integers below (``P_*`` model, ``X_*`` shaping settings, ``Q_*``
integrated state, ``O_*`` options, ``S_*`` step statistics, ``REC_*`` record) are read from the layouts,
so no offset is written by hand anywhere. numba freezes module-level integers into the compiled code
as constants, which is what the kernels need; :func:`~exo_gym.caching.kernel_fingerprint` keys the
kernel cache by this file (and the other kernel sources), so a changed layout never meets stale
compiled code.

=================  ===============================================================================
layout             what it packs
=================  ===============================================================================
:data:`MODEL`      the biped (:meth:`~exo_gym.model.BipedParams.pack`), (49,)
:data:`EXO_PAR`    one phase row of the shaping law's settings (:meth:`~exo_gym.shaping.ShapingParams.pack`), (32,)
:data:`STATE`      the vector integrated within a phase: reduced coordinates, rates, running integrals, (24,)
:data:`OPTIONS`    integrator tolerances and the bounds that end a trial (:meth:`~exo_gym.simulation.SimOptions.pack`), (9,)
:data:`STATS`      counters and maxima of one step, (13,)
:data:`RECORD`     one row of a step's record (:attr:`~exo_gym.simulation.StepResult.record`), (32,)
=================  ===============================================================================
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ArgumentError, UnknownFieldError

__all__ = ["EXO_PAR", "LAYOUTS", "MODEL", "OPTIONS", "RECORD", "STATE", "STATS", "Field", "Layout"]


@dataclass(frozen=True)
class Field:
    """One named block of a layout: ``size`` entries from ``offset``; ``columns`` names each entry."""

    name: str
    offset: int
    size: int
    columns: tuple[str, ...]

    @property
    def slice(self) -> slice:
        return slice(self.offset, self.offset + self.size)


class Layout:
    """An ordered set of named fields packed into one float64 vector.

    :param name: what the vector is (for messages)
    :param fields: ``(name, size)`` or ``(name, column names)`` in order; a field of size 1 has the
        column name of the field, a larger one ``name0, name1, ...`` unless named explicitly
    """

    def __init__(self, name: str, fields: Sequence[tuple[str, int | Sequence[str]]]) -> None:
        self.name = name
        out: dict[str, Field] = {}
        offset = 0
        for fname, spec in fields:
            if fname in out:
                raise ArgumentError(f"layout {name!r}: field {fname!r} declared twice")
            if isinstance(spec, int):
                if spec < 1:
                    raise ArgumentError(f"layout {name!r}: field {fname!r} needs a size >= 1, got {spec}")
                cols = (fname,) if spec == 1 else tuple(f"{fname}{i}" for i in range(spec))
            else:
                cols = tuple(spec)
                if not cols:
                    raise ArgumentError(f"layout {name!r}: field {fname!r} names no column")
            out[fname] = Field(fname, offset, len(cols), cols)
            offset += len(cols)
        self.fields: Mapping[str, Field] = out
        self.size = offset
        self.columns: tuple[str, ...] = tuple(c for f in out.values() for c in f.columns)
        if len(set(self.columns)) != len(self.columns):
            raise ArgumentError(f"layout {name!r}: column names repeat")

    def __repr__(self) -> str:
        return f"Layout({self.name!r}, size={self.size}, fields={list(self.fields)})"

    def __getitem__(self, name: str) -> Field:
        try:
            return self.fields[name]
        except KeyError:
            raise UnknownFieldError(f"layout {self.name!r} has no field {name!r}; its fields: {list(self.fields)}") from None

    def offset(self, name: str) -> int:
        """Index of the field's first entry."""
        return self[name].offset

    def slice(self, name: str) -> slice:
        """The field's entries, as a slice of the packed vector (or of a record's columns)."""
        return self[name].slice

    def column(self, name: str) -> int:
        """Index of one column by its name (``"q3"``, ``"lambda_phi"``)."""
        try:
            return self.columns.index(name)
        except ValueError:
            raise UnknownFieldError(f"layout {self.name!r} has no column {name!r}; its columns: {list(self.columns)}") from None

    def pack(self, **values: ArrayLike) -> NDArray[np.float64]:
        """The vector (size,) from one value per field (scalars for size-1 fields, arrays of the field's size)."""
        missing = [f for f in self.fields if f not in values]
        extra = [k for k in values if k not in self.fields]
        if missing or extra:
            raise ArgumentError(f"layout {self.name!r}: missing fields {missing}, unknown fields {extra}")
        vec = np.zeros(self.size)
        for fname, v in values.items():
            f = self.fields[fname]
            arr = np.asarray(v, dtype=np.float64).ravel()
            if arr.size != f.size:
                raise ArgumentError(f"layout {self.name!r}: field {fname!r} takes {f.size} values, got {arr.size}")
            vec[f.slice] = arr
        return vec

    def unpack(self, vec: ArrayLike) -> dict[str, float | NDArray[np.float64]]:
        """Field name -> value (float for size-1 fields, a copy (size,) otherwise) of a packed vector."""
        arr = np.asarray(vec, dtype=np.float64)
        if arr.shape != (self.size,):
            raise ArgumentError(f"layout {self.name!r}: expected a vector of shape ({self.size},), got {arr.shape}")
        return {n: float(arr[f.offset]) if f.size == 1 else arr[f.slice].copy() for n, f in self.fields.items()}


#: The biped: gravity [m/s^2], slope [rad], lengths [m], total mass [kg], the chain constants b (6,) [kg m]
#: and D (6 x 6, row-major) [kg m^2] of :meth:`~exo_gym.model.BipedParams.chain`.
MODEL = Layout("model", [("g", 1), ("slope", 1), ("la", 1), ("ls", 1), ("lt", 1), ("lf", 1), ("m", 1),
                         ("b", 6), ("d", 36)])
#: One contact phase's shaping settings: the 5 x 5 scale matrix of M4 minus 1 (row-major), b(mu) - b (6,)
#: [kg m], and the first joint row of M4 that is scaled (5 = none; the scaled entries lie in [first:, first:]).
EXO_PAR = Layout("shaping settings", [("ds", 25), ("beta", 6), ("first", 1)])
#: Integrated within a phase: the six reduced coordinates z (phi and the five joints) [rad], their rates
#: [rad/s], and the running integrals of tau_h_j^2 and u_j^2 [N^2 m^2 s], the time saturated [s] and the
#: shaping law's squared matching residual [N^2 m^2 s].
STATE = Layout("integrated state", [("z", 6), ("dz", 6), ("tau_h_sq", 5), ("u_sq", 5), ("saturated", 1),
                                    ("residual_sq", 1)])
#: The integrator's tolerances, the step's time bound [s], the largest and first step [s], the failure
#: bounds (hip height [m], knee angle [rad]), the torque saturation [N m] and whether to record (0/1).
OPTIONS = Layout("options", [("rtol", 1), ("atol", 1), ("t_max", 1), ("h_max", 1), ("hip_min", 1),
                             ("knee_max", 1), ("u_max", 1), ("record", 1), ("h0", 1)])
#: One step's counters (dynamics evaluations, accepted and rejected integrator steps) and the largest
#: abs(u_j) applied and asked for before saturation [N m].
STATS = Layout("step statistics", [("evals", 1), ("accepted", 1), ("rejected", 1), ("u_abs_max", 5),
                                   ("u_request_max", 5)])
#: One record row: time [s], phase (0 heel, 1 flat, 2 toe), q, dq (8,) in the phase's coordinates, the
#: human and exoskeleton torques (5,) [N m], the contact multipliers (3,) [N, N, N m] and the matching
#: residual [N m].
RECORD = Layout("record", [("t", 1), ("phase", 1), ("q", 8), ("dq", 8), ("tau_h", 5), ("u", 5),
                           ("lambda", ("lambda_x", "lambda_y", "lambda_phi")), ("residual", 1)])

#: Every layout by its module name.
LAYOUTS: dict[str, Layout] = {"MODEL": MODEL, "EXO_PAR": EXO_PAR, "STATE": STATE, "OPTIONS": OPTIONS,
                              "STATS": STATS, "RECORD": RECORD}

# the offsets the compiled kernels read (module-level ints: numba compiles them in as constants)
P_G, P_SLOPE, P_LA, P_LS, P_LT, P_LF, P_M, P_B, P_D = (MODEL.offset(n) for n in MODEL.fields)
P_SIZE = MODEL.size
X_DS, X_BETA, X_FIRST = (EXO_PAR.offset(n) for n in EXO_PAR.fields)
N_EXO_PAR = EXO_PAR.size
NZ = STATE["z"].size
N_DYN = STATE.offset("tau_h_sq")  # the dynamics part (z, z'); the rest are running integrals
Q_TH, Q_U, Q_SAT, Q_RES = (STATE.offset(n) for n in ("tau_h_sq", "u_sq", "saturated", "residual_sq"))
N_Y = STATE.size
N_QUAD = N_Y - N_DYN
O_RTOL, O_ATOL, O_TMAX, O_HMAX, O_HIP_MIN, O_KNEE_MAX, O_UMAX, O_RECORD, O_H0 = (OPTIONS.offset(n) for n in OPTIONS.fields)
N_OPT = OPTIONS.size
S_EVALS, S_ACCEPTED, S_REJECTED, S_UABS, S_UREQ = (STATS.offset(n) for n in STATS.fields)
N_STATS = STATS.size
REC_T, REC_PHASE, REC_Q, REC_DQ, REC_TH, REC_U, REC_LAM, REC_RES = (RECORD.offset(n) for n in RECORD.fields)
N_REC = RECORD.size
