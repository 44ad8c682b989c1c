"""``exo-gym de-leva``: de Leva's male biped at the model's leg length and mass, beside the model (MODEL.md)."""

from __future__ import annotations

import argparse

NAME = "de-leva"
HELP = "de Leva's biped at the model's leg length, beside the model"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``exo-gym de-leva`` has no options."""


def run(args: argparse.Namespace) -> int:
    """Print de Leva's male biped beside the model's; returns the exit status."""
    from exo_gym.anthropometry import model_comparison

    print(model_comparison())
    return 0
