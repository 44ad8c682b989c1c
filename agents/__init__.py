"""Optimiser plugins behind one ask/tell agent interface (CMA-ES, Bayesian optimisation, RL, random
search). Built on :mod:`exo_gym`'s environment; ``exo_gym`` never imports this package."""
