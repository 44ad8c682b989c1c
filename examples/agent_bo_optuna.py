"""
Agent: bo_optuna
================

Bayesian optimisation (Optuna GPSampler) on the energy-shaping env.

Run: ``python examples/agent_bo_optuna.py [--env ID] [--strategy N] [--budget N] [--seed S]``
"""

from _agent_example import run_example

if __name__ == "__main__":
    run_example("bo-optuna", __doc__, budget=24, n_startup_trials=8)
