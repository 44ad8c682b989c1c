"""Reference results on tiny hand-made stores of each track: what a reference file keeps (checked against
brute force over the stored trials), its metadata and format-version check, the placement of a new run
beside it (bootstrap intervals and paired comparisons as :mod:`agents.benchmark.statistics` computes them),
the refusal of an incomparable run, and the ``exo-gym reference`` and ``exo-gym report --reference`` commands."""

from __future__ import annotations

import json
import math
import socket
from unittest import mock

import numpy as np
import pytest

import tests.toy_env  # noqa: F401  (registers the toy-test suite)
from agents.benchmark import reference as R
from agents.benchmark.statistics import bootstrap_ci, paired_comparison
from agents.benchmark.store import Store
from agents.cli import main
from exo_gym.errors import ArgumentError, ExoGymError
from exo_gym.tasks import suite

BUDGET = 12
OPT_CONFIG = {"agents": ["random", "cmaes"], "strategies": ["3", "6"], "seeds": [0, 1, 2], "budget": BUDGET,
              "agent_kwargs": {}, "env_kwargs": {}, "env_id": "toy", "preset": "quick"}


def _invocation(store: Store, config: dict, preset: str, command: str = "exo-gym bench optimisers --quick") -> None:
    iid = store.start_invocation(command=command, preset=preset, config=config, versions={"exo_gym": "0.0.test"},
                                 env_spec={"id": "toy"}, git_commit="0123abc", host=socket.gethostname(), python="3")
    store.finish_invocation(iid, "done")


def _row(unit_id: int, idx: int, reward: float, feasible: bool, **extra) -> dict:
    return {"unit_id": unit_id, "idx": idx, "action": [0.0], "reward": reward, "feasible": int(feasible),
            "reduction": 1.0 + reward if feasible else None, "eval_time": 0.1, "agent_time": 0.0,
            "reason": "" if feasible else "fell", "info": {}, **extra}


def _rewards(agent: str, strategy: str, seed: int, n: int = BUDGET) -> tuple[np.ndarray, np.ndarray]:
    gen = np.random.default_rng([len(agent), int(strategy), seed])
    feasible = gen.random(n) < 0.7
    return np.where(feasible, -1.0 + gen.uniform(-0.2, 0.4, n), -1.5 - gen.random(n)), feasible


def _optimisers_store(path, config: dict = OPT_CONFIG, *, pending: bool = False) -> dict:
    """A finished optimiser bench of ``config``; returns {(agent, strategy, seed): (rewards, feasible)}."""
    data = {}
    with Store(path) as store:
        for a in config["agents"]:
            for s in config["strategies"]:
                for seed in config["seeds"]:
                    rewards, feasible = data[(a, s, seed)] = _rewards(a, s, seed, config["budget"])
                    cid = store.ensure_cell(agent=a, strategy=s, seed=seed, budget=config["budget"], agent_kwargs={},
                                            env_kwargs=config["env_kwargs"], env_id=config["env_id"],
                                            invocation_id=None)
                    for i, (r, f) in enumerate(zip(rewards, feasible)):
                        store.add_trial(_row(cid, i, float(r), bool(f), agent=a, strategy=s, seed=seed))
                    store.set_cell(cid, status="pending" if pending else "done")
        _invocation(store, config, config["preset"])
    return data


def _best_so_far(rewards, feasible) -> np.ndarray:
    """Brute force: the reduction of the best feasible trial so far, floored at 0."""
    out, best, red = [], -math.inf, 0.0
    for r, f in zip(rewards, feasible):
        if f and r > best:
            best, red = r, max(0.0, 1.0 + r)
        out.append(red)
    return np.array(out)


@pytest.fixture(scope="module")
def opt_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "opt"
    return out, _optimisers_store(out)


@pytest.fixture(scope="module")
def opt_ref(opt_dir):
    """The reference of ``opt_dir`` (built once: it loads torch for the machine's fingerprint)."""
    return R.build_reference(opt_dir[0])


