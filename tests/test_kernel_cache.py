"""A damaged compiled-kernel cache (issue 23.1) is found before numba reads it, set aside and rebuilt.

In-process: copies of one snapshot of this session's real compiled cache, damaged in each way, checked by
:func:`exo_gym.caching.inspect_kernel_cache` / :func:`~exo_gym.caching.prepare_kernel_cache`. End to end
(slow): one kernel compiled into a temporary ``EXO_GYM_CACHE`` by two processes at once; fresh processes
on copies of the snapshot (``gym.make`` + one ``step`` with a FIFO for the gait's entry; the mass matrix
with its compiled kernel garbled).
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from exo_gym import caching
from exo_gym.caching import MANIFEST, CacheWarning, inspect_kernel_cache, kernel_fingerprint, prepare_kernel_cache

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def compiled(gait) -> Path:
    """This session's kernel cache folder, compiled (the gait fixture walked steps, the mass matrix kernel
    ran) and recorded."""
    if caching._ACTIVE is None:
        pytest.skip("this session's kernels are not cached (no writable cache folder)")
    _mass_matrix()
    caching._ACTIVE.record()
    return caching._ACTIVE.folder


_TEMPORARIES = shutil.ignore_patterns("*.tmp.*", ".manifest-*.tmp")  # numba's and the manifest's


def _snapshot(compiled: Path, dest: Path) -> None:
    """Copy the live folder (other processes of this machine may be compiling into it) under its lock (no
    manifest rewritten meanwhile), without temporaries, and bring the copy's manifest up to its files (a
    file numba renamed over after the last record is the copy's own, not damage)."""
    with caching._locked(compiled.with_name(compiled.name + ".lock")):
        shutil.copytree(compiled, dest, symlinks=True, ignore=_TEMPORARIES)
    caching.KernelCache(dest, -1, {}).record()


@pytest.fixture(scope="session")
def snapshot(compiled, tmp_path_factory) -> Path:
    """One snapshot of the compiled cache folder per session (taking it hashes every file)."""
    dest = tmp_path_factory.mktemp("kernel-snapshot") / compiled.name
    _snapshot(compiled, dest)
    return dest


@pytest.fixture()
def copy(snapshot, tmp_path) -> Path:
    """A whole copy of the snapshot under a folder of its own (new inodes: checked by content)."""
    dest = tmp_path / "numba" / snapshot.name
    shutil.copytree(snapshot, dest, symlinks=True)
    return dest


def _files(folder: Path, suffix: str) -> list[Path]:
    return sorted(p for p in folder.rglob(f"*{suffix}") if p.is_file())


def _truncate(folder: Path) -> None:
    f = _files(folder, ".nbi")[0]
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


def _flip_64_bytes(folder: Path) -> None:
    f = max(_files(folder, ".nbc"), key=lambda p: p.stat().st_size)
    data = bytearray(f.read_bytes())
    start = len(data) // 2
    for i in range(start, start + 64):
        data[i] ^= 0xFF
    f.write_bytes(bytes(data))


def _empty(folder: Path) -> None:
    _files(folder, ".nbc")[0].write_bytes(b"")


def _delete_data(folder: Path) -> None:
    _files(folder, ".nbc")[0].unlink()


def _delete_index(folder: Path) -> None:
    _files(folder, ".nbi")[0].unlink()


def _half_written(folder: Path) -> None:  # numba's temporary of a write the process was killed in
    f = _files(folder, ".nbc")[0]
    f.with_name(f.name + ".tmp.0123456789abcdef").write_bytes(f.read_bytes()[:100])


def _unlisted(folder: Path) -> None:  # a compile killed before its manifest update
    f = _files(folder, ".nbi")[0]
    shutil.copy(f, f.with_name("extra.kernel-1.py311.nbi"))


def _no_manifest(folder: Path) -> None:
    (folder / MANIFEST).unlink()


def _garbled_manifest(folder: Path) -> None:
    (folder / MANIFEST).write_bytes(b'{"numba": "x", "files": {')


def _escaping_manifest(folder: Path) -> None:  # an entry outside the folder is never read
    manifest = json.loads((folder / MANIFEST).read_text())
    manifest["files"]["../../outside.nbc"] = [1, "0" * 64, 1]
    (folder / MANIFEST).write_text(json.dumps(manifest))


def _fifo(folder: Path) -> None:
    f = _files(folder, ".nbi")[0]
    f.unlink()
    os.mkfifo(f)


