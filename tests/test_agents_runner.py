"""agents.run: history, infeasible trials, interrupts, failing agents, vector envs."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import agents
from tests.toy_env import TOY_ID

INFO_KEYS = {"cost", "passive_cost", "reduction", "feasible", "reason", "max_abs_eigenvalue", "period", "speed",
             "step_length", "max_abs_u", "saturation_share", "params"}


def make_vec(n: int, mode: str = "sync", **kwargs):
    return gym.make_vec(TOY_ID, num_envs=n, vectorization_mode=mode,
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **kwargs)


class Flaky(agents.Agent):
    """Random actions; raises ValueError("boom") in the ask call number ``fail_at`` (0-based)."""

    name = "flaky"

    def __init__(self, fail_at: int, where: str = "ask", **kw):
        super().__init__(**kw)
        self.fail_at, self.where = fail_at, where

    def _setup(self, batch_size):
        self.calls = 0
        self.gen = self._rng()

    def _ask(self, n, obs):
        if self.where == "ask" and self.calls == self.fail_at:
            raise ValueError("boom")
        self.calls += 1
        return list(self.gen.uniform(-1, 1, (n, self.dim)))

    def _tell(self, actions, rewards, infos):
        if self.where == "tell" and self.calls - 1 == self.fail_at:
            raise ValueError("boom")

    def _recommend(self):
        if self.where == "recommend":
            raise ValueError("boom")
        return np.zeros(self.dim)


def test_history_fields_and_best():
    env = gym.make(TOY_ID)
    res = agents.run(agents.make("random", batch_size=3), env, budget=10, seed=1)
    assert res.completed and res.n_trials == 10 and res.error is None and not res.interrupted
    assert [e.index for e in res.history] == list(range(10))
    assert [e.batch for e in res.history] == [0, 0, 0, 1, 1, 1, 2, 2, 2, 3]
    e = res.history[0]
    assert e.action.shape == (4,) and e.action.dtype == np.float32
    assert set(e.params) == {"k1", "k2", "k3", "k4"}
    np.testing.assert_allclose(list(e.params.values()), 1 + 0.25 * e.action.astype(float), rtol=1e-6)
    assert INFO_KEYS <= set(e.info) and e.eval_time >= 0 and e.agent_time >= 0
    assert res.best.reward == max(x.reward for x in res.history if x.feasible)
    np.testing.assert_array_equal(res.best_so_far, np.fmax.accumulate(np.where(res.feasible, res.rewards, np.nan)))
    np.testing.assert_allclose(res.recommendation, res.best.action, atol=1e-6)
    assert res.agent["agent"] == "random" and res.env_id == TOY_ID and res.seed == 1
    rows = res.to_rows()
    assert len(rows) == 10 and rows[3]["param.k2"] == res.history[3].params["k2"]


def test_the_history_holds_trials_under_one_name():
    res = agents.run(agents.make("random"), gym.make(TOY_ID), budget=3, seed=0)
    assert agents.Trial is agents.common.Trial is agents.common.runner.Trial
    assert len(res.history) == res.n_trials == 3 and all(isinstance(t, agents.Trial) for t in res.history)
    # 0.x renames cleanly: the old names of the trial record and its counters are gone, not aliased
    assert not hasattr(agents, "Evaluation") and not hasattr(agents.common.runner, "Evaluation")  # vocabulary: retired
    assert not hasattr(agents.RunCallback, "on_evaluation")  # vocabulary: retired
    assert not hasattr(agents.RunResult, "n_evaluations")  # vocabulary: retired
    assert "n_trials" in {f.name for f in dataclasses.fields(agents.RunError)}


def test_infeasible_trials_are_recorded_not_best():
    env = gym.make(TOY_ID)
    res = agents.run(agents.make("random"), env, budget=40, seed=0)
    bad = [e for e in res.history if not e.feasible]
    assert bad, "the toy's a[0] > 0.7 region should be hit in 40 uniform samples"
    assert all(e.reason == "unstable" and e.reward < -1 and np.isfinite(e.reward) for e in bad)
    assert all(e.action[0] > 0.7 for e in bad)
    assert res.best.feasible


@pytest.mark.parametrize("k", [0, 3, 7])
def test_keyboard_interrupt_returns_partial_result(k):
    env = gym.make(TOY_ID, interrupt_at=k)
    res = agents.run(agents.make("cmaes", popsize=4), env, budget=12, seed=0)
    assert res.interrupted and res.error is None and not res.completed
    assert res.n_trials == k
    assert res.recommendation is not None and res.recommendation.shape == (4,)


@pytest.mark.parametrize("where, stage, n_done", [("ask", "ask", 2), ("tell", "tell", 3), ("recommend", "recommend", 6)])
def test_agent_that_raises_is_recorded_and_warned(where, stage, n_done):
    env = gym.make(TOY_ID)
    with pytest.warns(agents.AgentRunWarning, match=f"stopped after {n_done} trials: agent {stage} raised ValueError: boom"):
        res = agents.run(Flaky(fail_at=2, where=where), env, budget=6, seed=0)
    assert res.error is not None and res.error.source == "agent" and res.error.stage == stage
    assert res.error.n_trials == n_done
    assert res.error.type == "ValueError" and res.error.message == "boom"
    assert "raise ValueError(\"boom\")" in res.error.traceback
    assert res.n_trials == n_done and not res.completed


def test_agent_error_can_be_reraised():
    with pytest.raises(ValueError, match="boom"):
        agents.run(Flaky(fail_at=1), gym.make(TOY_ID), budget=5, on_error="raise")


def test_env_error_is_recorded():
    class Bad(Flaky):
        def _ask(self, n, obs):
            return [np.full(self.dim, np.nan)]

    with pytest.warns(agents.AgentRunWarning):
        res = agents.run(Bad(fail_at=99), gym.make(TOY_ID), budget=3)
    assert res.error.source == "agent" and res.error.stage == "ask" and "non-finite" in res.error.message


def test_budget_and_argument_errors():
    env = gym.make(TOY_ID)
    with pytest.raises(ValueError, match="needs a budget"):
        agents.run(agents.make("random"), env)
    with pytest.raises(ValueError, match="budget must be"):
        agents.run(agents.make("random"), env, budget=0)
    with pytest.raises(TypeError, match="agents.Agent"):
        agents.run(object(), env, budget=3)
    res = agents.run(agents.make("random", budget=4, seed=2), env)
    assert res.n_trials == 4 and res.seed == 2


def test_same_seed_same_history_different_seed_differs():
    env = gym.make(TOY_ID, noise=0.05)
    a = agents.run(agents.make("random"), env, budget=8, seed=5)
    b = agents.run(agents.make("random"), env, budget=8, seed=5)
    c = agents.run(agents.make("random"), env, budget=8, seed=6)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    assert not np.array_equal(a.rewards, c.rewards)


def test_sync_vector_env_one_ask_per_batched_step():
    envs = make_vec(4)
    res = agents.run(agents.make("cmaes", seed=0), envs, budget=24)
    assert res.completed and res.n_trials == 24
    assert [e.batch for e in res.history] == [b for b in range(6) for _ in range(4)]
    # the population is rounded up to a multiple of num_envs (pycma's default 8 in 4-D is one)
    assert res.agent["options"]["popsize"] is None
    assert INFO_KEYS <= set(res.history[5].info) and isinstance(res.history[5].feasible, bool)
    single = agents.run(agents.make("cmaes", seed=0), gym.make(TOY_ID), budget=24)
    np.testing.assert_allclose(res.rewards, single.rewards)


@pytest.mark.slow
def test_async_vector_env_two_envs():
    envs = make_vec(2, "async")
    try:
        res = agents.run(agents.make("random", seed=3), envs, budget=6)
    finally:
        envs.close()
    assert res.completed and res.n_trials == 6
    assert all(set(e.params) == {"k1", "k2", "k3", "k4"} for e in res.history)
    single = agents.run(agents.make("random", seed=3), gym.make(TOY_ID), budget=6)
    np.testing.assert_allclose(res.rewards, single.rewards)


def test_vector_env_needs_same_step_and_budget_multiple():
    envs = gym.make_vec(TOY_ID, num_envs=2, vectorization_mode="sync")
    with pytest.raises(ValueError, match="SAME_STEP"):
        agents.run(agents.make("random"), envs, budget=4)
    with pytest.raises(ValueError, match="not a multiple"):
        agents.run(agents.make("random"), make_vec(2), budget=5)


def test_warm_start_commit_without_env_hook_warns():
    from tests.toy_env import ToyEnv

    class Plain(ToyEnv):
        commit_warm_start = None

    env = Plain()
    with pytest.warns(agents.AgentRunWarning, match="warm-start"):
        res = agents.run(agents.make("bo", algorithm2=True, n_initial_points=3, acq_optimizer="sampling"), env,
                         budget=4, seed=0)
    assert res.completed and res.warm_start_commits == ()


# -- the callback and sink protocol (agents.RunCallback, agents.TrialSink) ----------------------------------


class SlowTell(agents.Agent):
    """Random actions in batches of 3; each tell sleeps ``pause`` seconds (an agent with a known own time)."""

    name = "slow-tell"

    def __init__(self, pause: float, **kw):
        super().__init__(**kw)
        self.pause = pause

    @property
    def batch_size(self) -> int:
        return 3

    def _setup(self, batch_size):
        self.gen = self._rng()
        self.told = 0

    def _ask(self, n, obs):
        return list(self.gen.uniform(-1, 1, (n, self.dim)))

    def _tell(self, actions, rewards, infos):
        import time

        time.sleep(self.pause)
        self.told += len(actions)

    def _recommend(self):
        return np.zeros(self.dim)


def test_a_callback_that_returns_true_stops_the_run_and_the_trials_done_are_told():
    class StopAtFifth(agents.RunCallback):
        def __init__(self):
            self.seen, self.ended = [], []

        def on_trial(self, trial):
            self.seen.append(trial.index)
            return trial.index == 4  # mid-batch (batches of 3: the 5th trial is the 2nd of batch 1)

        def on_end(self, result):
            self.ended.append(result)

    cb = StopAtFifth()
    agent = SlowTell(pause=0.0)
    res = agents.run(agent, gym.make(TOY_ID), budget=12, seed=0, callback=cb)
    assert res.stopped and not res.interrupted and res.error is None and not res.completed
    assert res.n_trials == 5 and cb.seen == [0, 1, 2, 3, 4]  # the rest of batch 1 does not walk
    assert agent.told == 5 and res.recommendation is not None  # told what was done, then recommended
    assert cb.ended == [res]
    # a plain callable keeps its old meaning: called with each trial, its return value ignored
    seen = []
    res = agents.run(SlowTell(pause=0.0), gym.make(TOY_ID), budget=6, seed=0, callback=lambda trial: seen.append(trial) or True)
    assert res.completed and not res.stopped and [e.index for e in seen] == list(range(6))


def test_on_tell_sees_the_agents_time_and_can_stop():
    pause = 0.05

    class Tells(agents.RunCallback):
        def __init__(self):
            self.calls = []

        def on_tell(self, trials, seconds):
            self.calls.append(([e.index for e in trials], seconds, [e.agent_time for e in trials]))
            return len(self.calls) == 2

    cb = Tells()
    res = agents.run(SlowTell(pause=pause), gym.make(TOY_ID), budget=12, seed=0, callback=[cb])
    assert res.stopped and res.n_trials == 6
    assert [c[0] for c in cb.calls] == [[0, 1, 2], [3, 4, 5]]
    for indices, seconds, agent_times in cb.calls:
        assert pause <= seconds < pause + 0.5  # the tell's wall time, the sleep included
        # each told trial's agent time includes its equal share of the tell, also in the result
        assert all(t >= seconds / 3 for t in agent_times)
        assert [res.history[i].agent_time for i in indices] == agent_times
    assert res.agent_time >= 2 * pause


def test_a_custom_sink_gets_every_trial_then_the_tell_time():
    class ListSink:
        def __init__(self):
            self.rows, self.times, self.log = {}, {}, []

        def write(self, trial):
            self.rows[trial.index] = trial.reward
            self.log.append(("write", trial.index))

        def add_agent_time(self, trials, seconds):
            for e in trials:
                self.times[e.index] = self.times.get(e.index, 0.0) + seconds / len(trials)
            self.log.append(("tell", tuple(e.index for e in trials)))

    sink = ListSink()
    assert isinstance(sink, agents.TrialSink)
    res = agents.run(SlowTell(pause=0.01), gym.make(TOY_ID), budget=7, seed=1, sink=sink)
    assert res.completed and sink.rows == {e.index: e.reward for e in res.history}
    assert sink.log[:4] == [("write", 0), ("write", 1), ("write", 2), ("tell", (0, 1, 2))]
    assert sink.log[-2:] == [("write", 6), ("tell", (6,))]  # the last batch is cut to the budget
    assert all(sink.times[i] >= 0.01 / 3 for i in range(6)) and sink.times[6] >= 0.01
    # the sink writes before the callbacks see the trial, so a stop keeps the stopping trial stored
    sink2 = ListSink()
    res = agents.run(SlowTell(pause=0.0), gym.make(TOY_ID), budget=9, seed=1, sink=sink2,
                     callback=type("Stop", (agents.RunCallback,), {"on_trial": lambda self, trial: trial.index == 1})())
    assert res.stopped and sorted(sink2.rows) == [0, 1]


def test_bad_callbacks_and_sinks_are_type_errors():
    env = gym.make(TOY_ID)
    with pytest.raises(TypeError, match="callback"):
        agents.run(agents.make("random"), env, budget=2, callback=3)
    with pytest.raises(TypeError, match="callback"):
        agents.run(agents.make("random"), env, budget=2, callback=[print, "x"])
    with pytest.raises(TypeError, match="sink"):
        agents.run(agents.make("random"), env, budget=2, sink=object())


def test_the_runner_class_runs_like_run():
    env = gym.make(TOY_ID)
    a = agents.Runner(agents.make("cmaes", popsize=4), env, budget=8, seed=3).run()
    b = agents.run(agents.make("cmaes", popsize=4), env, budget=8, seed=3)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    assert a.completed and not a.stopped
