"""The one memoisation layer (exo_gym.caching.Memo): computed once per key, cleared together."""

from __future__ import annotations

import numpy as np
import pytest

import exo_gym
from exo_gym import caching
from exo_gym.trial import passive_trial


@pytest.fixture
def registry(monkeypatch):
    """A copy of the registry, so memos made here do not outlive the test."""
    monkeypatch.setattr(caching, "_REGISTRY", dict(caching._REGISTRY))


def test_a_value_is_computed_once_per_key_and_a_failure_stores_nothing(registry):
    m = caching.Memo("test values")
    calls = []

    def compute(v):
        def f():
            calls.append(v)
            return v * 2
        return f

    assert m.get("a", compute(1)) == 2 and m.get("a", compute(5)) == 2 and m.get("b", compute(3)) == 6
    assert calls == [1, 3] and len(m) == 2 and "a" in m

    def boom():
        raise RuntimeError("no")

    with pytest.raises(RuntimeError):
        m.get("c", boom)
    assert "c" not in m and len(m) == 2


def test_names_are_unique_and_listed(registry):
    m = caching.Memo("test unique")
    assert caching.memos()["test unique"] is m
    with pytest.raises(ValueError, match="test unique"):
        caching.Memo("test unique")


def test_the_gait_and_passive_trial_memos_clear_together_and_recompute_the_same():
    first = passive_trial(n_steps=4)
    held = caching.memos()
    assert len(held["nominal gait"]) >= 1 and len(held["passive trial"]) >= 1
    exo_gym.clear_memos()
    assert all(len(m) == 0 for m in held.values())
    again = passive_trial(n_steps=4)  # the gait comes back from the disk cache (or is searched again)
    assert again[0] == first[0] and np.array_equal(again[1], first[1])
    assert len(held["passive trial"]) == 1


def test_the_passive_trial_returns_a_copy_of_what_it_holds():
    total, per_joint, _ = passive_trial(n_steps=4)
    per_joint[:] = 0.0
    assert passive_trial(n_steps=4)[1].sum() == pytest.approx(total, rel=1e-12)


def test_a_passive_trial_searched_from_another_start_is_its_own_entry():
    """The search's start changes the gait's last digits, so it is part of the key: a trial after one
    with a guess scores what a fresh process would (the order of calls does not matter)."""
    from exo_gym.gait import REFERENCE_POST_IMPACT

    exo_gym.clear_memos()
    fresh = passive_trial(n_steps=4)
    exo_gym.clear_memos()
    guess = REFERENCE_POST_IMPACT.copy()
    guess[2] += 1e-7  # a joint angle (the heel's position and velocity stay at the origin)
    passive_trial(n_steps=4, guess=guess)
    after = passive_trial(n_steps=4)
    assert len(caching.memos()["passive trial"]) == 2
    assert after[0] == fresh[0] and np.array_equal(after[1], fresh[1])
