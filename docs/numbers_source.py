"""The one source of every figure the documentation quotes.

Two kinds of number, never typed into a page:

- **constants of the code** (model parameters, gains, default options, task counts): read from the
  package when the docs build (:func:`code_numbers`, :func:`write_generated`), so they follow the code;
- **measured figures** (how long the Quickstart lines take, what the quick benchmark printed): written
  to ``docs/_numbers.json`` by the command that measured them. ``.ci/run`` records them with
  ``python docs/numbers_source.py record KEY VALUE`` (and ``record-file KEY FILE`` for an output block);
- **findings of the shipped reference results** (:func:`reference_numbers`): computed from the files in
  ``agents/benchmark/reference_data/`` (made by ``exo-gym bench … && exo-gym reference build``), so a
  quoted finding changes only when a reference file does.

``tests/test_readme.py`` checks that every number quoted in ``README.md`` matches this file, and the
pages use MyST substitutions (``{{ key }}``) from :func:`substitutions`.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

DOCS = Path(__file__).resolve().parent
NUMBERS = DOCS / "_numbers.json"

#: What each measured key is and which command writes it (the docs say "not measured yet" without it).
MEASURED = {
    "quickstart_line1_s": "wall seconds of Quickstart line 1 in a fresh venv (.ci/run)",
    "quickstart_line2_s": "wall seconds of Quickstart line 2, the whole test suite (.ci/run)",
    "quickstart_tests": "pytest's closing line of Quickstart line 2 (.ci/run)",
    "quickstart_load": "the load average when .ci/run started (/proc/loadavg)",
    "quickstart_date": "the UTC date of that .ci/run",
    "quick_report": "what `exo-gym report results` printed after line 1 (.ci/run)",
}


def measured() -> dict[str, Any]:
    """The measured figures in ``docs/_numbers.json`` (an empty dict before the first record)."""
    if not NUMBERS.exists():
        return {}
    return json.loads(NUMBERS.read_text(encoding="utf-8"))


def record(key: str, value: Any) -> None:
    """Store one measured figure under ``key`` (one of :data:`MEASURED`)."""
    if key not in MEASURED:
        raise SystemExit(f"numbers_source: unknown key {key!r}; known: {', '.join(MEASURED)}")
    numbers = measured()
    numbers[key] = value
    NUMBERS.write_text(json.dumps(numbers, indent=2, sort_keys=True, ensure_ascii=False) + "\n", encoding="utf-8")


def _g(x: float) -> str:
    return f"{x:g}"


def code_numbers() -> dict[str, str]:
    """Constants read from the package, formatted as the pages print them."""
    from exo_gym import BipedParams, SimOptions, trial, trial_config
    from exo_gym.measurement import MAX_NOISE, MeasurementModel
    from exo_gym.strategies import STRATEGIES, get_strategy
    from exo_gym.tasks import HELD_OUT_FRACTION, KINDS, suite

    p = BipedParams()
    o = SimOptions()
    m = MeasurementModel()
    numbers = {
        "total_mass": _g(round(p.total_mass, 6)),
        "leg_length": _g(round(p.leg_length, 6)),
        "slope": _g(p.slope),
        "lf": _g(p.lf),
        "t_max": _g(o.t_max),
        "knee_max": _g(o.knee_max),
        "rtol": _g(o.rtol),
        "env_u_max": _g(trial_config.SATURATION),
        "settle_tol": _g(trial.SETTLE_TOL),
        "fixed_point_tol": _g(trial.FIXED_POINT_TOL),
        "krylov_tol": _g(trial.KRYLOV_TOL),
        "max_newton": _g(trial.MAX_NEWTON),
        "max_steps": _g(trial_config.MAX_STEPS),
        "max_noise": _g(MAX_NOISE),
        "tau": _g(m.tau),
        "breath_period": _g(m.breath_period),
        "breath_noise": _g(m.breath_noise),
        "stride_noise": _g(m.stride_noise),
        "settle_time": _g(m.settle_time),
        "held_out_pct": _g(100 * HELD_OUT_FRACTION),
        "n_strategies": str(len(STRATEGIES)),
        "dim_s6": str(get_strategy(6).dim),
    }
    for name in (*KINDS, "all"):  # the shipped suites
        numbers[f"n_tasks_{name}"] = str(len(suite(name)))
    return numbers


def _points(x: float) -> str:
    return f"{100 * x:+.1f}"


def reference_numbers() -> dict[str, str]:
    """Findings computed from the shipped reference files, keyed ``<track>_<preset>_<what>``.

    Optimisers (per file): :func:`optimiser_numbers`. Transfer: :func:`transfer_numbers`. Human-in-the-loop
    (per file): ``runs``, ``seeds``, ``strategies`` (how many), ``minutes`` (experiment time per
    run), and the winner's curse of each run's final choice (the feasible trial of best measured reduction):
    ``curse`` = mean of measured − true reduction [points] over the runs, ``curse_low`` / ``curse_high`` its 95 %
    bootstrap interval (:func:`agents.benchmark.statistics.bootstrap_ci`, BCa, seed 0).
    """
    from agents.benchmark.reference import load_reference, shipped
    from agents.benchmark.statistics import bootstrap_ci

    out: dict[str, str] = {}
    for path in shipped():
        ref = load_reference(path)
        key = f"{ref['track']}_{ref['preset']}".replace("-", "_")
        if ref["track"] == "hil":
            runs = ref["runs"]
            gap = [r["measured"][-1] - r["true"][-1] for r in runs]
            ci = bootstrap_ci(gap, "mean")
            out.update({f"{key}_runs": str(len(runs)), f"{key}_seeds": str(len({r["seed"] for r in runs})),
                        f"{key}_strategies": str(len({r["strategy"] for r in runs})),
                        f"{key}_minutes": _g(float(ref["config"]["minutes"])),
                        f"{key}_curse": _points(ci.estimate), f"{key}_curse_low": _points(ci.low),
                        f"{key}_curse_high": _points(ci.high)})
        elif ref["track"] == "transfer":
            out.update(transfer_numbers(ref, key))
        elif ref["track"] == "optimisers":
            out.update(optimiser_numbers(ref, key))
    return out


#: A verdict of A against B as the words between A and B in a sentence (the ``_relation`` keys).
RELATION = {"better": "better than", "worse": "worse than", "indistinguishable": "indistinguishable from"}


def optimiser_numbers(ref: dict[str, Any], key: str) -> dict[str, str]:
    """The optimiser track's findings of one reference file, keyed ``<key>_<what>``.

    Each run's ``final``: the torque reduction of its best feasible trial [fraction; 0 when none was].
    ``runs``, ``seeds``, ``strategies``, ``agents`` (counts), ``budget`` (trials per run); ``best_strategy`` and
    ``best_agent``, the pair of highest mean final reduction, ``best`` that mean [%] with ``best_low`` /
    ``best_high`` (95 % bootstrap interval over its seeds); ``top`` and ``second`` the agents of highest mean
    over every strategy and seed.

    Two paired comparisons of final reductions, each keyed ``<name>`` (A − B, mean difference [points]),
    ``<name>_low`` / ``_high`` (its interval), ``_p`` (Wilcoxon's p), ``_wins`` (pairs where A is higher),
    ``_pairs`` (how many), ``_verdict`` (the transfer report's rule, :func:`agents.benchmark.transfer_stats.verdict`)
    and ``_relation`` (its words, :data:`RELATION`): ``top_vs_second`` over the (strategy, seed) pairs, and
    ``best_vs_next``, ``best_agent`` against ``best_next`` (the next agent on ``best_strategy``) over its seeds.
    """
    from agents.benchmark.statistics import bootstrap_ci, paired_comparison
    from agents.benchmark.transfer_stats import verdict as verdict_of

    def compare(name: str, a: dict[Any, float], b: dict[Any, float]) -> dict[str, str]:
        paired = paired_comparison(a, b)
        diff, verdict = paired.difference, verdict_of(paired, paired.p_value)
        return {name: _points(diff.estimate), f"{name}_low": _points(diff.low), f"{name}_high": _points(diff.high),
                f"{name}_p": f"{paired.p_value:.2g}", f"{name}_wins": str(paired.wins),
                f"{name}_pairs": str(paired.n_pairs), f"{name}_verdict": verdict, f"{name}_relation": RELATION[verdict]}

    runs = ref["runs"]
    final: dict[str, dict[tuple[str, int], float]] = {}
    for r in runs:
        final.setdefault(r["agent"], {})[(r["strategy"], r["seed"])] = float(r["final"])

    def mean(agent: str, strategy: str | None = None) -> float:
        values = [v for (s, _), v in final[agent].items() if strategy in (None, s)]
        return sum(values) / len(values)

    (strategy, agent) = max(((s, a) for a in final for s in {s for s, _ in final[a]}),
                            key=lambda c: (mean(c[1], c[0]), c))
    best = bootstrap_ci([v for (s, _), v in final[agent].items() if s == strategy], "mean")
    ranked = sorted(final, key=lambda a: (-mean(a), a))
    out = {"runs": str(len(runs)), "seeds": str(len({r["seed"] for r in runs})),
           "strategies": str(len({r["strategy"] for r in runs})), "agents": str(len(final)),
           "budget": str(ref["config"]["budget"]), "best_strategy": strategy, "best_agent": agent,
           "best": f"{100 * best.estimate:.1f}", "best_low": f"{100 * best.low:.1f}",
           "best_high": f"{100 * best.high:.1f}", "top": ranked[0]}
    if len(ranked) > 1:
        out.update({"second": ranked[1], **compare("top_vs_second", final[ranked[0]], final[ranked[1]])})
        others = [a for a in final if a != agent and any(s == strategy for s, _ in final[a])]
        nxt = max(others, key=lambda a: (mean(a, strategy), a))
        on = {k: v for k, v in final[agent].items() if k[0] == strategy}
        out.update({"best_next": nxt, **compare("best_vs_next", on, {k: final[nxt][k] for k in on})})
    return {f"{key}_{k}": v for k, v in out.items()}


def transfer_numbers(ref: dict[str, Any], key: str) -> dict[str, str]:
    """The transfer findings of one reference file (its first strategy), keyed ``<key>_<what>``.

    ``train``, ``held_out``, ``seeds`` (counts), ``pairs`` (held-out task x seed); ``oracle`` (the held-out tasks'
    own optimum, mean reduction [%]), ``oneset`` (the mean criterion's one set: mean regret [points] below the
    optimum), ``best`` (the method of lowest mean regret, not the optimum) and ``best_regret``, each with ``_low`` /
    ``_high`` (95 % bootstrap interval over the pairs); ``best_vs_oneset`` the paired difference of effective
    reduction [points] of ``best`` minus one set with its interval and ``best_verdict``
    (:func:`agents.benchmark.transfer_stats.strategy_statistics`: better, worse or indistinguishable) and
    ``best_relation`` its words (:data:`RELATION`); ``oneset_reduction`` the one set's own effective reduction
    [%]; ``passive_verdict`` / ``_relation`` and ``oracle_verdict`` / ``_relation``: passive walking and the
    per-task optimum against the one set; ``learned`` the contextual agent (of the config's ``context_agents``)
    of lowest mean regret, with ``learned_regret``, ``learned_vs_oneset`` and ``learned_verdict`` / ``_relation``
    as for ``best``, ``learned_n`` the contextual agents run and ``learned_better_n`` how many beat the one set.
    """
    from agents.benchmark.transfer_stats import ORACLE, PASSIVE, strategy_statistics

    strategy = min({r["strategy"] for r in ref["oracles"]}, key=lambda s: (len(s), s))
    optimum = {(r["task"], r["seed"]): r["optimum"] for r in ref["oracles"]
               if r["held_out"] and r["strategy"] == strategy}
    walks: dict[str, dict[tuple[str, int], tuple[float, bool]]] = {
        ORACLE: {k: (v, True) for k, v in optimum.items()}, PASSIVE: {k: (0.0, True) for k in optimum}}
    for r in ref["zero_shot"]:
        if r["strategy"] == strategy:
            walks.setdefault(r["method"], {})[(r["task"], r["seed"])] = (r["reduction"], r["feasible"])
    trials = {r["method"]: float(r["trials"]) for r in ref["learning"] if r["strategy"] == strategy}
    st = strategy_statistics(strategy, optimum, walks, trials, "oneset-mean")
    best = min((m for m in st.headlines if m not in (ORACLE, PASSIVE) and not m.startswith("oneset")),
               key=lambda m: (st.headlines[m].regret.estimate, m))
    diff = st.comparison(best)
    passive, oracle = st.comparison(PASSIVE).verdict, st.comparison(ORACLE).verdict
    out = {"train": str(len(ref["train"])), "held_out": str(len(ref["held_out"])),
           "seeds": str(len({seed for _, seed in optimum})), "pairs": str(len(optimum)), "best": best,
           "best_verdict": diff.verdict, "best_relation": RELATION[diff.verdict],
           "passive_verdict": passive, "passive_relation": RELATION[passive],
           "oracle_verdict": oracle, "oracle_relation": RELATION[oracle]}
    intervals = [("oracle", st.headlines[ORACLE].reduction, 100), ("oneset", st.headlines["oneset-mean"].regret, 1),
                 ("oneset_reduction", st.headlines["oneset-mean"].reduction, 100),
                 ("best_regret", st.headlines[best].regret, 1), ("best_vs_oneset", diff.paired.difference, 1)]
    learned = [m for m in ref["config"].get("context_agents") or () if m in st.headlines]
    if learned:
        top = min(learned, key=lambda m: (st.headlines[m].regret.estimate, m))
        vs = st.comparison(top)
        out.update({"learned": top, "learned_verdict": vs.verdict, "learned_relation": RELATION[vs.verdict],
                    "learned_n": str(len(learned)),
                    "learned_better_n": str(sum(st.comparison(m).verdict == "better" for m in learned))})
        intervals += [("learned_regret", st.headlines[top].regret, 1), ("learned_vs_oneset", vs.paired.difference, 1)]
    for name, iv, scale in intervals:
        out.update({name: f"{scale * iv.estimate:.1f}", f"{name}_low": f"{scale * iv.low:.1f}",
                    f"{name}_high": f"{scale * iv.high:.1f}"})
    return {f"{key}_{k}": v for k, v in out.items()}


def quoted() -> dict[str, Any]:
    """Every figure the README may quote by key: the measured ones and the reference results' findings."""
    return {**measured(), **reference_numbers()}


def substitutions() -> dict[str, str]:
    """Every ``{{ key }}`` of the pages: the code's constants and the measured figures (or "not measured
    yet" for a figure no command has recorded)."""
    subs = {**code_numbers(), **reference_numbers()}
    numbers = measured()
    for key in MEASURED:
        value = numbers.get(key)
        subs[key] = "not measured yet" if value is None else str(value)
        if key.endswith("_s"):  # with its unit, or the words alone
            subs[key[:-2]] = "not measured yet" if value is None else f"{value} s"
    return subs


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def write_generated(folder: Path) -> None:
    """Write the tables the pages include (``{include}``) from the code: bodies, human gains, strategies,
    suites, and the quick benchmark's recorded output."""
    import numpy as np

    from exo_gym import JOINTS, BipedParams, HumanGains
    from exo_gym.strategies import STRATEGIES
    from exo_gym.tasks import KINDS, suite

    folder.mkdir(parents=True, exist_ok=True)
    p = BipedParams()
    bodies = [
        ["stance foot, swing foot", f"{p.foot_mass:g} kg", f"heel→ankle `la` = {p.la:g} m, heel→toe `lf` = {p.lf:g} m",
         f"{p.foot_inertia:g}"],
        ["shank (each)", f"{p.shank_mass:g} kg", f"`ls` = {p.ls:g} m", f"{p.shank_inertia:g} kg·m²"],
        ["thigh (each)", f"{p.thigh_mass:g} kg", f"`lt` = {p.lt:g} m", f"{p.thigh_inertia:g} kg·m²"],
        ["hip / upper body (point mass)", f"{p.hip_mass:g} kg", "—", "0"],
    ]
    _write(folder / "bodies.md", _table(["body", "mass", "length", "inertia about its COM"], bodies))

    def gains_rows(g: HumanGains, phase: int) -> list[list[str]]:
        kp, kd, sp = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (g.kp, g.kd, g.setpoint))
        return [[j, f"{kp[phase % len(kp)][i]:g}", f"{kd[phase % len(kd)][i]:g}", f"{sp[phase % len(sp)][i]:g}"]
                for i, j in enumerate(JOINTS)]

    _write(folder / "gains.md", _table(["joint", "Kp [N·m/rad]", "Kd [N·m·s/rad]", "set-point θ̄ [rad]"],
                                        gains_rows(HumanGains(), 0)))
    strategies = []
    for key, s in STRATEGIES.items():
        names = ", ".join(f"`{n}`" for n in s.names[:6]) + (", …" if len(s.names) > 6 else "")
        strategies.append([str(key), str(s.dim), names or "(none: fixed, hand-tuned)"])
    _write(folder / "strategies.md", _table(["strategy", "parameters", "names"], strategies))
    suites = [[f"`{name}`", str(len(suite(name))), str(len(suite(name, "held-out")))] for name in (*KINDS, "all")]
    _write(folder / "suites.md", _table(["suite", "tasks", "held out"], suites))
    report = measured().get("quick_report")
    _write(folder / "quick_report.txt", report if report else "(not measured yet: run .ci/run)\n")


def _write(path: Path, text: str) -> None:
    if not path.exists() or path.read_text(encoding="utf-8") != text:  # unchanged files keep Sphinx's cache
        path.write_text(text, encoding="utf-8")


NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")

#: A figure the README quotes: its value (a number, a name in backticks, or a verdict's words in italics), then
#: ``<!-- number: KEY -->`` naming its key in :func:`quoted`.
MARKED = re.compile(r"([-+]?\d(?:[\d.:eE-]*\d)?|`[\w-]+`|\*[a-z][a-z ]*[a-z]\*)<!-- number: (\w+) -->")
#: The quotes a marked value may wear (stripped before it is compared with its source, kept when rewritten).
QUOTES = "`*"
#: The README's block of the quick benchmark's output (the recorded ``quick_report``).
OUTPUT_BLOCK = re.compile(r"(In the last CI run it printed:\n\n```text\n)(.*?)(```)", re.DOTALL)


def update_readme(path: Path) -> bool:
    """Rewrite the README's quoted figures and output block from :func:`quoted` (after ``.ci/run`` recorded
    them); returns whether the file changed. A quoted key that nothing recorded is left as it is."""
    numbers = quoted()
    text = path.read_text(encoding="utf-8")
    def value(m: re.Match[str]) -> str:
        if m.group(2) not in numbers:
            return m.group(0)
        quote = m.group(1)[0] if m.group(1)[0] in QUOTES else ""
        return f"{quote}{numbers[m.group(2)]}{quote}<!-- number: {m.group(2)} -->"

    new = MARKED.sub(value, text)
    if "quick_report" in numbers:
        new = OUTPUT_BLOCK.sub(lambda m: m.group(1) + numbers["quick_report"] + m.group(3), new)
    if new != text:
        path.write_text(new, encoding="utf-8")
    return new != text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="action", required=True)
    r = sub.add_parser("record", help="store one measured figure")
    r.add_argument("key", choices=sorted(MEASURED))
    r.add_argument("value")
    f = sub.add_parser("record-file", help="store a file's text (an output block) as one figure")
    f.add_argument("key", choices=sorted(MEASURED))
    f.add_argument("file", type=Path)
    sub.add_parser("show", help="print the measured figures")
    u = sub.add_parser("readme", help="rewrite README.md's quoted figures and output block from the recorded ones")
    u.add_argument("file", type=Path, nargs="?", default=DOCS.parent / "README.md")
    args = parser.parse_args(argv)
    if args.action == "record":
        value: Any = args.value
        if NUMBER.fullmatch(value):
            value = float(value) if any(c in value for c in ".e") else int(value)
        record(args.key, value)
    elif args.action == "record-file":
        record(args.key, args.file.read_text(encoding="utf-8"))
    elif args.action == "readme":
        print(f"{args.file}: {'updated' if update_readme(args.file) else 'already current'}")
    else:
        json.dump(measured(), sys.stdout, indent=2, ensure_ascii=False)
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
