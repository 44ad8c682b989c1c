"""Exoskeleton torques (10) along measured human gait (paper §IV-C3, Fig. 4): the library of ``exo-gym normative``.

Reads Fukuchi et al. 2018 or Embry et al. 2018 data (:mod:`exo_gym.normative`) grouped by condition,
maps each stride into the model scaled to the subject, applies the shaping law with the given
parameters (the paper's Table III by default), and gives per condition the human and exoskeleton ankle
and knee torques over the gait cycle; :func:`write_csv` and :func:`write_figure` write normative.csv and
fig4.png (mean ± sd over the strides of each condition). The sd is the sample one (ddof 1,
:data:`exo_gym.stats.SD_DDOF`), as in the benchmark report.
"""

from __future__ import annotations

import csv
import json
import logging
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from .errors import ArgumentError
from .normative import GaitData, embry_trials, exo_torques, leg_torques, load_embry, load_fukuchi, model_trajectory
from .shaping import ShapingParams
from .stats import SD_DDOF, nan_mean_sd
from .strategies import TABLE_III, Strategy

__all__ = ["CSV_COLUMNS", "PARAMS", "Curves", "embry_groups", "fukuchi_groups", "strategy_params", "summary_lines",
           "torque_curves", "write_csv", "write_figure"]

#: The named parameter sets of :func:`strategy_params` (Table III's strategy-6 points).
PARAMS = ("table3-cmaes", "table3-bo")

_log = logging.getLogger(__name__)

#: The columns of ``normative.csv``: per condition and gait-cycle percent, each joint's mean and SD torque.
CSV_COLUMNS = ("condition", "percent", "n_strides") + tuple(
    f"{who}_{joint}_{stat}" for joint in ("ankle", "knee") for who in ("human", "exo") for stat in ("mean", "sd")
)

#: condition -> (percent of the gait cycle (n,), human torques (strides, n, 2), exoskeleton torques
#: (strides, n, 2)) [N m]; the last axis is (ankle, knee).
Curves = dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]


def strategy_params(spec: str, strategy: Strategy) -> np.ndarray:
    """The parameters named by ``spec``: one of :data:`PARAMS` (strategy 6 only) or a JSON file ``{name: value}``.

    :raises ArgumentError: ``spec`` is neither, or the file does not hold ``strategy``'s parameters
    """
    if spec in PARAMS:
        if strategy.name != "6":
            raise ArgumentError(f"--params {spec} are strategy-6 parameters; got --strategy {strategy.name}")
        return TABLE_III[spec.split("-")[1]]
    path = Path(spec)
    try:
        is_file = path.is_file()
    except (OSError, ValueError):  # a name too long, a NUL character
        is_file = False
    if not is_file:
        raise ArgumentError(f"--params must be {', '.join(PARAMS)} or a JSON file; {spec!r} is neither")
    try:
        values = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ArgumentError(f"--params {spec}: not a readable JSON file ({exc})") from None
    if not isinstance(values, dict):
        raise ArgumentError(f"--params {spec}: expected a JSON object {{name: value}}")
    try:
        return strategy.from_named(values)
    except (ValueError, TypeError) as exc:
        raise ArgumentError(f"--params {spec}: {exc}") from None


def _mass(masses: float | Mapping[str, float] | None, subject: str) -> float | None:
    return masses.get(subject) if isinstance(masses, Mapping) else masses


def fukuchi_groups(paths: Sequence[str | Path], masses: float | Mapping[str, float] | None,
                   leg_length: float | None) -> dict[str, list[GaitData]]:
    """The ``*ang.txt`` files among ``paths`` (files, or folders of them) by condition (``walkT05``).

    :raises ArgumentError: a path does not exist, or no file is found
    """
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(p.glob("*ang.txt"))
        elif p.is_file():
            files.append(p)
        else:
            raise ArgumentError(f"--path {p}: no such file or folder")
    if not files:
        raise ArgumentError(f"no *ang.txt files found in {', '.join(map(str, paths))}")
    groups: dict[str, list[GaitData]] = {}
    for f in files:
        m = re.match(r"^(WBDS\d+)(.*)ang\.txt$", f.name)
        subject, cond = (m.group(1), m.group(2)) if m else (f.stem, f.stem)
        try:
            data = load_fukuchi(f, mass=_mass(masses, subject), leg_length=leg_length)
        except OSError as exc:
            raise ArgumentError(f"--path {f}: cannot read it ({exc.strerror or exc})") from None
        _log.info("%s: subject %s, condition %s, %d strides", f.name, subject, cond, data.n_strides)
        groups.setdefault(cond, []).append(data)
    return groups