def _symlink(folder: Path) -> None:
    f = _files(folder, ".nbi")[0]
    f.unlink()
    f.symlink_to("/dev/zero")


def _folder_is_a_file(folder: Path) -> None:
    shutil.rmtree(folder)
    folder.write_bytes(b"not a folder")


DAMAGE = {
    "truncated": (_truncate, "does not match"),
    "64-flipped-bytes": (_flip_64_bytes, "does not match"),
    "empty-file": (_empty, "does not match"),
    "deleted-data": (_delete_data, "is missing"),
    "missing-index": (_delete_index, "is missing"),
    "half-written": (_half_written, "not in the manifest"),
    "unlisted": (_unlisted, "not in the manifest"),
    "no-manifest": (_no_manifest, "no manifest"),
    "garbled-manifest": (_garbled_manifest, "manifest is unreadable"),
    "escaping-manifest": (_escaping_manifest, "manifest is malformed"),
    "fifo": (_fifo, "not a regular file"),
    "symlink": (_symlink, "not a regular file"),
    "folder-is-a-file": (_folder_is_a_file, "not a folder"),
}


def test_a_clean_copy_passes_and_an_absent_folder_is_fresh(copy, tmp_path):
    assert inspect_kernel_cache(copy) is None
    assert inspect_kernel_cache(tmp_path / "absent") is None
    empty = tmp_path / "empty"
    empty.mkdir()
    assert inspect_kernel_cache(empty) is None


@pytest.mark.parametrize("kind", list(DAMAGE))
def test_each_damage_is_found(copy, kind):
    damage, why = DAMAGE[kind]
    damage(copy)
    problem = inspect_kernel_cache(copy)
    assert problem is not None and why in problem


def test_an_entry_that_vanishes_while_listed_is_not_damage(copy, monkeypatch):
    """Another process's temporary, renamed into place between ``os.walk`` and ``lstat``, is not there."""
    real_walk = os.walk

    def walk_with_a_vanished_temporary(top, *args, **kwargs):
        for parent, dirs, files in real_walk(top, *args, **kwargs):
            yield parent, dirs, files + ["index.nbi.tmp.0123456789abcdef"]

    monkeypatch.setattr(caching.os, "walk", walk_with_a_vanished_temporary)
    assert inspect_kernel_cache(copy, alone=False) is None
    assert inspect_kernel_cache(copy, alone=True) is None


def test_an_unreadable_file_is_found(copy, monkeypatch):
    """(root reads any file whatever its mode, so the refusal is simulated at the open)."""
    victim = _files(copy, ".nbc")[0]
    real_open = os.open

    def refusing(path, flags, *args):
        if Path(path) == victim:
            raise PermissionError(13, "Permission denied", str(path))
        return real_open(path, flags, *args)

    monkeypatch.setattr(caching.os, "open", refusing)
    problem = inspect_kernel_cache(copy)
    assert problem is not None and "unreadable" in problem


@pytest.mark.parametrize("kind", ["64-flipped-bytes", "folder-is-a-file", "no-manifest"])
def test_a_damaged_folder_is_moved_aside_with_one_warning(copy, kind):
    DAMAGE[kind][0](copy)
    before = sorted(p.name for p in copy.parent.iterdir())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        session = prepare_kernel_cache(copy)
    try:
        aside = copy.with_name(copy.name + ".damaged-1")
        assert [w.category for w in caught] == [CacheWarning]
        assert str(aside) in str(caught[0].message) and str(copy) in str(caught[0].message)
        assert aside.exists() and copy.is_dir() and list(copy.iterdir()) == []  # kept, and a fresh folder
        assert session is not None and session.folder == copy
        assert {p.name for p in copy.parent.iterdir()} == set(before) | {aside.name, copy.name + ".users",
                                                                         copy.name + ".lock"}
    finally:
        session.close()


def test_a_second_damage_gets_the_next_name(copy, snapshot):
    _flip_64_bytes(copy)
    with pytest.warns(CacheWarning):
        prepare_kernel_cache(copy).close()
    shutil.rmtree(copy)
    shutil.copytree(snapshot, copy, symlinks=True)
    _truncate(copy)
    with pytest.warns(CacheWarning, match=r"damaged-2"):
        prepare_kernel_cache(copy).close()
    assert copy.with_name(copy.name + ".damaged-1").is_dir()