def test_an_optimiser_reference_keeps_each_runs_summary(opt_dir, opt_ref):
    data = opt_dir[1]
    ref = opt_ref
    assert ref["track"] == "optimisers" and ref["preset"] == "quick" and ref["checkpoints"] == [1, 2, 5, 10, BUDGET]
    assert len(ref["runs"]) == len(data)
    for run in ref["runs"]:
        rewards, feasible = data[(run["agent"], run["strategy"], run["seed"])]
        bsf = _best_so_far(rewards, feasible)
        assert run["final"] == bsf[-1]
        assert run["best_so_far"] == [bsf[c - 1] for c in ref["checkpoints"]]
        assert run["feasible_share"] == feasible.mean() and run["n"] == BUDGET
        assert run["best_reward_any"] == rewards.max()
        for target, n in zip(ref["targets"], run["trials_to_target"]):
            hit = np.flatnonzero(bsf >= target)
            assert n == (int(hit[0]) + 1 if hit.size else None)
    assert "info" not in json.dumps(ref["runs"])  # summaries, never the trials


def test_the_reference_file_says_how_it_was_made_and_reads_back(opt_ref, tmp_path):
    ref = opt_ref
    path = R.write_reference(ref, tmp_path)
    assert path.name == "optimisers-quick.json"
    back = R.load_reference(path)
    assert back == ref
    assert back["format"] == R.FORMAT and back["format_version"] == R.FORMAT_VERSION
    assert back["config"] == OPT_CONFIG and back["commands"] == ["exo-gym bench optimisers --quick"]
    assert back["git_commit"] == "0123abc" and back["exo_gym"] == "0.0.test"
    assert back["machine"] == R.machine_fingerprint()  # built on the bench's host: this machine
    assert back["wall_time"] >= 0 and back["created"].endswith("Z")


@pytest.mark.parametrize("change, match", [
    ({"format_version": R.FORMAT_VERSION + 1}, f"format version {R.FORMAT_VERSION + 1}, this exo_gym reads version"),
    ({"format_version": None}, "format version None"),
    ({"format": "something.else"}, "not an exo_gym reference file"),
    ({"track": "walking"}, "unknown track 'walking'"),
])
def test_loading_checks_the_format_and_its_version(opt_ref, tmp_path, change, match):
    ref = {**opt_ref, **change}
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(ref))
    with pytest.raises(R.ReferenceFormatError, match=match):
        R.load_reference(path)


def test_a_file_that_is_not_json_is_refused(tmp_path):
    path = tmp_path / "x.json"
    path.write_text("{not json")
    with pytest.raises(R.ReferenceFormatError, match="not JSON"):
        R.load_reference(path)


def test_an_unfinished_run_makes_no_reference(tmp_path):
    _optimisers_store(tmp_path / "o", pending=True)
    with pytest.raises(R.IncompleteRunError, match="12 of 12 optimisers units are not done"):
        R.build_reference(tmp_path / "o")
    assert issubclass(R.IncompleteRunError, ExoGymError)


