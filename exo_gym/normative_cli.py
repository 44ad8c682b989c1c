"""exo-gym normative: exoskeleton torques (10) along measured human gait (paper §IV-C3, Fig. 4).

Reads Fukuchi et al. 2018 or Embry et al. 2018 data (:mod:`exo_gym.normative`), maps each stride into
the model scaled to the subject, applies the shaping law with the given strategy-6 parameters (the
paper's Table III by default), and writes fig4.png (ankle and knee torque over the gait cycle,
exoskeleton vs human, mean ± sd over the strides of each condition) and normative.csv. The sd is the
sample one (ddof 1, :data:`exo_gym.stats.SD_DDOF`), as in the benchmark report.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
from pathlib import Path

import numpy as np

from .normative import (
    GaitData,
    embry_trials,
    exo_torques,
    leg_torques,
    load_embry,
    load_fukuchi,
    model_trajectory,
)
from .stats import SD_DDOF, nan_mean_sd
from .strategies import TABLE_III, get_strategy

__all__ = ["CSV_COLUMNS", "HELP", "add_arguments", "run"]

#: The subcommand's one-line help (``exo-gym --help``).
HELP = "exoskeleton torques along normative gait data (Fig. 4)"

CSV_COLUMNS = ("condition", "percent", "n_strides") + tuple(
    f"{who}_{joint}_{stat}" for joint in ("ankle", "knee") for who in ("human", "exo") for stat in ("mean", "sd")
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym normative``; sets ``func`` to :func:`run`."""
    p.add_argument("--format", required=True, choices=("fukuchi", "embry"), help="the dataset's format")
    p.add_argument("--path", required=True, nargs="+",
                   help="fukuchi: *ang.txt files or folders of them; embry: InclineExperiment.mat")
    p.add_argument("--params", default="table3-cmaes",
                   help="table3-cmaes (default), table3-bo, or a JSON file {name: value} of the strategy's parameters")
    p.add_argument("--strategy", default="6", help="the strategy the parameters belong to (default 6)")
    p.add_argument("--mass", default=None,
                   help="subject mass [kg]: one number, or ID=kg pairs separated by commas (fukuchi: needed for the "
                        "human moments, which the files give per kg)")
    p.add_argument("--leg-length", type=float, default=None, help="subject leg length [m] (scales the model)")
    p.add_argument("--stride-time", type=float, default=None,
                   help="stride duration [s] (fukuchi: required, the files have none; embry: from the data)")
    p.add_argument("--subject", default=None, help="embry: subject (default the first)")
    p.add_argument("--trial", nargs="*", default=None, help="embry: trials, e.g. s1i10 s1x2i0 s0x8d10 (default all)")
    p.add_argument("--out", default="normative", help="output folder (default ./normative)")
    p.set_defaults(func=run)


def _params(arg: str, strategy) -> np.ndarray:
    if arg in ("table3-cmaes", "table3-bo"):
        if strategy.name != "6":
            raise SystemExit(f"--params {arg} are strategy-6 parameters; got --strategy {strategy.name}")
        return TABLE_III[arg.split("-")[1]]
    path = Path(arg)
    if not path.is_file():
        raise SystemExit(f"--params must be table3-cmaes, table3-bo or a JSON file; {arg!r} is neither")
    try:
        values = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise SystemExit(f"--params {arg}: not valid JSON ({exc})") from exc
    try:
        return strategy.from_named(values)
    except ValueError as exc:
        raise SystemExit(f"--params {arg}: {exc}") from exc


def _masses(arg: str | None) -> dict[str, float] | float | None:
    if arg is None:
        return None
    try:
        return float(arg)
    except ValueError:
        pass
    out = {}
    for pair in arg.split(","):
        key, _, value = pair.partition("=")
        try:
            out[key.strip()] = float(value)
        except ValueError as exc:
            raise SystemExit(f"--mass must be a number or ID=kg pairs, got {arg!r}") from exc
    return out


