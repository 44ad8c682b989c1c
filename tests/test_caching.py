"""numba's kernel cache: in exo_gym's user cache folder, never in the package; no writable folder, no crash."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from exo_gym.caching import KERNELS, kernel_fingerprint, numba_cache_dir, user_cache_dir, writable_dir

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "exo_gym"

# imports exo_gym, compiles one cached kernel (unless told "no-compile"), prints the CacheWarnings and numba's
# cache folder
CHILD = """
import json, sys, warnings
with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    import numpy as np, exo_gym, numba
    if sys.argv[1:] != ["no-compile"]:
        exo_gym.Biped().mass_matrix(np.zeros(8))
print(json.dumps({"warnings": [str(w.message) for w in caught if w.category.__name__ == "CacheWarning"],
                  "cache_dir": numba.config.CACHE_DIR}))
"""


def _run_child(env_changes: dict[str, str | None], compile_: bool = True) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "EXO_GYM_CACHE", "XDG_CACHE_HOME")}
    env["PYTHONPATH"] = str(ROOT)
    for k, v in env_changes.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    out = subprocess.run([sys.executable, "-c", CHILD, *([] if compile_ else ["no-compile"])], env=env, cwd="/", capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def _numba_files(folder: Path) -> set[Path]:
    return {p for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc")}


@pytest.mark.slow
@pytest.mark.parametrize("home", ["unset", "unwritable"])
def test_import_without_a_writable_cache_warns_once(tmp_path, home):
    blocker = tmp_path / "a-file"  # nothing can be created under a regular file, not even by root
    blocker.write_text("")
    if home == "unset":
        changes = {"HOME": None, "EXO_GYM_CACHE": str(blocker / "cache")}
    else:
        changes = {"HOME": str(blocker / "home")}
    before = _numba_files(PACKAGE)
    child = _run_child(changes)
    assert len(child["warnings"]) == 1
    assert "not writable" in child["warnings"][0]
    assert child["cache_dir"] == ""  # numba's default: no folder of its own
    assert _numba_files(PACKAGE) == before  # numba did not fall back to the package folder


@pytest.mark.slow
@pytest.mark.parametrize("variable", ["EXO_GYM_CACHE", "NUMBA_CACHE_DIR", "XDG_CACHE_HOME"])
def test_kernels_are_cached_in_our_folder_not_the_package(tmp_path, variable):
    """Each variable names numba's folder when exo_gym is imported; a kernel compiled (with the first: numba
    writes into whichever folder it was given) lands there, not in the package."""
    compile_ = variable == "EXO_GYM_CACHE"
    before = _numba_files(PACKAGE)
    child = _run_child({variable: str(tmp_path)}, compile_)
    expected = {"EXO_GYM_CACHE": tmp_path / "numba", "NUMBA_CACHE_DIR": tmp_path}.get(
        variable, tmp_path / "exo_gym" / "numba"
    )
    assert child["warnings"] == []
    assert Path(child["cache_dir"]) == expected / kernel_fingerprint()  # one folder per version of the kernels
    assert any(p.name.startswith("dynamics.mass_matrix") for p in _numba_files(expected)) == compile_
    assert _numba_files(PACKAGE) == before


def test_cache_folder_precedence(monkeypatch, tmp_path):
    for k in ("EXO_GYM_CACHE", "XDG_CACHE_HOME", "NUMBA_CACHE_DIR"):
        monkeypatch.delenv(k, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert user_cache_dir() == tmp_path / "home" / ".cache" / "exo_gym"
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert user_cache_dir() == tmp_path / "xdg" / "exo_gym"
    monkeypatch.setenv("EXO_GYM_CACHE", str(tmp_path / "ours"))
    assert user_cache_dir() == tmp_path / "ours"
    assert numba_cache_dir() == tmp_path / "ours" / "numba"
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "numba-own"))
    assert numba_cache_dir() == tmp_path / "numba-own"


def test_writable_dir(tmp_path):
    assert writable_dir(tmp_path / "new" / "folder")
    (tmp_path / "f").write_text("")
    assert not writable_dir(tmp_path / "f" / "sub")
    assert not writable_dir(tmp_path / ("x" * 300))
    assert not writable_dir(None)


def test_kernel_fingerprint_follows_every_kernel_source(tmp_path):
    """numba does not see a change in another file (a layout offset, a called kernel): the folder name
    does, for every file of the kernels package found by walking it (one added later included)."""
    copy = tmp_path / "kernels"
    shutil.copytree(KERNELS, copy, ignore=shutil.ignore_patterns("__pycache__"))
    base = kernel_fingerprint(copy)
    assert base == kernel_fingerprint(KERNELS) and len(base) == 12
    (copy / "README.md").write_text("not a kernel source")
    assert kernel_fingerprint(copy) == base
    for rel in ("layout.py", "dynamics.py", "shaping.py", "phases.py"):
        f = copy / rel
        original = f.read_bytes()
        f.write_bytes(original + b"\n# edited\n")
        assert kernel_fingerprint(copy) != base, rel
        f.write_bytes(original)
    assert kernel_fingerprint(copy) == base
    (copy / "new_kernel.py").write_text("X = 1\n")
    assert kernel_fingerprint(copy) != base
    (copy / "new_kernel.py").unlink()
    (copy / "sub").mkdir()
    (copy / "sub" / "deeper.py").write_text("X = 1\n")
    assert kernel_fingerprint(copy) != base


def test_kernel_fingerprint_follows_numbas_version(tmp_path, monkeypatch):
    import exo_gym.caching as caching

    base = kernel_fingerprint()
    monkeypatch.setattr(caching, "_numba_version", lambda: "0.0.0")
    assert kernel_fingerprint() != base