def test_files_being_written_by_a_live_process_are_not_damage(copy):
    """While another process holds the folder (its shared lock), files it is adding are not in the
    manifest yet, and a file it replaced has a new inode: neither is called damage. Alone, both are."""
    other = os.open(copy.with_name(copy.name + ".users"), os.O_RDWR | os.O_CREAT)
    try:
        fcntl.flock(other, fcntl.LOCK_SH)
        _unlisted(copy)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            session = prepare_kernel_cache(copy)  # not alone: trusted, no warning
        session.close()
        assert inspect_kernel_cache(copy, alone=False) is None
        assert inspect_kernel_cache(copy, alone=True) is not None
    finally:
        os.close(other)


def test_damage_in_place_is_found_even_with_others_writing(copy):
    """A listed file changed in place (same inode: not numba's rename) is damage whoever is alive."""
    victim = max(_files(copy, ".nbc"), key=lambda p: p.stat().st_size)
    manifest = json.loads((copy / MANIFEST).read_text())
    rel = victim.relative_to(copy).as_posix()
    manifest["files"][rel][2] = victim.stat().st_ino  # as if the copy had been recorded here
    (copy / MANIFEST).write_text(json.dumps(manifest))
    _flip_64_bytes(copy)
    assert "does not match" in inspect_kernel_cache(copy, alone=False)


def test_concurrent_records_lose_no_entry(copy):
    """Two processes (sessions) that each added a file record them; the manifest keeps both."""
    first = prepare_kernel_cache(copy)
    second = prepare_kernel_cache(copy)  # not alone: the first holds its shared lock
    try:
        src = _files(copy, ".nbi")[0]
        a, b = src.with_name("a.extra-1.py311.nbi"), src.with_name("b.extra-1.py311.nbi")
        shutil.copy(src, a)
        first.record()
        shutil.copy(src, b)
        second.record()
        files = json.loads((copy / MANIFEST).read_text())["files"]
        assert {a.relative_to(copy).as_posix(), b.relative_to(copy).as_posix()} <= set(files)
    finally:
        first.close()
        second.close()
    assert inspect_kernel_cache(copy, alone=True) is None  # and alone, the folder is whole


def test_what_a_process_compiled_is_recorded_before_it_is_killed(copy, monkeypatch):
    """``record_kernel_cache`` (a benchmark worker calls it after its warm-up) puts a file compiled since the
    check into the manifest at once: a process killed afterwards (no exit handler) leaves a whole folder.
    Without it, the next lone check takes the file for an unfinished compile."""
    src = _files(copy, ".nbi")[0]
    for record, expected in ((True, None), (False, "not in the manifest")):
        session = prepare_kernel_cache(copy)
        monkeypatch.setattr(caching, "_ACTIVE", session)
        try:
            shutil.copy(src, src.with_name(f"compiled-{record}.extra-1.py311.nbi"))  # as numba adds a kernel
            if record:
                caching.record_kernel_cache()
        finally:
            session.close()  # and then the process is killed: its exit handler never records
            monkeypatch.setattr(caching, "_ACTIVE", None)
        problem = inspect_kernel_cache(copy, alone=True)
        assert problem is None if expected is None else expected in problem, problem


def test_a_record_does_not_launder_damage(copy):
    session = prepare_kernel_cache(copy)
    try:
        _flip_64_bytes(copy)  # in place, after the check
        session.record()
    finally:
        session.close()
    assert "does not match" in inspect_kernel_cache(copy)


# ---------------------------------------------------------------------------------------------------
# end to end: fresh processes on a real compiled cache

CHILD = """
import json, warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import gymnasium as gym, numpy as np, exo_gym
    env = gym.make("exo_gym/EnergyShaping-v0")
    env.reset(seed=0)
    _, reward, *_ = env.step(np.full(env.action_space.shape, 0.5, dtype=env.action_space.dtype))
print(json.dumps({"reward": float(reward),
                  "warnings": [str(w.message) for w in caught if issubclass(w.category, exo_gym.caching.CacheWarning)]}))
"""

#: One kernel (the mass matrix, at a fixed configuration): a compile of seconds, not of the whole simulator.
KERNEL_CHILD = """
import json, warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import numpy as np, exo_gym
    m = exo_gym.Biped().mass_matrix(np.linspace(-0.5, 0.5, 8))
print(json.dumps({"mass_matrix": m.tolist(),
                  "warnings": [str(w.message) for w in caught if issubclass(w.category, exo_gym.caching.CacheWarning)]}))
"""


def _child(cache: Path, code: str = CHILD) -> subprocess.Popen:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env.update(EXO_GYM_CACHE=str(cache), PYTHONPATH=str(ROOT))
    return subprocess.Popen([sys.executable, "-c", code], env=env, cwd="/", stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _result(proc: subprocess.Popen) -> dict:
    out, err = proc.communicate(timeout=1800)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1])


