"""Run the examples as scripts, one after the other in one fresh process (each in a process of its own would
pay the same imports, torch's and the kernels', again)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: Every example script (``examples/_*.py`` are their shared helpers, not examples).
EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("[!_]*.py"))

#: Runs each example of ``argv[1]`` (JSON ``[[path, args], ...]``) as ``python path args`` does (``__main__``,
#: its folder first on ``sys.path``, its ``sys.argv``), one after the other in this one process, and writes
#: each one's exit status, stdout and traceback to the JSON file ``argv[2]``.
RUNNER = """
import contextlib, io, json, os, runpy, sys, traceback
results, (todo, out) = {}, (json.loads(sys.argv[1]), sys.argv[2])
for path, args in todo:
    buf, rc, err = io.StringIO(), 0, ""
    sys.argv, sys.path[0] = [path, *args], os.path.dirname(path)
    try:
        with contextlib.redirect_stdout(buf):
            runpy.run_path(path, run_name="__main__")
    except SystemExit as exc:
        rc, err = (exc.code, "") if exc.code is None or isinstance(exc.code, int) else (1, str(exc.code))
    except BaseException:
        rc, err = 1, traceback.format_exc()
    results[os.path.basename(path)] = {"rc": rc or 0, "stdout": buf.getvalue(), "error": err}
with open(out, "w") as f:
    json.dump(results, f)
"""


def run_examples(todo: Sequence[tuple[Path, Sequence[str]]], out: Path) -> dict[str, dict[str, Any]]:
    """``{script name: {"rc", "stdout", "error"}}`` of each ``(script, args)`` of ``todo``, run by :data:`RUNNER`
    in one fresh process; ``out`` is the JSON file it writes."""
    scripts = json.dumps([[str(path), list(args)] for path, args in todo])
    proc = subprocess.run([sys.executable, "-c", RUNNER, scripts, str(out)], capture_output=True, text=True,
                          timeout=1200, check=False)
    assert proc.returncode == 0, proc.stderr[-4000:]
    results = json.loads(out.read_text(encoding="utf-8"))
    assert sorted(results) == sorted(path.name for path, _ in todo), sorted(results)
    return results
