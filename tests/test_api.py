"""The public API named in the README, as third-party code calls it."""

import subprocess
import sys

import numpy as np
import pytest

from exo_gym.biped import Biped
from exo_gym.gait import nominal_gait
from exo_gym.model import BipedParams
from tests.examples import EXAMPLES, run_examples


def test_biped_api_shapes():
    b = Biped()
    q = np.zeros(8)
    dq = np.ones(8)
    assert b.mass_matrix(q).shape == (8, 8)
    assert b.coriolis(q, dq).shape == (8, 8)
    assert b.gravity(q).shape == (8,)
    pts = b.points(q)
    for name in ("heel", "ankle", "knee", "hip", "swing_knee", "swing_ankle", "swing_heel", "toe", "com"):
        assert pts[name].shape == (2,)
    # accepts lists
    assert np.allclose(b.mass_matrix([0.0] * 8), b.mass_matrix(q))


def test_biped_with_other_parameters():
    heavy = Biped(BipedParams(hip_mass=50.0))
    assert heavy.mass_matrix(np.zeros(8))[0, 0] == pytest.approx(50.0 + 60.75 - 31.73)
    with pytest.raises(ValueError, match="BipedParams"):
        Biped({"hip_mass": 3})


def test_nominal_gait_api(gait):
    g = nominal_gait()
    assert g.state.shape == (16,)
    assert isinstance(g.period, float) and isinstance(g.speed, float) and isinstance(g.step_length, float)
    assert g.eigenvalues.shape == (12,)


@pytest.mark.slow
def test_demo_runs():
    out = subprocess.run([sys.executable, "-c", "import sys; from agents.cli import main; sys.exit(main(['gait']))"],
                         capture_output=True, text=True, timeout=300, check=False)
    assert out.returncode == 0, out.stderr
    assert "period" in out.stdout and "stable" in out.stdout


#: The agent examples' own flag for a shorter run: ten trials reach every agent's first model or generation
#: (bo and bo-optuna start modelling after 8, cmaes's first generation has 8) at a fifth of their default budget.
SHORT = ["--budget", "10"]


@pytest.mark.slow
def test_every_example_runs_as_a_script(tmp_path):
    """Every example runs as a script, in one fresh process one after the other (each would pay the same
    imports of torch and the kernels in a process of its own); the docs build runs the plot_* gallery ones
    too, each with its figures."""
    results = run_examples([(p, SHORT if p.name.startswith("agent_") else []) for p in EXAMPLES],
                           tmp_path / "examples.json")
    failed = {name: r["error"][-2000:] or r["stdout"][-500:] for name, r in results.items()
              if r["rc"] != 0 or "cost" not in r["stdout"]}
    assert not failed, failed
