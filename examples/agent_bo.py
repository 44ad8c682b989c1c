"""
Agent: bo
=========

Bayesian optimisation (scikit-optimize GP) with the paper's Algorithm 2 on the energy-shaping env.

Run: ``python examples/agent_bo.py [--env ID] [--strategy N] [--budget N] [--seed S]``
"""

from _agent_example import run_example

if __name__ == "__main__":
    agent, result = run_example("bo", __doc__, budget=24, n_initial_points=8, acq_func="EI", algorithm2=True)
    print(f"skopt time per tell: {sum(agent.tell_times) / max(1, len(agent.tell_times)):.2f} s")