def test_placement_beside_the_reference_uses_the_bootstrap_and_the_paired_comparison(opt_ref, tmp_path):
    ref = opt_ref
    new_config = {**OPT_CONFIG, "agents": ["bo-optuna", "random"], "strategies": ["3"], "seeds": [1, 2, 3],
                  "preset": "quick (modified)"}
    data = _optimisers_store(tmp_path / "new", new_config)
    md = "\n".join(R.placement_section(tmp_path / "new", ref, name="ref.json"))
    assert "Beside the reference results" in md and "`ref.json`" in md and "reruns nothing" in md

    def ci_text(values):
        ci = bootstrap_ci(values, confidence=0.95)
        return f"{100 * ci.estimate:.1f} [{100 * ci.low:.1f}, {100 * ci.high:.1f}]"

    new_final = {seed: _best_so_far(*data[("bo-optuna", "3", seed)])[-1] for seed in (1, 2, 3)}
    assert f"| 3 | bo-optuna | this run | 1, 2, 3 | {ci_text({('3', s): v for s, v in new_final.items()})} |" in md
    ref_final = {a: {r["seed"]: r["final"] for r in ref["runs"] if r["agent"] == a and r["strategy"] == "3"}
                 for a in ("random", "cmaes")}
    assert f"| 3 | cmaes | reference | 0, 1, 2 | {ci_text({('3', s): v for s, v in ref_final['cmaes'].items()})} |" in md
    assert "| 6 |" not in md  # the run's strategies only
    best = max(ref_final, key=lambda a: np.mean(list(ref_final[a].values())))
    pc = paired_comparison({("3", s): new_final[s] for s in (1, 2)}, {("3", s): ref_final[best][s] for s in (1, 2)})
    d = pc.difference
    assert (f"| 3 | bo-optuna | {best} | 2 seeds | {100 * d.estimate:.1f} [{100 * d.low:.1f}, {100 * d.high:.1f}] | "
            f"{pc.wins}/{pc.losses}/{pc.ties} | {pc.p_value:.3g} |") in md


@pytest.mark.parametrize("change, reason", [
    ({"budget": 10}, "budget differs (this run 10, the reference 12)"),
    ({"env_kwargs": {"trial": {"n_steps": 6}}}, 'env_kwargs differs (this run {"trial": {"n_steps": 6}}, the reference {})'),
    ({"env_id": "other"}, 'env_id differs (this run "other", the reference "toy")'),
    ({"strategies": ["3", "5"]}, "strategies 5 are not in the reference (it has 3, 6); run the reference's strategies, or a subset"),
])
def test_an_incomparable_run_gets_one_line_naming_the_setting(opt_ref, tmp_path, change, reason):
    ref = opt_ref
    assert R.incomparable(ref, "optimisers", {**OPT_CONFIG, **change}) == reason
    _optimisers_store(tmp_path / "new", {**OPT_CONFIG, **change, "agents": ["random"], "seeds": [0]})
    md = R.placement_section(tmp_path / "new", ref, name="ref.json")
    assert md[1:] == [f"Not comparable with the reference `ref.json`: {reason}.\n"]


def test_a_reference_of_another_track_is_not_comparable(opt_ref):
    ref = opt_ref
    assert R.incomparable(ref, "hil", {}) == "the reference is of the optimisers track, the run of the hil track"


@pytest.mark.slow  # three reports with their figures
def test_report_appends_the_section_or_says_why_not(opt_ref, tmp_path, capsys):
    ref_file = R.write_reference(opt_ref, tmp_path / "ref.json")
    new = tmp_path / "new"
    _optimisers_store(new, {**OPT_CONFIG, "agents": ["bo-optuna"], "seeds": [0, 1]})
    assert main(["report", str(new), "--reference", str(ref_file)]) == 0
    out = capsys.readouterr().out
    assert "reference: optimisers placed beside ref.json" in out
    assert (new / "report.md").read_text().count("## Beside the reference results") == 1
    assert main(["report", str(new), "--reference", "none"]) == 0
    assert "Beside the reference" not in (new / "report.md").read_text() and "reference:" not in capsys.readouterr().out
    other = tmp_path / "other"
    _optimisers_store(other, {**OPT_CONFIG, "budget": 8, "agents": ["bo-optuna"], "seeds": [0]})
    assert main(["report", str(other), "--reference", str(ref_file)]) == 0
    assert ("reference: Not comparable with the reference `ref.json`: budget differs (this run 8, the reference 12)."
            in capsys.readouterr().out)


