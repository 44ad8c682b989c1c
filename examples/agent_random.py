"""
Agent: random
=============

Uniform random search (the baseline) on the energy-shaping env.

Run: ``python examples/agent_random.py [--env ID] [--strategy N] [--budget N] [--seed S]``
"""

from _agent_example import run_example

if __name__ == "__main__":
    run_example("random", __doc__, budget=40)
