"""``exo-gym reference``: the reference results that ship with the package.

``exo-gym reference list`` shows the shipped files (track, preset, format version, exo_gym version, commit,
size); ``exo-gym reference build DIR`` reduces the finished results folder DIR (one track's bench) to a
reference file, by default the shipped one of its track and preset (a maintainer's command, in a source
checkout). ``exo-gym report DIR`` places a results folder beside the reference of its track and preset.
"""

from __future__ import annotations

import argparse
from types import SimpleNamespace

from . import args as cli_args

NAME = "reference"
HELP = "the shipped reference results: list, build (a reference file from a results folder)"


#: The sub-commands: name, one-line help, description.
_SUB_COMMANDS = {
    "list": ("the shipped reference files: track, preset, versions, commit, size",
             ("The reference files shipped in agents/benchmark/reference_data/: track, preset, format version, "
             "exo_gym version, commit, size.")),
    "build": ("a reference file from a finished results folder",
              ("Reduce the finished bench in DIR to a reference file: per-run summaries, the bench's config and "
              "command, versions, commit, machine, wall time.")),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The ``list`` and ``build`` sub-commands."""
    from . import command_parser

    sub = parser.add_subparsers(title="sub-commands", metavar="{list,build}", dest="reference_command")
    sub.required = True
    parsers = {}
    for name, (help_text, description) in _SUB_COMMANDS.items():
        parsers[name] = command_parser(sub, SimpleNamespace(NAME=name, HELP=help_text, __doc__=description))
    parsers["list"].set_defaults(run=_list)
    build = parsers["build"]
    build.set_defaults(run=_build)
    build.add_argument("dir", type=cli_args.existing_path, metavar="DIR", help="a results folder written by exo-gym bench")
    build.add_argument("--track", choices=("optimisers", "hil", "transfer"), default=None,
                       help="the track to use when DIR holds several (default: the one it holds)")
    build.add_argument("--out", type=cli_args.out_file, default=None, metavar="FILE",
                       help="the file to write (default: the shipped TRACK-PRESET.json in agents/benchmark/reference_data/)")


def _list(args: argparse.Namespace) -> int:
    from agents.benchmark.reference import DATA, load_reference, shipped

    files = shipped()
    if not files:
        print(f"no reference files in {DATA}")
        return 0
    print(f"{'track':<11} {'preset':<8} {'format':<6} {'exo_gym':<8} {'commit':<12} {'size':>9}  file")
    for path in files:
        ref = load_reference(path)
        print(f"{ref['track']:<11} {ref['preset']:<8} {ref['format_version']:<6} {ref['exo_gym']:<8} "
              f"{str(ref['git_commit'])[:12]:<12} {path.stat().st_size / 1024:>6.1f} kB  {path.name}")
    return 0


def _build(args: argparse.Namespace) -> int:
    from agents.benchmark.reference import DATA, build_reference, write_reference

    ref = build_reference(args.dir, args.track)
    path = write_reference(ref, DATA if args.out is None else args.out)
    print(f"reference: {path} ({ref['track']}, preset {ref['preset']}, {path.stat().st_size / 1024:.1f} kB)")
    return 0


def run(args: argparse.Namespace) -> int:  # the sub-commands set their own run
    return args.run(args)