def _fukuchi(paths: list[str], masses, leg_length: float | None) -> dict[str, list[GaitData]]:
    files: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            files += sorted(p.glob("*ang.txt"))
        elif p.is_file():
            files.append(p)
        else:
            raise SystemExit(f"--path {p}: no such file or folder")
    if not files:
        raise SystemExit(f"no *ang.txt files found in {paths}")
    groups: dict[str, list[GaitData]] = {}
    for f in files:
        m = re.match(r"^(WBDS\d+)(.*)ang\.txt$", f.name)
        subject, cond = (m.group(1), m.group(2)) if m else (f.stem, f.stem)
        mass = masses.get(subject) if isinstance(masses, dict) else masses
        groups.setdefault(cond, []).append(load_fukuchi(f, mass=mass, leg_length=leg_length))
    return groups


def _embry(path: str, subject: str | None, trials: list[str] | None, masses, leg_length) -> dict[str, list[GaitData]]:
    catalogue = embry_trials(path)
    subject = subject or min(catalogue)
    if subject not in catalogue:
        raise SystemExit(f"--subject {subject!r} not in {path} (it has {sorted(catalogue)})")
    mass = masses.get(subject) if isinstance(masses, dict) else masses
    return {t: [load_embry(path, subject, t, mass=mass, leg_length=leg_length)] for t in (trials or catalogue[subject])}


def run(args: argparse.Namespace) -> int:
    """The subcommand: returns the exit status."""
    strategy = get_strategy(args.strategy)
    shaping = strategy.to_shaping(_params(args.params, strategy))
    masses = _masses(args.mass)
    if args.format == "fukuchi":
        if args.stride_time is None:
            raise SystemExit("fukuchi files have no stride time: pass --stride-time [s] (about 1.1 s at 1.2 m/s)")
        groups = _fukuchi(args.path, masses, args.leg_length)
    else:
        if len(args.path) != 1:
            raise SystemExit("embry: --path takes the one InclineExperiment.mat file")
        groups = _embry(args.path[0], args.subject, args.trial, masses, args.leg_length)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    curves = {}
    for cond, datas in groups.items():
        human, exo = [], []
        for data in datas:
            for stride in range(data.n_strides):
                traj = model_trajectory(data, stride=stride, stride_time=args.stride_time)
                u, _ = exo_torques(traj, shaping)
                exo.append(leg_torques(traj, u))
                human.append(leg_torques(traj, traj.tau_human))
        pc = datas[0].percent
        H, E = np.array(human), np.array(exo)
        curves[cond] = (pc, H, E)
        for i, p in enumerate(pc):
            row = [cond, float(p), H.shape[0]]
            for j in range(2):
                for arr in (H, E):
                    col = arr[:, i, j]
                    ok = col[np.isfinite(col)]
                    row += [float(ok.mean()) if ok.size else "", float(ok.std(ddof=SD_DDOF)) if ok.size > 1 else ""]
            rows.append(row)
    with open(out / "normative.csv", "w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(CSV_COLUMNS)
        writer.writerows(rows)
    _figure(curves, out / "fig4.png", args.params)
    print(f"strategy {strategy.name} at {args.params}; {len(groups)} conditions -> {out / 'fig4.png'}, {out / 'normative.csv'}")
    for cond, (pc, H, E) in curves.items():
        parts = []
        for j, joint in enumerate(("ankle", "knee")):
            h, e = nan_mean_sd(H[:, :, j])[0], nan_mean_sd(E[:, :, j])[0]
            ok = np.isfinite(h) & np.isfinite(e)
            corr = float(np.corrcoef(h[ok], e[ok])[0, 1]) if ok.sum() > 2 and np.std(h[ok]) > 0 else float("nan")
            peak_h = np.abs(h[np.isfinite(h)]).max() if np.isfinite(h).any() else float("nan")
            peak_e = np.abs(e[np.isfinite(e)]).max() if np.isfinite(e).any() else float("nan")
            parts.append(f"{joint}: exo peak {peak_e:.1f} N m, human peak {peak_h:.1f} N m, r = {corr:.2f}")
        print(f"  {cond} ({H.shape[0]} strides): " + "; ".join(parts))
    return 0


def _figure(curves, path: Path, label: str) -> None:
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
