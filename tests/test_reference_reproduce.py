"""The shipped references reproduce: one small unit of each track is rerun in this process and checked
against its row of the shipped file (``agents/benchmark/reference_data/``).

Exactly (``==`` on every stored float) when this process' :func:`~agents.benchmark.reference.machine_fingerprint`
equals the file's ``machine`` (the same CPU kernels: OpenBLAS' architecture and numba's target; the same
numpy, scipy, numba, torch and Python): the benchmark is deterministic on one machine. Otherwise within
``TOLERANCE`` = 1e-5 (a fraction of reduction, i.e. 0.001 points): :mod:`agents.benchmark.machine` measured
that another CPU's kernels move the env's rewards by 1e-13 to 1e-6 (relative, rewards near 1), so 1e-5 is ten
times the largest shift measured. That bound holds only for units whose trajectory does not amplify the
shift: the units rerun here are random search (its actions come from the seed alone) and CMA-ES (its update
uses the ranks of the rewards, which a 1e-6 shift changes only for two trials that close), never a GP-based
agent (``bo``, ``bo-optuna``, ``cbo``), whose fitted model turns a last-digit difference into another
trajectory; those agents' reference rows are statistical, compared over seeds by ``exo-gym report``'s
intervals.

Each rerun simulates 15 to 40 trials: slow.
"""

from __future__ import annotations

import math
import re

import pytest

from agents.benchmark import reference as R
from agents.benchmark.config import OptimiserConfig
from agents.benchmark.driver import run_track
from agents.benchmark.hil import HilConfig
from agents.benchmark.store import Store
from agents.benchmark.transfer import TransferConfig, phase1_units, run_unit

pytestmark = pytest.mark.slow

#: Tolerance of a reduction (fraction) on a machine whose fingerprint differs from the file's (see above).
TOLERANCE = 1e-5


def _shipped(track: str, preset: str = "quick") -> dict:
    path = R.find_reference(track, preset)
    if path is None and preset != "quick":
        pytest.skip(f"no {preset} reference of the {track} track ships")
    assert path is not None, f"no shipped {preset} reference of the {track} track"
    return R.load_reference(path)


def _same(actual, expected, exact: bool) -> bool:
    """Equal (``exact``), or within TOLERANCE: numbers (also in lists) compared, None only with None."""
    if isinstance(expected, list):
        return len(actual) == len(expected) and all(_same(a, e, exact) for a, e in zip(actual, expected))
    if expected is None or actual is None or isinstance(expected, (str, bool)):
        return actual == expected
    return actual == expected if exact else math.isclose(actual, expected, rel_tol=0.0, abs_tol=TOLERANCE)


def _check(row: dict, expected: dict, reference: dict) -> None:
    exact = R.machine_fingerprint() == reference["machine"]
    differ = {k: (row.get(k), v) for k, v in expected.items() if not _same(row.get(k), v, exact)}
    assert not differ, f"{'exactly' if exact else f'within {TOLERANCE}'}: rerun vs reference {differ}"


@pytest.mark.parametrize("preset", ["quick", "paper"])
def test_an_optimiser_cell_reproduces_its_reference_row(tmp_path, preset):
    """random search, strategy 3, seed 0, the preset's budget of trials (quick: 40, paper: 150)."""
    ref = _shipped("optimisers", preset)
    cfg = ref["config"]
    config = OptimiserConfig(agents=("random",), strategies=("3",), seeds=(0,), budget=cfg["budget"],
                             agent_kwargs={k: v for k, v in cfg["agent_kwargs"].items() if k == "random"},
                             env_kwargs=cfg["env_kwargs"], env_id=cfg["env_id"])
    assert run_track(config, tmp_path, workers=1, progress=False).status == "done"
    (row,) = R.build_reference(tmp_path)["runs"]
    (expected,) = [r for r in ref["runs"] if (r["agent"], r["strategy"], r["seed"]) == ("random", "3", 0)]
    _check(row, expected, ref)
    # and the rerun is comparable with the shipped reference: placed beside it, paired on its one seed
    md = "\n".join(R.placement_section(tmp_path, ref, name=f"optimisers-{preset}.json"))
    assert "Not comparable" not in md and "| 3 | random | this run | 0 |" in md
    assert re.search(r"^\| 3 \| random \| [\w-]+ \| 1 seed \|", md, re.MULTILINE), md


@pytest.mark.parametrize("preset", ["quick", "paper"])
def test_a_hil_cell_reproduces_its_reference_row(tmp_path, preset):
    """CMA-ES at 120 s per trial, strategy 3, seed 0 (quick: 15 trials of 30 min; paper: 30 trials of 60 min),
    without the noise-free reference cell (it is the optimum, not a row)."""
    ref = _shipped("hil", preset)
    cfg = ref["config"]
    config = HilConfig(agents=("cmaes",), strategies=("3",), seeds=(0,), evaluation_times=(120.0,), reference_budget=0,
                       agent_kwargs={"cmaes": cfg["agent_kwargs"].get("cmaes", {})}, env_kwargs=cfg["env_kwargs"],
                       env_id=cfg["env_id"], measurement=cfg["measurement"],
                       measurement_options=cfg["measurement_options"], minutes=cfg["minutes"])
    assert run_track(config, tmp_path, workers=1, progress=False).status == "done"
    (row,) = R.build_reference(tmp_path)["runs"]
    (expected,) = [r for r in ref["runs"] if (r["agent"], r["strategy"], r["seed"]) == ("cmaes@120s", "3", 0)]
    _check(row, expected, ref)


@pytest.mark.parametrize("preset", ["quick", pytest.param("full", marks=pytest.mark.slow)])
def test_a_transfer_oracle_reproduces_its_reference_row(tmp_path, preset):
    """The per-task CMA-ES optimum of the first task, strategy 3, seed 0 (the preset's oracle budget of trials)."""
    ref = _shipped("transfer", preset)
    cfg = ref["config"]
    config = TransferConfig(suite=cfg["suite"], strategies=("3",), seeds=(0,), budget=cfg["budget"],
                            adapt_budget=cfg["adapt_budget"], oracle_budget=cfg.get("oracle_budget"),
                            context_agents=(), env_kwargs=cfg["env_kwargs"], env_id=cfg["env_id"])
    unit = next(u for u in phase1_units(config) if u.kind == "optimum")
    with Store(tmp_path) as store:
        uid = store.ensure_unit(track="transfer", key=unit.key, phase=1, kind=unit.kind, method=unit.method,
                                strategy=unit.strategy, seed=unit.seed, task=unit.task, spec=unit.spec,
                                invocation_id=None)
    outcome = run_unit(unit, uid, [], ("store", str(tmp_path / "results.sqlite")))
    assert outcome["status"] == "done", outcome["error"]
    with Store(tmp_path, create=False, read_only=True) as store:
        rows = store.trials(uid, with_info=False)
    best = max([0.0] + [r["reduction"] for r in rows if r["feasible"] and r["reduction"] is not None])
    (expected,) = [o for o in ref["oracles"] if (o["strategy"], o["seed"], o["task"]) == ("3", 0, unit.task)]
    _check({"optimum": best, "trials": len(rows)}, {k: expected[k] for k in ("optimum", "trials")}, ref)
