"""The disk cache of nominal gaits: a bad entry is recomputed and overwritten, never trusted or raised."""

from __future__ import annotations

import os
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

import exo_gym.gait as gait_mod
from exo_gym import caching
from exo_gym.caching import CacheWarning
from exo_gym.gait import nominal_gait


@pytest.fixture(scope="session")
def recorded(tmp_path_factory, gait) -> Path:
    """The default gait's entry, written once per session by :func:`nominal_gait` into a folder of its own
    (its solve answered with the session's gait: the same fixed point, without solving it again)."""
    folder = tmp_path_factory.mktemp("gait-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("EXO_GYM_CACHE", str(folder))
        mp.setattr(gait_mod, "_MEMORY", {})
        mp.setattr(gait_mod, "find_fixed_point", lambda *args: (gait.state, gait.jacobian, gait.residual))
        assert np.array_equal(nominal_gait().state, gait.state)
    (path,) = folder.glob("gait-*.npz")
    return path


@pytest.fixture()
def solves(monkeypatch, recorded) -> list[int]:
    """Counts the fixed-point solves; each returns the default gait's recorded solution (this file checks
    the cache around the solver: the solve itself is pinned in test_pinned_core and run through a
    corrupt entry in test_gait). A solve of any other gait fails."""
    entry, key = _entry(recorded), _key(recorded)
    calls: list[int] = []

    def recorded_solve(guess, params, gains):
        assert gait_mod._key(params, gains, guess) == key
        calls.append(1)
        return entry["state"].copy(), entry["jacobian"].copy(), float(entry["residual"])

    monkeypatch.setattr(gait_mod, "find_fixed_point", recorded_solve)
    return calls


@pytest.fixture()
def cache(tmp_path, monkeypatch, recorded, solves):
    """A cache folder holding one good entry for the default gait (a copy of the recorded one), and the
    count of fixed-point solves."""
    monkeypatch.setenv("EXO_GYM_CACHE", str(tmp_path))
    monkeypatch.setattr(gait_mod, "_MEMORY", {})
    monkeypatch.setattr(gait_mod.STORE, "_warned", set())
    path = tmp_path / recorded.name
    shutil.copy(recorded, path)
    return path, solves


def _key(path):
    return path.stem.removeprefix("gait-")


def _truncate(path):
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _empty(path):
    path.write_bytes(b"")


def _flip_bit(path):
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0x10  # inside the stored arrays
    path.write_bytes(bytes(data))


def _entry(path):
    with np.load(path) as d:
        return {k: d[k] for k in d.files}


def test_good_entry_is_used_without_solving(cache, gait):
    _, solves = cache
    g = nominal_gait()
    assert solves == []
    assert np.array_equal(g.state, gait.state)


@pytest.mark.parametrize("damage", [_truncate, _empty, _flip_bit], ids=["truncated", "empty", "bit-flipped"])
def test_damaged_entry_is_recomputed_and_overwritten(cache, gait, damage):
    path, solves = cache
    damage(path)
    g = nominal_gait()
    assert solves == [1]
    assert np.allclose(g.state, gait.state, atol=1e-9)
    assert gait_mod.STORE.load(_key(path)) is not None  # overwritten with a good entry
    gait_mod._MEMORY.clear()
    nominal_gait()
    assert solves == [1]  # and that entry is used next time


@pytest.mark.parametrize("resign", [False, True], ids=["old-checksum", "valid-checksum"])
def test_plausible_but_wrong_state_is_recomputed(cache, gait, resign):
    """state x 1.3: caught by the checksum, and (re-signed, as a stale entry of an older simulator) by the step."""
    path, solves = cache
    d = _entry(path)
    d["state"] = d["state"] * 1.3
    if resign:
        d["checksum"] = caching._checksum(_key(path), [d["state"], d["jacobian"], d["residual"]])
    with open(path, "wb") as f:
        np.savez(f, **d)
    assert (gait_mod.STORE.load(_key(path)) is not None) == resign
    g = nominal_gait()
    assert solves == [1]
    assert np.allclose(g.state, gait.state, atol=1e-9)
    assert np.allclose(_entry(path)["state"], gait.state, atol=1e-9)


def test_wrong_shapes_or_keys_are_rejected(cache):
    path, _ = cache
    d = _entry(path)
    with open(path, "wb") as f:
        np.savez(f, **dict(d, jacobian=d["jacobian"][:6]))
    assert gait_mod.STORE.load(_key(path)) is None
    with open(path, "wb") as f:
        np.savez(f, state=d["state"], jacobian=d["jacobian"], residual=d["residual"])  # no checksum
    assert gait_mod.STORE.load(_key(path)) is None
    assert gait_mod.STORE.load("missing") is None


def test_the_step_check_accepts_the_fixed_point_only(gait):
    assert gait_mod._returning_step(gait.state, gait.params, gait.gains) is not None
    assert gait_mod._returning_step(gait.state * 1.3, gait.params, gait.gains) is None
    shifted = gait.state.copy()
    shifted[0] = 0.1  # not a post-impact state: simulate_step refuses it
    assert gait_mod._returning_step(shifted, gait.params, gait.gains) is None


@pytest.mark.parametrize("kind", ["over-long", "under-a-file"])
def test_unusable_cache_folder_warns_once_and_caches_in_memory(tmp_path, monkeypatch, gait, solves, kind):
    if kind == "over-long":
        folder = tmp_path / ("x" * 300)
    else:
        (tmp_path / "a-file").write_text("")
        folder = tmp_path / "a-file" / "cache"
    monkeypatch.setenv("EXO_GYM_CACHE", str(folder))
    monkeypatch.setattr(gait_mod, "_MEMORY", {})
    monkeypatch.setattr(gait_mod.STORE, "_warned", set())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g1 = nominal_gait()
        g2 = nominal_gait()  # from memory
        gait_mod._MEMORY.clear()
        nominal_gait()  # solved again, no second warning
    assert [w.category for w in caught] == [CacheWarning]
    assert str(folder)[:40] in str(caught[0].message)
    assert g1 is g2 and solves == [1, 1]
    assert np.allclose(g1.state, gait.state, atol=1e-9)


@pytest.mark.parametrize("fail_at", ["write", "rename"])
def test_failed_write_leaves_no_temporary_file(cache, monkeypatch, fail_at):
    path, _ = cache
    path.unlink()

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    if fail_at == "write":
        real_savez = np.savez

        def half_then_fail(f, **arrays):
            real_savez(f, state=arrays["state"])  # some bytes reach the temporary file first
            fail()

        monkeypatch.setattr(caching.np, "savez", half_then_fail)
    else:
        monkeypatch.setattr(caching.os, "replace", fail)
    with pytest.warns(CacheWarning, match="No space left"):
        g = nominal_gait()
    assert g.stable
    assert list(path.parent.iterdir()) == []


@pytest.mark.parametrize("kind", ["fifo", "folder"])
def test_an_entry_that_is_not_a_regular_file_is_refused_without_blocking(cache, gait, kind):
    """A FIFO would block a reading open() forever: it is refused (one warning) and replaced by a good entry."""
    path, solves = cache
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.mkdir()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        g = nominal_gait()
        gait_mod._MEMORY.clear()
        nominal_gait()
    assert solves == ([1] if kind == "fifo" else [1, 1])  # a folder cannot be replaced: solved each time
    assert np.array_equal(g.state, gait.state)
    messages = [str(w.message) for w in caught if w.category is CacheWarning]
    if kind == "fifo":
        assert len(messages) == 1 and "not a regular file" in messages[0] and str(path) in messages[0]
        assert path.is_file() and gait_mod.STORE.load(_key(path)) is not None  # overwritten with a good entry
    else:
        assert len(messages) == 2 and "not a regular file" in messages[0] and "cannot write" in messages[1]
