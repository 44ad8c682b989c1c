"""The contact phases of one step: their codes in the kernels and their names, in the order they occur."""

from __future__ import annotations

__all__ = ["FLAT", "HEEL", "PHASES", "TOE"]

#: Contact phases of one step, in the order they occur (``PHASES[code]`` names a phase code).
PHASES = ("heel", "flat", "toe")
HEEL, FLAT, TOE = 0, 1, 2
