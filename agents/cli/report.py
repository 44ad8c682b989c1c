"""``exo-gym report DIR``: the report of every track a results folder holds, and its summary printed.

Optimiser runs: DIR/report.md with PNG figures (Fig. 2, Table III, Fig. 3, convergence, normalised score,
rank-sum tests, time); hil runs: DIR/hil.md (reduction against experiment minutes, measured against true
reduction, minutes to shares of r*, paired comparisons); transfer units: DIR/transfer.md with its heat maps. The
store is only read, so it may be on a read-only folder or filesystem (then write the report elsewhere
with --report-out).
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


def write_reports(directory: str, out: str | None, targets: Sequence[float]) -> int:
    """Write every report the folder's store calls for into ``out`` (default ``directory``), print each path
    and summary; returns the exit status."""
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
            print(f"report: {write_transfer_report(directory, folder)}")
            print("\n".join(transfer_headline(load_transfer(directory))))
        if hil:
            print(f"report: {write_hil_report(directory, folder)}")
            print("\n".join(hil_headline(load_hil(directory))))
        if cells or not (transfer or hil):
            path = write_report(directory, targets=targets, out=folder)
            tables = load_tables(directory)
            print(f"report: {path}")
            print("\n".join(headline(run_table(tables.trials))))
            print(idle_line(store_idle(tables.invocations, tables.spans)))
    except EmptyStoreError:
        if not (transfer or hil):
            raise
    except OSError as exc:
        if isinstance(exc, StoreError):
            raise
        print(f"exo-gym report: error: cannot write the report into {folder}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    return 0


def run(args: argparse.Namespace) -> int:
    """Write the reports; returns the exit status."""
    return write_reports(str(args.dir), None if args.report_out is None else str(args.report_out), args.targets)