def _mass_matrix() -> list[list[float]]:
    from exo_gym import Biped

    return Biped().mass_matrix(np.linspace(-0.5, 0.5, 8)).tolist()


def _mass_matrix_files(folder: Path, suffix: str) -> list[Path]:
    found = [p for p in _files(folder, suffix) if p.name.startswith("dynamics.mass_matrix")]
    assert found, f"no compiled mass matrix in {folder}"
    return found


@pytest.mark.slow
def test_two_processes_compile_into_a_new_cache_at_once(tmp_path):
    """One compile into a new cache by two processes at once (as benchmark workers do): both clean, the same
    kernel, and every file either wrote listed in the manifest (no entry lost between the two)."""
    cache = tmp_path / "cache"
    first, second = _child(cache, KERNEL_CHILD), _child(cache, KERNEL_CHILD)
    results = [_result(first), _result(second)]
    assert [r["warnings"] for r in results] == [[], []]
    assert results[0]["mass_matrix"] == results[1]["mass_matrix"] == _mass_matrix()
    folder = cache / "numba" / kernel_fingerprint()
    _mass_matrix_files(folder, ".nbc")  # compiled here
    listed = set(json.loads((folder / MANIFEST).read_text())["files"])
    assert listed == {p.relative_to(folder).as_posix() for p in folder.rglob("*")
                      if p.is_file() and p.name != MANIFEST}
    assert inspect_kernel_cache(folder) is None


@pytest.fixture(scope="session")
def walked_cache(snapshot, tmp_path_factory) -> tuple[Path, float]:
    """A cache folder holding this session's compiled kernels (a copy of the snapshot: no compile from scratch)
    and the gait a fresh process stored there walking one env step; that step's reward."""
    cache = tmp_path_factory.mktemp("walked-cache")
    shutil.copytree(snapshot, cache / "numba" / snapshot.name, symlinks=True)
    result = _result(_child(cache))
    assert result["warnings"] == []
    assert inspect_kernel_cache(cache / "numba" / snapshot.name) is None
    return cache, result["reward"]


def _copy_cache(walked: Path, dest: Path) -> Path:
    shutil.copytree(walked, dest, ignore=shutil.ignore_patterns("*.lock", "*.users"))
    return dest / "numba" / kernel_fingerprint()


@pytest.mark.slow
def test_a_fifo_in_the_gait_cache_and_a_clean_kernel_cache(walked_cache, tmp_path):
    """The kernels load from the cache (no warning about them); the FIFO is refused, not read (a
    blocking read would hang this test until its timeout)."""
    walked, reward = walked_cache
    _copy_cache(walked, tmp_path / "cache")
    (entry,) = (tmp_path / "cache").glob("gait-*.npz")
    entry.unlink()
    os.mkfifo(entry)
    result = _result(_child(tmp_path / "cache"))
    assert result["reward"] == reward
    assert len(result["warnings"]) == 1 and "not a regular file" in result["warnings"][0]
    assert entry.is_file()  # replaced by a good entry


@pytest.mark.slow
def test_a_damaged_kernel_cache_is_rebuilt_in_the_next_process(walked_cache, tmp_path):
    """Garbled machine code of the kernel the process calls (SIGILL if loaded), its truncated index and a
    deleted data file at once: one warning naming the folder set aside, the same result, and a whole cache
    again afterwards (the process compiles the one kernel it calls)."""
    walked, _ = walked_cache
    folder = _copy_cache(walked, tmp_path / "cache")
    for f in _mass_matrix_files(folder, ".nbc"):
        data = bytearray(f.read_bytes())
        for i in range(len(data) // 2, len(data) // 2 + 64):
            data[i] ^= 0xFF
        f.write_bytes(bytes(data))
    index = _mass_matrix_files(folder, ".nbi")[0]
    index.write_bytes(index.read_bytes()[: index.stat().st_size // 2])
    next(p for p in _files(folder, ".nbc") if not p.name.startswith("dynamics.mass_matrix")).unlink()
    result = _result(_child(tmp_path / "cache", KERNEL_CHILD))
    assert result["mass_matrix"] == _mass_matrix()
    aside = folder.with_name(folder.name + ".damaged-1")
    assert len(result["warnings"]) == 1 and str(aside) in result["warnings"][0]
    assert aside.is_dir() and inspect_kernel_cache(folder) is None
    _mass_matrix_files(folder, ".nbc")  # compiled again, into the fresh folder