def embry_groups(path: str | Path, subject: str | None, trials: Sequence[str] | None,
                 masses: float | Mapping[str, float] | None, leg_length: float | None) -> dict[str, list[GaitData]]:
    """The trials (default all) of one subject (default the first) of an Embry InclineExperiment.mat, by trial.

    :raises ArgumentError: the subject is not in the file
    """
    try:
        catalogue = embry_trials(path)
    except OSError as exc:
        raise ArgumentError(f"--path {path}: cannot read it ({exc.strerror or exc})") from None
    subject = subject or min(catalogue)
    if subject not in catalogue:
        raise ArgumentError(f"--subject {subject!r} not in {path} (it has {sorted(catalogue)})")
    mass = _mass(masses, subject)
    return {t: [load_embry(path, subject, t, mass=mass, leg_length=leg_length)] for t in (trials or catalogue[subject])}


def torque_curves(groups: Mapping[str, Sequence[GaitData]], shaping: ShapingParams,
                  stride_time: float | None) -> Curves:
    """Human and exoskeleton ankle and knee torques [N m] along every stride of every condition."""
    curves: Curves = {}
    for cond, datas in groups.items():
        human, exo = [], []
        for data in datas:
            for stride in range(data.n_strides):
                traj = model_trajectory(data, stride=stride, stride_time=stride_time)
                u, _ = exo_torques(traj, shaping)
                exo.append(leg_torques(traj, u))
                human.append(leg_torques(traj, traj.tau_human))
        curves[cond] = (datas[0].percent, np.array(human), np.array(exo))
        _log.info("condition %s: torques along %d strides", cond, len(human))
    return curves


def write_csv(curves: Curves, path: Path) -> None:
    """normative.csv: per condition and percent, the strides and the mean and sd of each torque (:data:`CSV_COLUMNS`)."""
    rows = []
    for cond, (pc, H, E) in curves.items():
        for i, p in enumerate(pc):
            row = [cond, float(p), H.shape[0]]
            for j in range(2):
                for arr in (H, E):
                    col = arr[:, i, j]
                    ok = col[np.isfinite(col)]
                    row += [float(ok.mean()) if ok.size else "", float(ok.std(ddof=SD_DDOF)) if ok.size > 1 else ""]
            rows.append(row)
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        writer.writerows(rows)


def summary_lines(curves: Curves) -> list[str]:
    """Per condition: the peak exoskeleton and human torque of each joint and their correlation."""
    lines = []
    for cond, (pc, H, E) in curves.items():
        parts = []
        for j, joint in enumerate(("ankle", "knee")):
            h, e = nan_mean_sd(H[:, :, j])[0], nan_mean_sd(E[:, :, j])[0]
            ok = np.isfinite(h) & np.isfinite(e)
            corr = float(np.corrcoef(h[ok], e[ok])[0, 1]) if ok.sum() > 2 and np.std(h[ok]) > 0 else float("nan")
            peak_h = np.abs(h[np.isfinite(h)]).max() if np.isfinite(h).any() else float("nan")
            peak_e = np.abs(e[np.isfinite(e)]).max() if np.isfinite(e).any() else float("nan")
            parts.append(f"{joint}: exo peak {peak_e:.1f} N m, human peak {peak_h:.1f} N m, r = {corr:.2f}")
        lines.append(f"  {cond} ({H.shape[0]} strides): " + "; ".join(parts))
    return lines


def write_figure(curves: Curves, path: Path, label: str) -> None:
    """fig4.png: ankle and knee torque over the gait cycle, exoskeleton vs human, mean ± sd, one column per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(curves)
    fig, axes = plt.subplots(2, n, figsize=(3.2 * n + 1, 5.5), squeeze=False, sharex=True)
    for c, (cond, (pc, H, E)) in enumerate(curves.items()):
        for j, joint in enumerate(("ankle (+ dorsiflexion)", "knee (+ extension)")):
            ax = axes[j, c]
            for arr, color, name in ((H, "tab:red", "human"), (E, "tab:blue", "exoskeleton")):
                if not np.isfinite(arr[:, :, j]).any():
                    continue
                m, s = nan_mean_sd(arr[:, :, j])
                ax.plot(pc, m, color=color, label=name)
                ax.fill_between(pc, m - s, m + s, color=color, alpha=0.25)
            ax.axhline(0.0, color="k", lw=0.5)
            if j == 0:
                ax.set_title(cond, fontsize=9)
            if c == 0:
                ax.set_ylabel(f"{joint} [N m]")
            if j == 1:
                ax.set_xlabel("gait cycle [%]")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Exoskeleton torque (10) with {label} vs human joint moment (mean ± sd)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
