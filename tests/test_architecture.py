"""The import architecture: the contracts in pyproject.toml ``[tool.importlinter]``, checked by lint-imports.

The tree keeps every contract; a copy of it with one new climb (a kernel importing the model, the
model importing the simulation, a cycle) breaks the contract that forbids it, so the contracts are
not vacuous.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))


def _lint(root: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(root))
    return subprocess.run([LINT, "--config", str(root / "pyproject.toml"), "--no-cache"], cwd=root, env=env,
                          capture_output=True, text=True, timeout=600, check=False)


def test_the_tree_keeps_every_contract():
    out = _lint(ROOT)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-2000:]
    assert "0 broken" in out.stdout


@pytest.fixture()
def tree(tmp_path) -> Path:
    """A copy of the packages and the contracts."""
    for name in ("exo_gym", "agents"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    return tmp_path


SLOW = pytest.mark.slow


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        pytest.param("exo_gym/kernels/rhs.py", "from ..model import BipedParams", "imports nothing else of exo_gym",
                     id="kernel-climbs-to-model"),
        pytest.param("exo_gym/kernels/step.py", "import agents.common", "imports nothing else of exo_gym",
                     id="kernel-imports-agents", marks=SLOW),
        pytest.param("exo_gym/model.py", "from .simulation import simulate_step", "exo_gym layers", id="model-climbs",
                     marks=SLOW),
        pytest.param("exo_gym/simulation.py", "from .trial import evaluate", "exo_gym layers", id="simulation-climbs",
                     marks=SLOW),
        pytest.param("exo_gym/trial.py", "import agents", "never imports agents", id="agents", marks=SLOW),
        pytest.param("exo_gym/stats.py", "from .normative_torques import CSV_COLUMNS", "without a cycle", id="cycle",
                     marks=SLOW),
        pytest.param("agents/common/runner.py", "from agents.benchmark import run_track", "agents layers",
                     id="agents-common-climbs-to-benchmark", marks=SLOW),
        pytest.param("agents/cmaes.py", "from agents.cli import main", "agents layers", id="plugin-climbs-to-cli",
                     marks=SLOW),
        pytest.param("agents/benchmark/config.py", "from .driver import run_track", "agents' modules import each other",
                     id="agents-cycle", marks=SLOW),
    ],
)
def test_a_new_climb_breaks_its_contract(tree, module, line, contract):
    path = tree / module
    path.write_text(path.read_text() + f"\n\ndef _climb():\n    {line}\n")
    out = _lint(tree)
    assert out.returncode != 0
    broken = out.stdout.split("Broken contracts", 1)[-1]
    assert contract in broken, out.stdout[-4000:]
