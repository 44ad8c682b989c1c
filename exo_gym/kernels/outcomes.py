"""Outcome codes of a compiled step and what each means (:attr:`~exo_gym.simulation.StepResult.reason`)."""

from __future__ import annotations

__all__ = ["REASONS"]

OK, TIMEOUT, HIP_LOW, KNEE_FOLD, NONFINITE, STEP_UNDERFLOW, SWING_BELOW, BACKWARD, NOT_PD = range(9)
#: Outcome code -> reason string.
REASONS = {
    OK: "ok",
    TIMEOUT: "no heel strike within the time bound",
    HIP_LOW: "fell: hip below the minimum height",
    KNEE_FOLD: "fell: stance knee folded beyond the limit",
    NONFINITE: "diverged: non-finite state",
    STEP_UNDERFLOW: "diverged: integrator step size underflow",
    SWING_BELOW: "swing heel came up through the ground",
    BACKWARD: "stepped backward: heel strike behind the stance toe",
    NOT_PD: "closed-loop inertia M~ not positive definite",
}
