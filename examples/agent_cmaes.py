"""
Agent: cmaes
============

CMA-ES (pycma) with the paper's Algorithm 1 on the energy-shaping env.

Run: ``python examples/agent_cmaes.py [--env ID] [--strategy N] [--budget N] [--seed S]``
"""

from _agent_example import run_example

if __name__ == "__main__":
    agent, result = run_example("cmaes", __doc__, budget=45, popsize=8, sigma0=0.3, algorithm1=True)
    print(f"CMA-ES generations accepted {agent.n_generations}, repeated {agent.n_repeats}; "
          f"warm-start updates after trials {list(result.warm_start_commits)}")
