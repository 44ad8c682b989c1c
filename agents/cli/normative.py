"""``exo-gym normative``: exoskeleton torques (10) along measured human gait (paper §IV-C3, Fig. 4).

Reads Fukuchi et al. 2018 or Embry et al. 2018 data, maps each stride into the model scaled to the
subject, applies the shaping law with the given parameters (the paper's Table III strategy-6 points by
default), and writes fig4.png (ankle and knee torque over the gait cycle, exoskeleton vs human, mean ± sd
over the strides of each condition) and normative.csv into --out.
"""

from __future__ import annotations

import argparse

from . import args as cli_args

NAME = "normative"
HELP = "exoskeleton torques along normative gait data (Fig. 4)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``exo-gym normative``, in groups: the data, the subject, the controller, the output."""
    data = parser.add_argument_group("the data")
    data.add_argument("--format", required=True, choices=("fukuchi", "embry"), help="the dataset's format")
    data.add_argument("--path", required=True, nargs="+", type=cli_args.existing_path,
                      help="fukuchi: the ...ang.txt files or folders of them; embry: InclineExperiment.mat")
    data.add_argument("--subject", default=None, help="embry: subject (default: the first)")
    data.add_argument("--trial", nargs="*", default=None, help="embry: trials, e.g. s1i10 s1x2i0 s0x8d10 (default: all)")
    subject = parser.add_argument_group("the subject")
    subject.add_argument("--mass", type=cli_args.float_or_pairs(cli_args.bounded_float(1, 500, "kg")), default=None,
                         metavar="KG|ID=KG,...",
                         help="subject mass [kg]: one number, or ID=kg pairs separated by commas (fukuchi: needed for "
                              "the human moments, which the files give per kg)")
    subject.add_argument("--leg-length", type=cli_args.bounded_float(0.1, 3, "m"), default=None, metavar="M",
                         help="subject leg length [m] (scales the model)")
    subject.add_argument("--stride-time", type=cli_args.bounded_float(0.1, 10, "s"), default=None, metavar="S",
                         help="stride duration [s] (fukuchi: required, the files have none; embry: from the data)")
    controller = parser.add_argument_group("the controller")
    controller.add_argument("--strategy", type=cli_args.strategy_name, default="6",
                            help="the strategy the parameters belong to")
    controller.add_argument("--params", default="table3-cmaes",
                            help="table3-cmaes, table3-bo, or a JSON file {name: value} of the strategy's parameters")
    output = parser.add_argument_group("the output")
    output.add_argument("--out", type=cli_args.out_folder, default="normative", metavar="FOLDER",
                        help="output folder of fig4.png and normative.csv")


def run(args: argparse.Namespace) -> int:
    """Compute the torques, write fig4.png and normative.csv, print a summary; returns the exit status."""
    from exo_gym.errors import ArgumentError
    from exo_gym.normative_torques import (
        embry_groups,
        fukuchi_groups,
        strategy_params,
        summary_lines,
        torque_curves,
        write_csv,
        write_figure,
    )
    from exo_gym.strategies import get_strategy

    strategy = get_strategy(args.strategy)
    shaping = strategy.to_shaping(strategy_params(args.params, strategy))
    if args.format == "fukuchi":
        if args.stride_time is None:
            raise ArgumentError("fukuchi files have no stride time: pass --stride-time [s] (about 1.1 s at 1.2 m/s)")
        groups = fukuchi_groups(args.path, args.mass, args.leg_length)
    else:
        if len(args.path) != 1:
            raise ArgumentError("embry: --path takes the one InclineExperiment.mat file")
        groups = embry_groups(args.path[0], args.subject, args.trial, args.mass, args.leg_length)
    out = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ArgumentError(f"--out {out}: cannot create it ({exc.strerror or exc})") from None
    curves = torque_curves(groups, shaping, args.stride_time)
    try:
        write_csv(curves, out / "normative.csv")
        write_figure(curves, out / "fig4.png", args.params)
    except OSError as exc:
        raise ArgumentError(f"--out {out}: cannot write into it ({exc.strerror or exc})") from None
    print(f"strategy {strategy.name} at {args.params}; {len(groups)} conditions -> {out / 'fig4.png'}, "
          f"{out / 'normative.csv'}")
    print("\n".join(summary_lines(curves)))
    return 0
