"""The transfer benchmark's bookkeeping on the toy env: split, task-set env, matrix, regret, resume, seeds."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

import agents
from agents.benchmark.driver import run_track
from agents.benchmark.store import Store
from agents.benchmark.transfer import TransferConfig
from agents.benchmark.transfer_report import load_transfer, write_transfer_report
from agents.benchmark.transfer_tasks import TaskSetEnv, aggregate
from exo_gym.errors import ArgumentError
from exo_gym.tasks import register_suite, suite
from tests.toy_env import TOY_HELD_OUT as HELD
from tests.toy_env import TOY_TRAIN as TRAIN
from tests.toy_env import ToyEnv, toy_task

TOY = "tests.toy_env:exo_gym_test/Toy-v0"
TRAIN_NAMES = [t.name for t in TRAIN]


def _config(**kw) -> TransferConfig:
    base = {"suite": "toy-test", "strategies": ("3",), "seeds": (0,), "budget": 12, "adapt_budget": 6,
            "context_agents": ("ppo",), "env_id": TOY}
    return TransferConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def quick_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("transfer") / "run"
    summary = run_track(_config(), out, workers=1, progress=False)
    assert summary.status == "done", summary.failed
    return out


# -- tasks ----------------------------------------------------------------------------------------------


def test_suite_split_is_disjoint_and_named():
    for name in ("today", "today-slopes", "slopes-quick", "slopes", "all", "toy-test"):
        train, held = suite(name, "train"), suite(name, "held-out")
        names = [t.name for t in train + held]
        assert train and held and len(set(names)) == len(names)
    assert [t.slope for t in suite("today-slopes", "held-out")] == [0.09, 0.1]
    assert [t.name for t in suite("today", "train")] == ["slope0.080", "slope0.095", "slope0.105", "slope0.095-leg0.85"]


def test_the_transfer_suites_are_suites_of_exo_gym_tasks():
    from exo_gym import tasks

    quick = suite("slopes-quick", "train") + suite("slopes-quick", "held-out")
    assert all(tasks.get_task(t.name) is t and t.kind == "slopes" for t in quick)
    slopes = [t.slope for t in quick]
    assert min(slopes) < 0 < max(slopes)  # uphill and downhill
    scaled = tasks.get_task("slope0.095-leg1.15")
    assert scaled.kind == "scaled" and scaled.meta["leg_scale"] == 1.15 and scaled.slope == 0.095


def test_suite_bad_input():
    with pytest.raises(ValueError, match="unknown suite 'nope'"):
        suite("nope", "train")
    with pytest.raises(ValueError, match="split must be None, 'train' or 'held-out'"):
        suite("today", "test")
    with pytest.raises(ValueError, match="duplicate task names"):
        register_suite("dup", [toy_task(1.0, "a"), toy_task(1.0, "a")])
    with pytest.raises(ValueError, match="built-in suite"):
        register_suite("today", [toy_task(1.0, "a"), toy_task(2.0, "b")])


def test_aggregate():
    r = [-0.5, -1.0, -0.9]
    assert aggregate(r, "mean") == pytest.approx(-0.8)
    assert aggregate(r, "worst") == -1.0
    # CVaR at alpha: the mean over the worst alpha * 3 tasks, a fractional task weighted by its fraction
    assert aggregate(r, "cvar", 0.5) == pytest.approx((-1.0 + 0.5 * -0.9) / 1.5)
    assert aggregate(r, "cvar", 2 / 3) == pytest.approx((-1.0 - 0.9) / 2)
    assert aggregate(r, "cvar", 1.0) == pytest.approx(aggregate(r, "mean"))
    assert aggregate(r, "cvar", 1e-9) == pytest.approx(aggregate(r, "worst"))
    rng = np.random.default_rng(0)  # between the worst case and the mean, decreasing as the tail narrows
    for _ in range(50):
        x = rng.normal(size=int(rng.integers(1, 9)))
        values = [aggregate(x, "cvar", a) for a in (1.0, 0.7, 0.4, 0.1)]
        assert x.min() - 1e-12 <= min(values) and max(values) <= x.mean() + 1e-12
        assert np.all(np.diff(values) <= 1e-12)
    with pytest.raises(ValueError, match="criterion"):
        aggregate([1.0], "median")
    with pytest.raises(ValueError, match="alpha"):
        aggregate([1.0], "cvar", 0.0)
    with pytest.raises(ValueError, match="alpha"):
        aggregate([1.0], "cvar", 1.5)
    with pytest.raises(ValueError, match="at least one"):
        aggregate([], "mean")


def test_taskset_all_walks_every_task():
    env = TaskSetEnv(TRAIN_NAMES, "all", "worst", env_id=TOY)
    env.reset(seed=0)
    a = np.full(4, 0.2, dtype=np.float32)
    _, reward, term, _, info = env.step(a)
    singles = [ToyEnv(task=v).evaluate_params(1.0 + 0.25 * a.astype(float))[0] for v in (-0.5, 0.0, 0.5)]
    assert term and info["walks"] == 3 and reward == pytest.approx(min(singles))
    assert [p["reward"] for p in info["per_task"].values()] == pytest.approx(singles)
    bad = np.array([0.9, 0, 0, 0], np.float32)  # a[0] > 0.7: the toy's infeasible region
    env.reset()
    _, _, _, _, info = env.step(bad)
    assert not info["feasible"] and "unstable" in info["reason"] and info["reduction"] == 0.0


def test_taskset_sample_observes_the_task():
    env = TaskSetEnv(TRAIN_NAMES, "sample", env_id=TOY)
    seen = set()
    for k in range(30):
        obs, info = env.reset(seed=k)
        task = next(t for t in TRAIN if t.name == info["task_name"])
        assert obs[1] == pytest.approx(-0.2 + task.meta["toy"])
        seen.add(task.name)
    assert seen == {t.name for t in TRAIN}
    with pytest.raises(ValueError, match="mode"):
        TaskSetEnv(TRAIN_NAMES, "some", env_id=TOY)


# -- the benchmark's numbers -------------------------------------------------------------------------------


@pytest.mark.slow
def test_matrix_diagonal_is_the_optimum_own_trial(quick_dir):
    store = Store(quick_dir, create=False)
    units = {j["key"]: j for j in store.units(track="transfer")}
    for t in TRAIN + HELD:
        opt = units[f"optimum|s3|seed0|{t.name}"]
        rows = store.trials(opt["unit_id"])
        best = max((r for r in rows if r["feasible"]), key=lambda r: r["reward"])
        assert np.allclose(opt["result"]["recommendation"], best["action"], atol=1e-6)
        walks = {r["task"]: r for r in store.trials(units[f"matrix|s3|seed0|{t.name}"]["unit_id"])}
        assert set(walks) == {u.name for u in TRAIN + HELD}  # every pair
        assert walks[t.name]["reward"] == best["reward"] and walks[t.name]["reduction"] == best["reduction"]
    store.close()
    res = load_transfer(quick_dir)
    for t in TRAIN + HELD:
        assert res.optimum_self[("3", 0, t.name)] == res.optimum[("3", 0, t.name)]


@pytest.mark.slow
def test_regret_and_trials(quick_dir):
    res = load_transfer(quick_dir)
    for method in ("oneset-mean", "oneset-worst", "oneset-cvar", "ppo"):
        walks = res.methods[(method, "3", 0)]["walks"]
        expected = [100 * (res.optimum[("3", 0, t.name)] - (walks[t.name][0] if walks[t.name][1] else 0.0))
                    for t in HELD]
        r = res.regret(method, "3")
        assert r["mean"] == pytest.approx(np.mean(expected)) and r["worst"] == pytest.approx(max(expected))
        assert r["n"] == len(HELD) and 0.0 <= r["feasible"] <= 1.0
    assert res.methods[("oneset-mean", "3", 0)]["trials"] == 12 * len(TRAIN)  # each candidate walks every task
    assert res.methods[("ppo", "3", 0)]["trials"] == 12 * len(TRAIN)
    # adaptation: every held-out task by CMA-ES and BO, from a cold start and from each method's prediction
    starts = {"cold", "oneset-mean", "oneset-worst", "oneset-cvar", "ppo"}
    assert set(res.adapt) == {(a, m, "3", 0, t.name) for a in ("cmaes", "bo-optuna") for m in starts for t in HELD}
    for curve in res.adapt.values():
        assert len(curve) == 6 and np.all(np.diff(curve) >= 0)
    for agent in ("cmaes", "bo-optuna"):
        hits, missed = res.adapt_hits("cold", "3", agent)
        assert set(hits) == {(t.name, 0) for t in HELD} and all(1 <= h <= 6 for h in hits.values())
        assert missed == sum(h == 6 and res.adapt[(agent, "cold", "3", 0, t)][-1] < 0.9 * res.optimum[("3", 0, t)]
                             for (t, _), h in hits.items())
        assert res.adapt_regrets("cold", "3", agent).shape == (len(HELD), 6)


@pytest.mark.slow
def test_bo_adaptation_starts_from_the_prediction(quick_dir):
    store = Store(quick_dir, create=False)
    units = {j["key"]: j for j in store.units(track="transfer")}
    for t in HELD:
        for m in ("oneset-mean", "ppo"):
            walk = {r["task"]: r for r in store.trials(units[f"heldout|s3|seed0|{m}"]["unit_id"])}[t.name]
            rows = store.trials(units[f"adapt|s3|seed0|{t.name}|{m}|bo-optuna"]["unit_id"])
            # the prediction is BO's first trial, walked on the same task: the zero-shot walk again
            assert np.allclose(rows[0]["action"], walk["action"], atol=1e-6)
            assert rows[0]["reward"] == pytest.approx(walk["reward"])
        cold = store.trials(units[f"adapt|s3|seed0|{t.name}|cold|bo-optuna"]["unit_id"])
        assert np.allclose(cold[0]["action"], 0.0) and cold[0]["reward"] == pytest.approx(-1.0)  # the passive gait
    store.close()


@pytest.mark.slow
def test_oneset_objectives_are_mean_worst_and_cvar_over_training_tasks(quick_dir):
    store = Store(quick_dir, create=False)
    assert _config().cvar_alpha == 0.5 and len(TRAIN) == 3  # CVaR: the worst task and half the second worst

    def cvar(x):
        x = np.sort(x)
        return (x[0] + 0.5 * x[1]) / 1.5

    for c, of in (("mean", np.mean), ("worst", np.min), ("cvar", cvar)):
        unit = next(j for j in store.units(track="transfer") if j["key"] == f"oneset|s3|seed0|{c}")
        rows = store.trials(unit["unit_id"])
        assert len(rows) == 12
        for r in rows:
            per = r["info"]["per_task"]
            assert set(per) == {t.name for t in TRAIN}
            assert r["reward"] == pytest.approx(of([p["reward"] for p in per.values()]))
            assert r["walks"] == len(TRAIN)
    store.close()


@pytest.mark.slow
def test_report_writes_markdown_and_figures(quick_dir):
    path = write_transfer_report(quick_dir)
    text = path.read_text()
    assert "| 3 | oneset-mean |" in text and "Transfer matrix" in text
    assert (quick_dir / "transfer_matrix_s3.png").stat().st_size > 0
    assert (quick_dir / "transfer_adapt.png").stat().st_size > 0
    # the time table: every unit once, with its trials and its stored wall time
    res = load_transfer(quick_dir)
    store = Store(quick_dir, create=False)
    units = store.units(track="transfer")
    store.close()
    n_jobs, n_trials, wall = res.times[("3", "per-task optimum (cmaes)")]
    optima = [j for j in units if j["kind"] == "optimum"]
    assert (n_jobs, n_trials) == (len(TRAIN + HELD), 12 * len(TRAIN + HELD))
    assert wall == pytest.approx(sum(j["wall_time"] for j in optima)) and wall > 0
    assert sum(v[0] for v in res.times.values()) == len(units)
    assert "| 3 | adaptation (bo-optuna) |" in text


@pytest.mark.slow
def test_resume_replays_a_killed_job(quick_dir, tmp_path):
    import shutil

    out = tmp_path / "resume"
    shutil.copytree(quick_dir, out)
    before = load_transfer(out)
    db = out / "results.sqlite"
    con = sqlite3.connect(db)
    (unit_id,) = con.execute("SELECT unit_id FROM units WHERE key = 'oneset|s3|seed0|mean'").fetchone()
    rows_before = con.execute("SELECT idx, action, reward FROM trials WHERE unit_id = ? ORDER BY idx",
                              (unit_id,)).fetchall()
    # a kill after 5 trials: the rest of that unit and everything of phase 2 that depends on it is gone
    con.execute("DELETE FROM trials WHERE unit_id = ? AND idx >= 5", (unit_id,))
    con.execute("UPDATE units SET status = 'pending', result = NULL WHERE unit_id = ?", (unit_id,))
    con.commit()
    con.close()
    summary = run_track(_config(), out, workers=1, progress=False)
    assert summary.status == "done" and summary.n_done - summary.n_already_done == 1  # only the killed unit ran
    con = sqlite3.connect(db)
    rows_after = con.execute("SELECT idx, action, reward FROM trials WHERE unit_id = ? ORDER BY idx",
                             (unit_id,)).fetchall()
    con.close()
    assert rows_after == rows_before
    after = load_transfer(out)
    assert after.regret("oneset-mean", "3") == before.regret("oneset-mean", "3")


@pytest.mark.slow
def test_store_refuses_other_settings(quick_dir, tmp_path):
    import shutil

    out = tmp_path / "other"
    shutil.copytree(quick_dir, out)
    with pytest.raises(ValueError, match="other settings"):
        run_track(_config(budget=13), out, workers=1, progress=False)


@pytest.mark.slow
def test_an_interrupt_marks_the_run_interrupted_and_leaves_its_jobs_to_resume(tmp_path):
    from agents.benchmark.store import Store

    config = _config(context_agents=(), criteria=("mean",), env_kwargs={"interrupt_at": 3})  # Ctrl-C at trial 4
    with pytest.raises(KeyboardInterrupt):
        run_track(config, tmp_path, workers=1, progress=False)
    with Store(tmp_path, create=False, read_only=True) as s:
        assert [r["status"] for r in s.invocations()] == ["interrupted"]
    store = Store(tmp_path, create=False, read_only=True)
    units = store.units(track="transfer")
    assert units and all(j["status"] == "pending" for j in units)  # none marked failed or done
    assert all(len(store.trials(j["unit_id"])) <= 3 for j in units)
    store.close()


def test_transfer_takes_the_folders_bench_lock_and_marks_dead_invocations(tmp_path):
    """One bench invocation of any track per folder: a held lock stops the transfer before it touches the store, and a
    'running' invocation left by a killed process is marked interrupted by the next invocation."""
    from agents.benchmark.lock import BenchLockedError, bench_lock
    from agents.benchmark.store import DB_NAME, Store

    config = _config(context_agents=(), criteria=("mean",), budget=4, adapt_budget=2)  # any run does
    with bench_lock(tmp_path), pytest.raises(BenchLockedError, match=f"another exo-gym bench is using {tmp_path}"):
        run_track(config, tmp_path, workers=1, progress=False)
    assert not (tmp_path / DB_NAME).exists()
    with Store(tmp_path) as s:  # a dead invocation: started, never finished
        s.start_invocation(command="killed", preset=None, config={}, versions={}, env_spec={}, git_commit=None,
                    host="elsewhere", python="3")
    summary = run_track(config, tmp_path, workers=1, progress=False)
    assert summary.status == "done", summary.failed
    with Store(tmp_path, create=False, read_only=True) as s:
        assert [r["status"] for r in s.invocations()] == ["interrupted", "done"]


def test_config_bad_input():
    with pytest.raises(ValueError, match="budget"):
        _config(budget=1)
    with pytest.raises(ValueError, match="criteria"):
        _config(criteria=("median",))
    with pytest.raises(ValueError, match="alpha"):
        _config(cvar_alpha=0.0)
    with pytest.raises(ValueError, match="adapt_agents"):
        _config(adapt_agents=("ppo",))
    with pytest.raises(ValueError, match="unknown suite"):
        _config(suite="nope")


def test_cli_flags_build_the_config():
    from agents.cli import build_parser
    from agents.cli.bench import config_from_args

    args = build_parser().parse_args(["bench", "transfer", "--suite", "today", "--strategies", "3,5,6",
                                      "--agents", "ppo,cbo", "--budget", "30", "--seeds", "2", "--out", "x"])
    c = config_from_args(args)
    assert (c.suite, c.strategies, c.context_agents, c.budget, c.seeds) == ("today", ("3", "5", "6"), ("ppo", "cbo"),
                                                                            30, (0, 1))
    quick = config_from_args(build_parser().parse_args(["bench", "transfer", "--quick", "--out", "x"]))
    assert quick.preset == "quick" and quick.suite == "slopes-quick" and quick.cvar_alpha == 0.5
    alpha = config_from_args(build_parser().parse_args(["bench", "transfer", "--quick", "--cvar-alpha",
                                                        "0.25", "--out", "x"]))
    assert alpha.cvar_alpha == 0.25 and alpha.preset == "quick (modified)"
    with pytest.raises(SystemExit):
        build_parser().parse_args(["bench", "transfer", "--cvar-alpha", "1.5", "--out", "x"])
    with pytest.raises(SystemExit):  # a transfer track's agents are contextual
        build_parser().parse_args(["bench", "transfer", "--agents", "cmaes", "--out", "x"])


def test_cli_passes_the_scheduler_to_the_transfer_track(monkeypatch, tmp_path, capsys):
    from agents.benchmark import driver
    from agents.benchmark.track import Summary
    from agents.cli import main

    seen = {}

    def fake_run(config, out, **kw):
        seen.update(kw, config=config)
        kw["on_ready"]()  # the back-end is up: the command line says what runs where
        return Summary(out=tmp_path, invocation_id=1, track="transfer", n_units=0, n_done=0, n_already_done=0,
                       n_new_trials=0, n_replayed=0, n_retried=0, wall_time=0.0, status="done")

    monkeypatch.setattr(driver, "run_track", fake_run)
    assert main(["bench", "transfer", "--quick", "--scheduler", "tcp://127.0.0.1:1", "--out",
                 str(tmp_path)]) == 0
    assert seen["scheduler"] == "tcp://127.0.0.1:1" and seen["config"].preset == "quick"
    assert "Dask scheduler tcp://127.0.0.1:1" in capsys.readouterr().out


def test_a_suite_without_held_out_tasks_is_refused():
    with pytest.raises(ArgumentError, match="no held-out tasks"):
        _config(suite="paper")


def test_a_non_contextual_agent_is_not_run_as_contextual(tmp_path):
    with pytest.raises(ArgumentError, match="cmaes not contextual"):
        run_track(_config(context_agents=("cmaes",)), tmp_path, workers=1, progress=False)
    assert not (tmp_path / "results.sqlite").exists()


@pytest.mark.slow
def test_report_cli_on_a_transfer_folder(quick_dir, capsys):
    from agents.cli import main

    assert main(["report", str(quick_dir)]) == 0
    assert (quick_dir / "transfer.md").exists()
    printed = capsys.readouterr().out
    assert "zero-shot regret" in printed and "strategy 3: per-task optimum" in printed and "oneset-mean" in printed


# -- contextual agents ---------------------------------------------------------------------------------


def test_recommend_obs_is_backwards_compatible():
    env = ToyEnv()
    agent = agents.make("random", seed=0)
    res = agents.run(agent, env, budget=5, seed=0)
    assert np.array_equal(agent.recommend(np.zeros(3)), res.recommendation)  # one set serves every task
    with pytest.raises(ValueError, match="finite"):
        agent.recommend(np.array([np.nan, 0, 0]))


@pytest.mark.slow
def test_contextual_bo_maps_the_task_to_its_optimum():
    pytest.importorskip("botorch")
    env = TaskSetEnv(["lo", "hi"], "sample", env_id=TOY, env_kwargs={"dim": 1})
    agent = agents.make("cbo", seed=0, n_initial_points=6)
    agents.run(agent, env, budget=24, seed=0)
    lo, hi = (agent.recommend(env.obs_of(i))[0] for i in range(2))
    # the toy's optimum is a = 0.3 + 0.2 task: 0.14 on "lo", 0.46 on "hi"
    assert hi - lo > 0.15
    assert abs(lo - 0.14) < 0.15 and abs(hi - 0.46) < 0.15


def test_ccmaes_trains_on_the_training_tasks_observations_and_is_walked_on_the_held_out(tmp_path):
    out = tmp_path / "ccmaes"
    summary = run_track(_config(context_agents=("ccmaes",), agent_kwargs={"ccmaes": {"popsize": 4}}, budget=8,
                                criteria=("mean",), adapt_from=()), out, workers=1, progress=False)
    assert summary.status == "done", summary.failed
    units = {j["key"]: j for j in Store(out, create=False, read_only=True).units(track="transfer")}
    context = units["context|s3|seed0|ccmaes"]
    assert context["status"] == "done" and context["spec"]["agent_kwargs"] == {"popsize": 4}
    train_obs = [TaskSetEnv([t], "sample", env_id=TOY).obs_of(0).tolist() for t in TRAIN_NAMES]
    assert context["result"]["provenance"]["options"]["contexts"] == train_obs  # given, not scouted
    assert set(context["result"]["recommend_for"]) == set(TRAIN_NAMES + [t.name for t in HELD])
    assert units["heldout|s3|seed0|ccmaes"]["status"] == "done"
    assert load_transfer(out).regret("ccmaes", "3") is not None


def test_the_track_gives_ccmaes_its_contexts():
    with pytest.raises(ArgumentError, match=r"agent_kwargs\['ccmaes'\]\['contexts'\] is set by the track"):
        run_track(_config(context_agents=("ccmaes",), agent_kwargs={"ccmaes": {"contexts": [[0.0, 0.0, 0.0]]}}),
                  "/nonexistent/never-made", workers=1, progress=False)


# -- the full preset, its plan and its estimate ---------------------------------------------------------------


def test_the_full_preset_covers_every_kind_with_three_seeds_and_every_method():
    from agents.benchmark.transfer import FULL_CBO, TRANSFER_PRESETS, phase1_units
    from exo_gym.tasks import KINDS

    full = TRANSFER_PRESETS["full"]
    for split in (full.train, full.held_out):
        assert {t.kind for t in split} >= set(KINDS) - {"paper"}  # slopes, speeds, subjects, impaired
    assert len(full.seeds) >= 3
    assert set(full.context_agents) == {"ppo", "sac", "cbo", "ccmaes"}
    assert full.criteria == ("mean", "worst", "cvar")
    assert full.agent_kwargs["cbo"] == FULL_CBO
    units = phase1_units(full)
    optima = [u for u in units if u.kind == "optimum"]
    assert len(optima) == len(full.strategies) * len(full.seeds) * len(full.train + full.held_out)
    assert {u.spec["budget"] for u in optima} == {full.oracle_budget} and full.oracle_budget > full.budget
    oneset = [u for u in units if u.kind == "oneset"]
    assert {u.spec["budget"] for u in oneset} == {full.budget}
    context = {u.method: u for u in units if u.kind == "context" and u.seed == full.seeds[0]}
    assert set(context) == set(full.context_agents)
    assert context["cbo"].spec["agent_kwargs"] == FULL_CBO
    assert context["ccmaes"].spec["budget"] == full.budget * len(full.train)


def test_oracle_budget_defaults_to_the_budget_and_is_checked():
    from agents.benchmark.transfer import phase1_units

    plain = _config()
    assert plain.oracle_budget is None and plain.oracle_trials == plain.budget
    longer = _config(oracle_budget=30)
    by_kind = {u.kind: u.spec["budget"] for u in phase1_units(longer)}
    assert by_kind["optimum"] == 30 and by_kind["oneset"] == 12
    with pytest.raises(ArgumentError, match="oracle_budget"):
        _config(oracle_budget=1)


def test_the_estimate_schedules_each_phase_longest_first_and_adds_the_phases():
    from agents.benchmark import schedule
    from agents.benchmark.transfer import TRANSFER_PRESETS, phase1_units, phase2_units, unit_seconds, unit_trials
    from agents.benchmark.transfer_estimate import _placeholder_results, estimate_transfer

    quick = TRANSFER_PRESETS["quick"]
    p1 = phase1_units(quick)
    p2 = phase2_units(quick, _placeholder_results(quick, p1))
    for u in p2:
        if u.kind == "eval":  # a walk is its simulation only
            assert unit_seconds(u) == pytest.approx(unit_trials(u) * schedule.TRANSFER_SIM_SECONDS)
    one = estimate_transfer(quick, 1)
    cpu = [sum(unit_seconds(u) for u in p) for p in (p1, p2)]
    assert [ph.cpu for ph in one.phases] == pytest.approx(cpu)
    assert one.wall == pytest.approx(sum(cpu))  # one worker: the CPU time
    many = estimate_transfer(quick, 1000)  # a worker per unit: each phase lasts its longest unit
    assert many.wall == pytest.approx(max(map(unit_seconds, p1)) + max(map(unit_seconds, p2)))
    two = estimate_transfer(quick, 2)
    assert [ph.wall for ph in two.phases] == pytest.approx(
        [max(schedule.list_schedule(sorted(map(unit_seconds, p), reverse=True), 2)) for p in (p1, p2)])
    assert sum(cpu) / 2 - 1e-9 <= two.wall < sum(cpu)
    counts = {k: n for ph in two.phases for k, (n, _, _) in ph.kinds.items()}
    assert counts["optimum"] == 2 * 6 and counts["adapt cmaes"] == counts["adapt bo-optuna"] == 2 * 2 * 3


def test_the_full_preset_fits_two_hours_on_two_cores_by_its_estimate():
    from agents.benchmark.transfer import TRANSFER_PRESETS
    from agents.benchmark.transfer_estimate import estimate_lines, estimate_transfer

    est = estimate_transfer(TRANSFER_PRESETS["full"], 2)
    assert est.wall <= 2 * 3600
    lines = estimate_lines(TRANSFER_PRESETS["full"], 2)
    assert lines[0].startswith("transfer full: suite all") and "context cbo" in "\n".join(lines)
    assert lines[-1].startswith("estimate: CPU") and f"wall {est.wall:.0f} s" in lines[-1]


@pytest.mark.slow
def test_cbo_seconds_places_updates_and_fits_as_the_agent_does(monkeypatch):
    import gymnasium as gym

    from agents.benchmark import schedule

    pytest.importorskip("botorch")
    options = {"n_initial_points": 4, "refit_growth": 0.5, "update_every": 3}
    agent = agents.make("cbo", seed=0, **options)
    agent.setup(gym.spaces.Box(-1, 1, (1,)), gym.spaces.Box(-1, 1, (2,)))
    updates, held = 0, -1
    for n in range(20):
        a = agent.ask(1, np.array([[0.1, (-0.8, 0.8)[n % 2]]]))[0]
        updates += agent._n_fitted != held
        held = agent._n_fitted
        agent.tell([a], [-1.0 - float((a[0] - 0.3) ** 2)])
    zero = dict.fromkeys(schedule.CBO_COSTS, 0.0)
    for key, expected in (("ask0", 20 - 4), ("update0", updates), ("fit", agent.n_hyperparameter_fits)):
        monkeypatch.setattr(schedule, "CBO_COSTS", zero | {key: 1.0})
        assert schedule.cbo_seconds(20, options) == expected, key
    monkeypatch.setattr(schedule, "CBO_COSTS", zero | {"fit": 1.0, "warm": 0.5})
    assert schedule.cbo_seconds(20, options | {"fit_from_last": True}) == 1 + 0.5 * (agent.n_hyperparameter_fits - 1)
    monkeypatch.setattr(schedule, "CBO_COSTS", zero | {"ask2": 1.0, "update3": 1.0})
    m = np.arange(4, 20) / 1000  # asks with 4 .. 19 trials told; the GP updated at 4, 7, ..., 19
    assert schedule.cbo_seconds(20, options) == pytest.approx(np.sum(m**2) + np.sum(m[::3] ** 3))
