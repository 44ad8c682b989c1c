"""``exo-gym report DIR``: the report of every track a results folder holds, and its summary printed.

Optimiser runs: DIR/report.md with PNG figures (Fig. 2, Table III, Fig. 3, convergence, normalised score,
rank-sum tests, time); hil runs: DIR/hil.md (reduction against experiment minutes, measured against true
reduction, minutes to shares of r*, paired comparisons); transfer units: DIR/transfer.md with its heat maps. The
store is only read, so it may be on a read-only folder or filesystem (then write the report elsewhere
with --report-out).

Each track's report ends with the section "Beside the reference results": DIR's runs beside the shipped reference
results of the same track and preset (``exo-gym reference list``; or --reference FILE), with bootstrap
intervals and a paired comparison against the best reference agent, when DIR's settings are comparable
(same env, budget, strategies; seeds may differ); otherwise one line says which setting differs.
--reference none leaves the section out.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from . import args as cli_args

NAME = "report"
HELP = "write DIR's reports (report.md, hil.md, transfer.md) and print their summary"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym report``."""
    parser.add_argument("dir", type=cli_args.existing_path, help="a results folder written by exo-gym bench")
    parser.add_argument("--targets", type=cli_args.fraction_list, default=(0.05, 0.1, 0.2, 0.3),
                        help="torque reductions of the fixed-target table (fractions in (0, 1], comma-separated)")
    parser.add_argument("--report-out", type=cli_args.out_folder, default=None, metavar="FOLDER",
                        help="write the report and its figures into FOLDER instead of DIR (created)")
    parser.add_argument("--reference", type=_reference_arg, default="shipped", metavar="FILE|none",
                        help="the reference file to place DIR beside: the shipped one of DIR's track and preset, a "
                             "reference FILE, or none")


def _reference_arg(text: str) -> str | Path:
    """``--reference``'s value: ``shipped``, ``none`` or an existing file."""
    return text if text in ("shipped", "none") else cli_args.existing_file(text)


def _writable(folder: Path, given: bool) -> None:
    """Create ``folder`` and check that a file can be written into it.

    :raises ReportFolderError: it cannot (the message says why, and suggests --report-out)
    """
    from agents.benchmark.report import ReportFolderError

    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / ".exo-gym-write-test"
        probe.touch()
        probe.unlink()
    except OSError as exc:
        hint = "" if given else "; pass --report-out FOLDER to write it elsewhere"
        raise ReportFolderError(f"cannot write the report into {folder}: {exc.strerror or exc}{hint}") from None


def write_reports(directory: str, out: str | None, targets: Sequence[float],
                  reference: str | Path = "shipped") -> int:
    """Write every report the folder's store calls for into ``out`` (default ``directory``), print each path
    and summary, and place the folder beside ``reference`` (:func:`place`); returns the exit status."""
    from agents.benchmark.analysis import load_tables, run_table
    from agents.benchmark.hil_report import hil_headline, write_hil_report
    from agents.benchmark.hil_results import load_hil
    from agents.benchmark.report import EmptyStoreError, headline, write_report
    from agents.benchmark.store import Store, StoreError
    from agents.benchmark.timing import idle_line, store_idle
    from agents.benchmark.transfer_report import load_transfer, transfer_headline, write_transfer_report

    with Store(directory, create=False, read_only=True) as store:  # checked whole, never written
        transfer, hil = store.has_units("transfer"), store.has_units("hil")
        cells = any(c["track"] != "hil" for c in store.cells())
    folder = Path(out if out is not None else directory)
    _writable(folder, out is not None)
    try:
        if transfer:
            path = write_transfer_report(directory, folder)
            print(f"report: {path}")
            print("\n".join(transfer_headline(load_transfer(directory))))
            place(directory, "transfer", path, reference)
        if hil:
            path = write_hil_report(directory, folder)
            print(f"report: {path}")
            print("\n".join(hil_headline(load_hil(directory))))
            place(directory, "hil", path, reference)
        if cells or not (transfer or hil):
            path = write_report(directory, targets=targets, out=folder)
            tables = load_tables(directory)
            print(f"report: {path}")
            print("\n".join(headline(run_table(tables.trials))))
            print(idle_line(store_idle(tables.invocations, tables.spans)))
            if cells:
                place(directory, "optimisers", path, reference)
    except EmptyStoreError:
        if not (transfer or hil):
            raise
    except OSError as exc:
        if isinstance(exc, StoreError):
            raise
        print(f"exo-gym report: error: cannot write the report into {folder}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


def place(directory: str, track: str, report: Path, reference: str | Path) -> None:
    """Append the section "Beside the reference results" of ``track`` to ``report`` and print one line saying
    what it placed the folder beside (or why not). ``reference``: ``shipped`` (the shipped file of the
    folder's track and preset, if any), ``none``, or a reference file (used for its own track only)."""
    from agents.benchmark.reference import (
        NoInvocationError,
        find_reference,
        load_reference,
        section_beside,
        shipped,
        summarise,
    )

    if reference == "none":
        return
    try:
        here = summarise(directory, track)
    except NoInvocationError as exc:
        print(f"reference: not placed beside a reference: {exc}")
        return
    if reference == "shipped":
        preset = here["preset"]
        path = find_reference(track, preset)
        if path is None:
            names = ", ".join(p.name for p in shipped()) or "none"
            print(f"reference: none shipped for the {track} track's preset {preset} (shipped: {names}); "
                  "--reference FILE names one")
            return
    else:
        path = Path(reference)
    ref = load_reference(path)
    if ref["track"] != track:
        print(f"reference: {path.name} is of the {ref['track']} track, not of this report's {track} track: not placed")
        return
    section = section_beside(here, ref, name=path.name)
    with open(report, "a", encoding="utf-8") as f:
        f.write("\n".join(section) + "\n")
    print(f"reference: {section[1].strip()}" if section[1].startswith("Not comparable")
          else f"reference: {track} placed beside {path.name} ({report.name}, \"Beside the reference results\")")


def run(args: argparse.Namespace) -> int:
    """Write the reports; returns the exit status."""
    return write_reports(str(args.dir), None if args.report_out is None else str(args.report_out), args.targets,
                         args.reference)
