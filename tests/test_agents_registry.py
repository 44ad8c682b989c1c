"""The agent registry: built-ins, register, entry points, clear errors."""

from __future__ import annotations

from importlib.metadata import EntryPoint

import numpy as np
import pytest

import agents
from agents.common import registry

BUILTINS = {"random", "cmaes", "adaptive-cmaes", "bo", "bo-optuna", "ppo", "sac", "td3"}


class _Const(agents.Agent):
    name = "const"

    def _setup(self, batch_size):
        pass

    def _ask(self, n, obs):
        return [np.zeros(self.dim) for _ in range(n)]

    def _tell(self, actions, rewards, infos):
        pass

    def _recommend(self):
        return np.zeros(self.dim)


@pytest.fixture()
def clean_registry(monkeypatch):
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._BUILTIN))
    monkeypatch.setattr(registry, "_entry_points_loaded", False)
    monkeypatch.setattr(registry, "entry_points", lambda group: [])


def test_builtins_available():
    assert BUILTINS <= set(agents.available())
    assert agents.available() == sorted(agents.available())


def test_unknown_agent_names_it_and_lists_known():
    with pytest.raises(agents.UnknownAgentError, match=r"unknown agent 'cmaess'.*did you mean 'cmaes'.*known agents: .*random"):
        agents.make("cmaess")
    assert issubclass(agents.UnknownAgentError, ValueError)


def test_register_make_and_duplicate(clean_registry):
    agents.register("const", _Const)
    agent = agents.make("const", seed=3)
    assert isinstance(agent, _Const) and agent.seed == 3
    assert "const" in agents.available()
    with pytest.raises(ValueError, match="already registered"):
        agents.register("const", _Const)
    agents.register("const", _Const, overwrite=True)
    agents.unregister("const")
    assert "const" not in agents.available()


@pytest.mark.parametrize("name, factory", [("", _Const), (3, _Const), ("x", 42), ("x", "no_colon")])
def test_register_rejects_bad_input(clean_registry, name, factory):
    with pytest.raises(ValueError):
        agents.register(name, factory)


def test_factory_must_return_an_agent(clean_registry):
    agents.register("not-an-agent", lambda **kw: object())
    with pytest.raises(TypeError, match="not an agents.Agent"):
        agents.make("not-an-agent")


def test_entry_points_are_loaded(monkeypatch, clean_registry):
    ep = EntryPoint(name="third-party", value="tests.test_agents_registry:_Const", group=agents.ENTRY_POINT_GROUP)
    seen = []

    def fake_entry_points(group):
        seen.append(group)
        return [ep]

    monkeypatch.setattr(registry, "entry_points", fake_entry_points)
    assert "third-party" in agents.available()
    assert seen == ["exo_gym.agents"]
    assert isinstance(agents.make("third-party"), _Const)


def test_entry_point_of_a_builtin_is_not_a_clash(monkeypatch, clean_registry):
    ep = EntryPoint(name="cmaes", value=registry._BUILTIN["cmaes"], group=agents.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points", lambda group: [ep])
    assert "cmaes" in agents.available()


def test_entry_point_clash_is_an_error(monkeypatch, clean_registry):
    ep = EntryPoint(name="cmaes", value="somewhere:Else", group=agents.ENTRY_POINT_GROUP)
    monkeypatch.setattr(registry, "entry_points", lambda group: [ep])
    with pytest.raises(ValueError, match="clashes"):
        agents.available()


def test_missing_dependency_names_the_pip_line():
    from agents.common.base import require

    with pytest.raises(agents.MissingDependencyError, match="pip install not-a-real-package"):
        require("not_a_real_module_xyz", "demo", "not-a-real-package")
