"""The agent registry: the entry points (the checkout's pyproject.toml for exo_gym's own), register,
agent names equal to their entry-point names, clear errors."""

from __future__ import annotations

from importlib.metadata import EntryPoint, PathDistribution
from pathlib import Path

import numpy as np
import pytest

import agents
from agents.common import registry

ROOT = Path(__file__).resolve().parents[1]
BUILTINS = {"random", "cmaes", "adaptive-cmaes", "bo", "bo-optuna", "cbo", "ccmaes", "ppo", "sac", "td3"}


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


class _ThirdParty(_Const):
    name = "third-party"


def _dist(tmp_path: Path, dist: str, table: dict[str, str]) -> list[EntryPoint]:
    """The ``exo_gym.agents`` entry points of an installed distribution ``dist`` with that table
    (real metadata files, read by importlib.metadata)."""
    info = tmp_path / f"{dist}-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: 1.0\n")
    lines = "".join(f"{name} = {value}\n" for name, value in table.items())
    (info / "entry_points.txt").write_text(f"[{agents.ENTRY_POINT_GROUP}]\n{lines}")
    return list(PathDistribution(info).entry_points.select(group=agents.ENTRY_POINT_GROUP))


@pytest.fixture()
def installed(monkeypatch):
    """Reload the registry on next use, with the installed entry points set by the test (none by default)."""
    eps: list[EntryPoint] = []
    monkeypatch.setattr(registry, "_REGISTRY", None)
    monkeypatch.setattr(registry, "entry_points", lambda group: [ep for ep in eps if ep.group == group])
    return eps


def test_registry_entry_points_and_class_names_agree():
    table = registry.checkout_entry_points()
    assert table is not None, f"no exo_gym pyproject.toml at {registry.PYPROJECT}"
    assert set(table) == BUILTINS
    assert set(table) <= set(agents.available())
    assert agents.available() == sorted(agents.available())
    for name, value in table.items():
        cls = registry.factory(name)
        module, _, attr = value.partition(":")
        assert cls is getattr(__import__(module, fromlist=[attr]), attr)
        assert issubclass(cls, agents.Agent) and cls.name == name, (name, cls)


def test_built_metadata_is_the_registry(tmp_path, monkeypatch, installed):
    """A wheel of this checkout (its metadata, built by the PEP 517 backend) carries pyproject's table, and
    an install without the checkout's pyproject.toml gets the same registry from it."""
    pytest.importorskip("setuptools", minversion="77")  # the build backend of pyproject.toml
    from setuptools import build_meta

    monkeypatch.chdir(ROOT)
    info = tmp_path / build_meta.prepare_metadata_for_build_wheel(str(tmp_path))
    eps = list(PathDistribution(info).entry_points.select(group=agents.ENTRY_POINT_GROUP))
    assert {ep.name: ep.value for ep in eps} == registry.checkout_entry_points()
    monkeypatch.setattr(registry, "PYPROJECT", tmp_path / "site-packages" / "pyproject.toml")
    installed += eps
    assert agents.available() == sorted(BUILTINS)
    assert all(registry.factory(name).name == name for name in BUILTINS)


def test_installed_metadata_without_a_checkout(tmp_path, monkeypatch, installed):
    monkeypatch.setattr(registry, "PYPROJECT", tmp_path / "none" / "pyproject.toml")
    assert registry.checkout_entry_points() is None
    assert agents.available() == []
    with pytest.raises(agents.UnknownAgentError, match="known agents: none"):
        agents.make("cmaes")
    monkeypatch.setattr(registry, "_REGISTRY", None)
    installed += _dist(tmp_path, "exo_gym", {"cmaes": "agents.cmaes:CMAES", "random": "agents.random_search:RandomSearch"})
    assert agents.available() == ["cmaes", "random"]
    assert type(agents.make("random", seed=1)).__name__ == "RandomSearch"


def test_checkout_replaces_exo_gyms_stale_metadata(tmp_path, installed):
    installed += _dist(tmp_path, "exo-gym", {"cmaes": "agents.old:CMAES", "dropped": "agents.old:Gone"})
    assert set(agents.available()) == BUILTINS
    assert registry.factory("cmaes").__module__ == "agents.cmaes"


def test_third_party_entry_points_are_loaded(tmp_path, installed):
    installed += _dist(tmp_path, "my_agents", {"third-party": "tests.test_agents_registry:_ThirdParty"})
    assert set(agents.available()) == BUILTINS | {"third-party"}
    assert isinstance(agents.make("third-party"), _ThirdParty)


def test_entry_point_clash_is_an_error_naming_both(tmp_path, installed):
    installed += _dist(tmp_path, "my_agents", {"cmaes": "somewhere:Else"})
    with pytest.raises(ValueError, match=r"'cmaes' = 'somewhere:Else'.*from my_agents.*clashes.*pyproject.toml"):
        agents.available()


def test_entry_point_of_the_same_target_is_not_a_clash(tmp_path, installed):
    installed += _dist(tmp_path, "repackaged", {"cmaes": "agents.cmaes:CMAES"})
    assert set(agents.available()) == BUILTINS


def test_class_name_must_be_the_entry_point_name(tmp_path, installed):
    installed += _dist(tmp_path, "my_agents", {"renamed": "tests.test_agents_registry:_Const"})
    assert "renamed" in agents.available()
    with pytest.raises(ValueError, match=r"agent 'renamed' \(tests.test_agents_registry:_Const\).*name is 'const'"):
        agents.make("renamed")


def test_entry_point_that_is_not_an_agent_class(tmp_path, installed):
    installed += _dist(tmp_path, "my_agents", {"array": "numpy:ndarray"})
    with pytest.raises(TypeError, match="'array'.*not an agents.Agent subclass"):
        agents.make("array")


def test_unknown_agent_names_it_and_lists_known():
    with pytest.raises(agents.UnknownAgentError, match=r"unknown agent 'cmaess'.*did you mean 'cmaes'.*known agents: .*random"):
        agents.make("cmaess")
    assert issubclass(agents.UnknownAgentError, ValueError)


def test_register_make_and_duplicate(installed):
    agents.register("const", _Const)
    agent = agents.make("const", seed=3)
    assert isinstance(agent, _Const) and agent.seed == 3
    assert "const" in agents.available()
    with pytest.raises(ValueError, match="already registered"):
        agents.register("const", _Const)
    agents.register("const", _Const, overwrite=True)
    agents.unregister("const")
    assert "const" not in agents.available()
    with pytest.raises(agents.UnknownAgentError):
        agents.unregister("const")


@pytest.mark.parametrize("name, factory", [("", _Const), (3, _Const), ("x", 42), ("x", "no_colon"), ("x", _Const)])
def test_register_rejects_bad_input(installed, name, factory):
    with pytest.raises(ValueError):
        agents.register(name, factory)
    assert name not in agents.available()


def test_factory_must_return_an_agent_of_its_name(installed):
    agents.register("not-an-agent", lambda **kw: object())
    with pytest.raises(TypeError, match="not an agents.Agent"):
        agents.make("not-an-agent")
    agents.register("other-name", lambda **kw: _Const(**kw))
    with pytest.raises(ValueError, match="'other-name' returned a _Const named 'const'"):
        agents.make("other-name")
    agents.register("const", lambda **kw: _Const(**kw))
    assert agents.make("const", seed=2).seed == 2


def test_missing_dependency_names_the_pip_line():
    from agents.common.base import require

    with pytest.raises(agents.MissingDependencyError, match="pip install not-a-real-package"):
        require("not_a_real_module_xyz", "demo", "not-a-real-package")