@pytest.mark.slow
def test_report_of_a_preset_nothing_ships_for_says_so(tmp_path, capsys):
    _optimisers_store(tmp_path / "o", {**OPT_CONFIG, "preset": "nothing-ships", "seeds": [0]})
    assert main(["report", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "reference: none shipped for the optimisers track's preset nothing-ships" in out


def test_a_store_without_a_bench_invocation_is_reported_but_not_placed(tmp_path, capsys):
    with Store(tmp_path / "o") as store:
        cid = store.ensure_cell(agent="random", strategy="3", seed=0, budget=1, agent_kwargs={}, env_kwargs={},
                                env_id="toy", invocation_id=None)
        store.add_trial(_row(cid, 0, -0.9, True))
        store.set_cell(cid, status="done")
    assert main(["report", str(tmp_path / "o")]) == 0
    assert "reference: not placed beside a reference: " in capsys.readouterr().out
    with pytest.raises(R.NoInvocationError, match="records no exo-gym bench optimisers invocation"):
        R.build_reference(tmp_path / "o")


def test_reference_build_and_list_commands(opt_dir, opt_ref, tmp_path, capsys):
    target = tmp_path / "mine.json"
    assert main(["reference", "build", str(opt_dir[0]), "--out", str(target)]) == 0
    assert f"reference: {target} (optimisers, preset quick" in capsys.readouterr().out
    assert R.load_reference(target)["runs"] == opt_ref["runs"]
    assert main(["reference", "list"]) == 0
    listing = capsys.readouterr().out.splitlines()
    assert len(listing) == 1 + len(R.shipped())
    for path, line in zip(R.shipped(), listing[1:]):
        ref = R.load_reference(path)
        assert line.split()[:3] == [ref["track"], ref["preset"], str(R.FORMAT_VERSION)] and line.endswith(path.name)


def test_a_folder_of_several_tracks_needs_the_track_named(tmp_path):
    _optimisers_store(tmp_path / "o")
    _hil_store(tmp_path / "o")
    with pytest.raises(ArgumentError, match="holds the tracks optimisers, hil; name the one to use"):
        R.build_reference(tmp_path / "o")
    assert R.build_reference(tmp_path / "o", "hil")["track"] == "hil"


# -- hil ----------------------------------------------------------------------------------------------

HIL_CONFIG = {"agents": ["cmaes"], "strategies": ["3"], "seeds": [0, 1], "agent_kwargs": {}, "env_kwargs": {},
              "env_id": "toy", "preset": "hil-quick", "measurement": "metabolic", "evaluation_times": [60.0],
              "minutes": 3.0, "measurement_options": {}, "reference_budget": 4}


def _hil_store(path) -> dict:
    """cmaes@60s on strategy 3, seeds 0 and 1, four 60 s trials each (so 4 min > the 3 min budget), and a
    reference cell; returns {seed: [(reward, feasible, true_reduction)]}."""
    data = {0: [(-0.9, True, 0.05), (-1.7, False, -0.2), (-0.7, True, 0.2), (-0.8, True, 0.25)],
            1: [(-1.6, False, -0.1), (-0.95, True, 0.08), (-0.96, True, 0.3), (-0.5, True, 0.4)]}
    env = {"measurement": "metabolic", "evaluation_time": 60.0}
    with Store(path) as store:
        for seed, trials in data.items():
            cid = store.ensure_cell(agent="cmaes@60s", strategy="3", seed=seed, budget=4, agent_kwargs={},
                                    env_kwargs=env, env_id="toy", invocation_id=None, track="hil")
            for i, (r, f, true) in enumerate(trials):
                store.add_trial({**_row(cid, i, r, f), "info": {"experiment_time": 60.0, "true_reduction": true}})
            store.set_cell(cid, status="done")
        cid = store.ensure_cell(agent="cmaes@reference", strategy="3", seed=0, budget=1, agent_kwargs={},
                                env_kwargs={**env, "measurement_options": {"breath_noise": 0.0}}, env_id="toy",
                                invocation_id=None, track="hil")
        store.add_trial({**_row(cid, 0, -0.45, True), "info": {"experiment_time": 60.0, "true_reduction": 0.55}})
        store.set_cell(cid, status="done")
        _invocation(store, HIL_CONFIG, "hil-quick", "exo-gym bench hil --quick")
    return data


def test_a_hil_reference_keeps_the_recommendation_at_each_minute(tmp_path):
    data = _hil_store(tmp_path / "h")
    ref = R.build_reference(tmp_path / "h")
    assert ref["track"] == "hil" and ref["preset"] == "quick" and ref["minutes"] == [1.0, 2.0, 3.0]
    assert ref["optimum"] == {"3": 0.55}  # the reference cell's trial
    runs = {r["seed"]: r for r in ref["runs"]}
    assert set(runs) == {0, 1}  # the reference cell is the optimum, not a run
    # seed 0: minute 1 recommends trial 0 (true 0.05), minute 2 still trial 0 (trial 1 fell), minute 3 trial 2
    assert runs[0]["true"] == [0.05, 0.05, 0.2] and runs[0]["measured"] == pytest.approx([0.1, 0.1, 0.3])
    # seed 1: nothing feasible after minute 1 (0 %), then trial 1, then trial 1 again (-0.96 < -0.95 measured)
    assert runs[1]["true"] == [0.0, 0.08, 0.08] and runs[1]["minutes_run"] == 4.0
    assert runs[1]["feasible_share"] == 0.75 and data[1][3][2] not in runs[1]["true"]  # minute 4 is past the budget


def test_a_hil_run_is_placed_in_its_own_units(tmp_path):
    _hil_store(tmp_path / "h")
    ref = R.build_reference(tmp_path / "h")
    md = "\n".join(R.placement_section(tmp_path / "h", ref))
    ci = bootstrap_ci({("3", 0): 0.2, ("3", 1): 0.08})
    assert f"| 3 | cmaes@60s | reference | 0, 1 | {100 * ci.estimate:.1f} [{100 * ci.low:.1f}, {100 * ci.high:.1f}] |" in md
    assert "after 3 min of experiment" in md
    assert "| 3 | cmaes@60s | cmaes@60s | 2 seeds | 0.0 [0.0, 0.0] | 0/0/2 | n/a |" in md  # the same runs: a tie


# -- transfer -----------------------------------------------------------------------------------------


def _transfer_store(path, matrix: bool = False) -> dict:
    """Oracles on every toy-test task, the held-out walks of ``oneset-mean`` (one infeasible) and one
    adaptation run, seeds 0 and 1 (``matrix``: and each task's optimum walked on every task, the one from
    ``tasks[0]`` falling on the last task); returns the optimum per (seed, task)."""
    config = {"track": "transfer", "suite": "toy-test", "strategies": ["3"], "seeds": [0, 1], "budget": 4,
              "adapt_budget": 3, "context_agents": [], "criteria": ["mean"], "cvar_alpha": 0.5, "adapt_from": None,
              "adapt_agents": ["cmaes"], "agent_kwargs": {}, "env_kwargs": {}, "env_id": "toy", "preset": "quick"}
    tasks = [t.name for t in suite("toy-test")]
    held = [t.name for t in suite("toy-test", "held-out")]
    optimum = {}
    with Store(path) as store:
        def unit(key, kind, method, seed, task, rows):
            uid = store.ensure_unit(track="transfer", key=key, phase=1, kind=kind, method=method, strategy="3",
                                    seed=seed, task=task, spec={"agent": "cmaes"}, invocation_id=None)
            for i, (t, red, ok) in enumerate(rows):
                store.add_trial({**_row(uid, i, red - 1.0, ok), "task": t, "reduction": red if ok else None})
            store.finish_unit(uid, "done", {}, None, 1.0)

        for seed in (0, 1):
            for k, t in enumerate(tasks):
                reds = [0.1 * k + 0.01 * seed, 0.05, 0.2 + 0.1 * k]
                optimum[(seed, t)] = max(reds)
                unit(f"optimum|{seed}|{t}", "optimum", "cmaes", seed, t, [(t, r, True) for r in reds])
            unit(f"oneset|{seed}", "oneset", "oneset-mean", seed, None, [(None, 0.1, True)] * 4)
            walks = [(t, 0.15 + 0.01 * i, not (seed == 1 and t == held[0])) for i, t in enumerate(tasks)]
            unit(f"heldout|{seed}", "eval", "oneset-mean", seed, None, walks)
            unit(f"adapt|{seed}", "adapt", "cold", seed, held[0], [(held[0], optimum[(seed, held[0])], True)] * 3)
            for k, a in enumerate(tasks if matrix else []):
                unit(f"matrix|{seed}|{a}", "eval", "matrix", seed, a,
                     [(b, 0.01 * (k + 1) + 0.001 * j + 0.0001 * seed, not (k == 0 and b == tasks[-1]))
                      for j, b in enumerate(tasks)])
        _invocation(store, config, "transfer:quick", "exo-gym bench transfer --quick")
    return optimum


def test_a_transfer_reference_keeps_held_out_walks_regrets_and_oracles(tmp_path):
    optimum = _transfer_store(tmp_path / "t")
    ref = R.build_reference(tmp_path / "t")
    held = [t.name for t in suite("toy-test", "held-out")]
    assert ref["track"] == "transfer" and ref["preset"] == "quick" and ref["held_out"] == held
    assert len(ref["oracles"]) == 2 * len(suite("toy-test"))
    for o in ref["oracles"]:
        assert o["optimum"] == optimum[(o["seed"], o["task"])] and o["held_out"] == (o["task"] in held)
    assert {(z["seed"], z["task"]) for z in ref["zero_shot"]} == {(s, t) for s in (0, 1) for t in held}
    for z in ref["zero_shot"]:
        infeasible = z["seed"] == 1 and z["task"] == held[0]
        assert z["feasible"] is not infeasible
        assert z["reduction"] == (0.0 if infeasible else pytest.approx(z["reduction"]))  # off when infeasible
        assert z["regret"] == pytest.approx(100 * (optimum[(z["seed"], z["task"])] - z["reduction"]))
    assert ref["learning"] == [{"method": "oneset-mean", "strategy": "3", "seed": s, "trials": 4} for s in (0, 1)]
    assert [a["trials_to_target"] for a in ref["adapt"]] == [1, 1] and ref["adapt_target"] == 0.9


def test_a_transfer_reference_keeps_the_nearest_training_tasks_optimum_as_the_report_has_it(tmp_path):
    """``nearest``: the matrix walk of the nearest training task's optimum on each held-out task, as the transfer
    report reads it from the same store (``TransferResults.walks("nearest")``)."""
    from agents.benchmark.transfer_report import load_transfer

    optimum = _transfer_store(tmp_path / "t", matrix=True)
    ref = R.build_reference(tmp_path / "t")
    near = {(z["task"], z["seed"]): (z["reduction"], z["feasible"]) for z in ref["zero_shot"] if z["method"] == "nearest"}
    expected = load_transfer(tmp_path / "t").walks("nearest", "3")
    assert near and near == expected
    assert {z["method"] for z in ref["zero_shot"]} == {"oneset-mean", "nearest"}
    for z in ref["zero_shot"]:
        assert z["regret"] == pytest.approx(100 * (optimum[(z["seed"], z["task"])] - z["reduction"]))


def test_the_docs_transfer_findings_are_the_reports_statistics(tmp_path):
    """What the README may quote from a transfer reference (``numbers_source.transfer_numbers``) is what the
    transfer report of the store it came from says: the same best method, intervals and verdict."""
    from agents.benchmark.transfer_report import load_transfer, transfer_statistics
    from agents.benchmark.transfer_stats import ORACLE
    from tests.test_docs import numbers_source

    _transfer_store(tmp_path / "t", matrix=True)
    got = numbers_source().transfer_numbers(R.build_reference(tmp_path / "t"), "x")
    (st,) = transfer_statistics(load_transfer(tmp_path / "t"))
    one = st.headlines["oneset-mean"].regret
    assert (got["x_oneset"], got["x_oneset_low"], got["x_oneset_high"]) == (
        f"{one.estimate:.1f}", f"{one.low:.1f}", f"{one.high:.1f}")
    assert got["x_oracle"] == f"{100 * st.headlines[ORACLE].reduction.estimate:.1f}"
    assert got["x_best"] == "nearest" and got["x_best_verdict"] == st.comparison("nearest").verdict
    assert got["x_pairs"] == str(one.n) and got["x_seeds"] == "2"


def test_a_transfer_run_is_placed_over_tasks_and_seeds(tmp_path):
    _transfer_store(tmp_path / "t")
    ref = R.build_reference(tmp_path / "t")
    md = "\n".join(R.placement_section(tmp_path / "t", ref))
    regrets = {(z["task"], z["seed"]): z["regret"] / 100 for z in ref["zero_shot"]}
    ci = bootstrap_ci(regrets)
    share = bootstrap_ci([z["feasible"] for z in ref["zero_shot"]], "share")
    assert share.estimate == 0.75  # one of the four held-out walks fell
    n = len(suite("toy-test", "held-out"))
    assert (f"| 3 | oneset-mean | reference | 2 x {n} | {100 * ci.estimate:.1f} [{100 * ci.low:.1f}, "
            f"{100 * ci.high:.1f}] | 75.0 [{100 * share.low:.1f}, {100 * share.high:.1f}] |") in md
    assert f"| 3 | oneset-mean | oneset-mean | {2 * n} (2 seeds x {n} tasks) | 0.0 [0.0, 0.0] |" in md


def test_reference_tables_show_the_reference_rows_alone(opt_ref):
    ref = opt_ref
    md = "\n".join(R.reference_tables(ref))
    assert "this run" not in md and "Paired" not in md
    assert md.count("| reference |") == len({(r["agent"], r["strategy"]) for r in ref["runs"]})


# -- the shipped files ---------------------------------------------------------------------------------


def test_every_shipped_reference_loads_and_says_how_it_was_made():
    files = R.shipped()
    assert {R.load_reference(p)["track"] for p in files} == set(R.TRACKS)
    for path in files:
        ref = R.load_reference(path)
        assert path.name == R.reference_name(ref)
        assert ref["commands"] and ref["commands"][0].startswith(f"exo-gym bench {ref['track']} ")
        assert f"--{ref['preset']}" in ref["commands"][0] or f"--preset {ref['preset']}" in ref["commands"][0]
        assert "+dirty" not in ref["git_commit"] and len(ref["git_commit"]) == 40
        assert ref["machine"] is not None and ref["wall_time"] > 0
        assert path.stat().st_size < 200_000  # compact: summaries, not trials


def test_the_docs_optimiser_findings_are_recomputed_from_the_runs(opt_dir, opt_ref):
    """What the README may quote from an optimiser reference (``numbers_source.optimiser_numbers``): the best
    (strategy, agent) by mean final reduction with its bootstrap interval, and the two best agents' paired
    comparison over (strategy, seed), brute-forced from the constructed trials."""
    from tests.test_docs import numbers_source

    data = opt_dir[1]
    final = {k: _best_so_far(*v)[-1] for k, v in data.items()}
    got = numbers_source().optimiser_numbers(opt_ref, "x")
    cells = {(s, a): [final[(a, s, seed)] for seed in OPT_CONFIG["seeds"]]
             for a in OPT_CONFIG["agents"] for s in OPT_CONFIG["strategies"]}
    strategy, agent = max(cells, key=lambda c: np.mean(cells[c]))
    ci = bootstrap_ci(cells[(strategy, agent)])
    assert (got["x_best_strategy"], got["x_best_agent"]) == (strategy, agent)
    assert (got["x_best"], got["x_best_low"], got["x_best_high"]) == tuple(
        f"{100 * v:.1f}" for v in (ci.estimate, ci.low, ci.high))
    mean = {a: np.mean([v for (b, _, _), v in final.items() if b == a]) for a in OPT_CONFIG["agents"]}
    top, second = sorted(mean, key=mean.get, reverse=True)
    pairs = [(s, seed) for s in OPT_CONFIG["strategies"] for seed in OPT_CONFIG["seeds"]]
    assert (got["x_top"], got["x_second"]) == (top, second)

    def check(name, a, b):
        paired = paired_comparison(a, b)
        diff = paired.difference
        assert [got[f"x_{name}{s}"] for s in ("", "_low", "_high")] == [
            f"{100 * v:+.1f}" for v in (diff.estimate, diff.low, diff.high)]
        assert got[f"x_{name}_p"] == f"{paired.p_value:.2g}"
        assert got[f"x_{name}_wins"] == str(sum(a[k] > b[k] for k in a))
        assert got[f"x_{name}_pairs"] == str(len(a))
        shown = paired.p_value < 0.05 and (diff.low > 0 or diff.high < 0)
        verdict = ("better" if diff.low > 0 else "worse") if shown else "indistinguishable"
        assert got[f"x_{name}_verdict"] == verdict
        assert got[f"x_{name}_relation"] == {"better": "better than", "worse": "worse than",
                                             "indistinguishable": "indistinguishable from"}[verdict]

    check("top_vs_second", {p: final[(top, *p)] for p in pairs}, {p: final[(second, *p)] for p in pairs})
    # on the best strategy, its best agent against the next agent there, over the seeds
    nxt = max((a for a in OPT_CONFIG["agents"] if a != agent), key=lambda a: np.mean(cells[(strategy, a)]))
    assert got["x_best_next"] == nxt
    seeds = OPT_CONFIG["seeds"]
    check("best_vs_next", {(strategy, s): final[(agent, strategy, s)] for s in seeds},
          {(strategy, s): final[(nxt, strategy, s)] for s in seeds})
    assert (got["x_runs"], got["x_seeds"], got["x_strategies"], got["x_agents"], got["x_budget"]) == (
        str(len(data)), "3", "2", "2", str(BUDGET))


@pytest.mark.parametrize("timed", [True, False])
def test_a_killed_invocation_counts_up_to_its_last_trial_or_is_said_untimed(tmp_path, timed):
    """Wall time: a finished invocation's span, plus a killed one's up to its last stored trial; a killed one
    whose trials record no wall clock (an older store) is counted as untimed and the source line says so."""
    path = tmp_path / "run"
    _optimisers_store(path)
    with Store(path) as store:
        (done,) = store.invocations()
        t0 = done["finished"] + 100.0
        killed = store.start_invocation(command="exo-gym bench optimisers --quick", preset="quick", config=OPT_CONFIG,
                                        versions={"exo_gym": "0.0.test"}, env_spec={"id": "toy"},
                                        git_commit="0123abc", host=socket.gethostname(), python="3")
        with store.transaction() as conn:
            conn.execute("UPDATE invocations SET started = ? WHERE invocation_id = ?", (t0, killed))
        cid = store.ensure_cell(agent="random", strategy="3", seed=9, budget=2, agent_kwargs={}, env_kwargs={},
                                env_id="toy", invocation_id=killed)
        for i in range(2):
            store.add_trial(_row(cid, i, -0.9, True, agent="random", strategy="3", seed=9,
                                 wall_clock=t0 + 30.0 * (i + 1) if timed else None))
        store.set_cell(cid, status="done")
    with mock.patch("socket.gethostname", return_value="another-host"), pytest.warns(R.ReferenceMachineWarning):
        ref = R.build_reference(path)  # (another host: no fingerprint, no torch import)
    span = done["finished"] - done["started"]
    assert ref["wall_time"] == pytest.approx(span + (60.0 if timed else 0.0))
    assert ref["untimed_invocations"] == (0 if timed else 1)
    line = R.source_line(ref, "x.json")
    assert ("1 invocation killed before it finished, whose time is not recorded" in line) is not timed
