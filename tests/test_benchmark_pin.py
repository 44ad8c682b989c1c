"""Pin: a small seeded run of each track (optimisers, transfer, hil) stores and reports exactly the values
recorded on the tree before the tracks redesign (``tests/data/benchmark_pin.json``).

Compared exactly: every stored trial (unit, index, action, reward, feasible, reduction) and every number of
the report's result sections (the wall-time and provenance sections are excluded: they measure this run).
Record again only for a deliberate change of results: ``python tests/test_benchmark_pin.py --record``.
"""

from __future__ import annotations

import json
import re
import sqlite3
import sys
from pathlib import Path

import pytest

PIN = Path(__file__).resolve().parent / "data" / "benchmark_pin.json"
FAST_ENV = {"trial": {"n_steps": 2, "stability": False}}
_NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")
#: report sections (``## ...`` headings) that measure this run, not its results
_MEASURED = ("time", "provenance", "idle")


# -- the runs (the only part that follows the tracks' API) --------------------------------------------------


def run_optimisers(out: Path) -> None:
    from agents.benchmark import OptimiserConfig, run_track

    config = OptimiserConfig(agents=("random", "cmaes", "bo"), strategies=("3",), seeds=(0,), budget=6,
                             agent_kwargs={"cmaes": {"popsize": 4},
                                           "bo": {"n_initial_points": 3, "acq_optimizer": "sampling"}},
                             env_kwargs=FAST_ENV)
    assert run_track(config, out, workers=1, progress=False).status == "done"


def run_transfer(out: Path) -> None:
    from agents.benchmark import TransferConfig, run_track

    config = TransferConfig(suite="slopes-quick", strategies=("3",), seeds=(0,), budget=2, adapt_budget=2,
                            context_agents=(), criteria=("mean",), adapt_agents=("cmaes",), env_kwargs=FAST_ENV)
    assert run_track(config, out, workers=1, progress=False).status == "done"


def run_hil(out: Path) -> None:
    from agents.benchmark import HilConfig, run_track

    config = HilConfig(agents=("cmaes",), strategies=("3",), seeds=(0,), measurement="torque",
                       evaluation_times=(30.0,), minutes=1.0, reference_budget=3,
                       agent_kwargs={"cmaes": {"popsize": 4}}, env_kwargs=FAST_ENV)
    assert run_track(config, out, workers=1, progress=False).status == "done"


def report_text(out: Path, track: str) -> str:
    if track == "transfer":
        from agents.benchmark.transfer_report import write_transfer_report

        return write_transfer_report(out).read_text()
    if track == "hil":
        from agents.benchmark.hil_report import write_hil_report

        return write_hil_report(out).read_text()
    from agents.benchmark.report import write_report

    return Path(write_report(out)).read_text()


def stored_trials(out: Path) -> list[list]:
    """Every stored trial as [unit, idx, action, reward, feasible, reduction], in a fixed order."""
    conn = sqlite3.connect(out / "results.sqlite")
    try:
        rows = conn.execute(
            "SELECT j.key, e.idx, e.action, e.reward, e.feasible, e.reduction FROM trials e "
            "JOIN units j USING (unit_id) WHERE j.kind != 'cell'").fetchall()
        rows += conn.execute(
            "SELECT c.method || ' s' || c.strategy || ' seed ' || c.seed, e.idx, e.action, e.reward, e.feasible, "
            "e.reduction FROM trials e JOIN units c USING (unit_id) WHERE c.kind = 'cell'").fetchall()
    finally:
        conn.close()
    return sorted([unit, idx, json.loads(action), reward, bool(feasible), reduction]
                  for unit, idx, action, reward, feasible, reduction in rows)


# -- the comparison -----------------------------------------------------------------------------------------

TRACKS = {"optimisers": run_optimisers, "transfer": run_transfer, "hil": run_hil}


def result_numbers(markdown: str) -> list[str]:
    """The numbers of the report's result sections, in order (as printed)."""
    out, keep = [], False  # the preamble names the file, the time and the commit
    for line in markdown.splitlines():
        if line.startswith("## "):
            keep = not any(w in line.lower() for w in _MEASURED)
            continue
        if keep and not line.startswith("!["):
            out += _NUMBER.findall(line)
    return out


def observe(track: str, out: Path) -> dict:
    TRACKS[track](out)
    return {"trials": stored_trials(out), "report": result_numbers(report_text(out, track))}


@pytest.mark.slow
@pytest.mark.parametrize("track", sorted(TRACKS))
def test_a_seeded_run_of_each_track_is_unchanged(track, tmp_path):
    expected = json.loads(PIN.read_text())[track]
    got = json.loads(json.dumps(observe(track, tmp_path / track)))  # the JSON round trip of the recording
    assert len(got["trials"]) == len(expected["trials"])
    for g, e in zip(got["trials"], expected["trials"]):
        assert g == e
    assert got["report"] == expected["report"]


if __name__ == "__main__" and sys.argv[1:] == ["--record"]:
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        PIN.write_text(json.dumps({t: observe(t, Path(tmp) / t) for t in sorted(TRACKS)}, indent=1) + "\n")
    print(f"recorded {PIN}")
