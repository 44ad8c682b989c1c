"""
Agent: sac
==========

SAC (stable-baselines3) on the one-step energy-shaping env: one episode = one trial.

Run: ``python examples/agent_sac.py [--env ID] [--strategy N] [--budget N] [--seed S]``
"""

from _agent_example import run_example

if __name__ == "__main__":
    run_example("sac", __doc__, budget=40)
