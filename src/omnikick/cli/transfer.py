"""``omnikick transfer``: one kick set under every servo profile, at 10 and 12 ms, perturbations off and on."""

from __future__ import annotations

import argparse
from typing import IO, Any

from omnikick.cli.argtypes import direction
from omnikick.cli.options import (
    FRAME_HELP,
    add_json,
    add_params,
    add_seed,
    add_servo,
    add_workers,
    compile_notice,
    load_params,
)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """The transfer run: 0, or a KeyboardInterrupt after saving (exit 130 in ``main``)."""
    from omnikick.report.output import dumps_json
    from omnikick.robot.servos import SERVO_PROFILES
    from omnikick.runs.transfer import TRANSFER_DIRECTIONS_DEG, format_transfer, run_transfer, transfer_kicks

    params = load_params(args.params)
    if args.plot:
        from omnikick.report.plots import check_plot_path

        check_plot_path(args.plot)
    kicks = transfer_kicks(args.directions or TRANSFER_DIRECTIONS_DEG, args.servo or SERVO_PROFILES)
    compile_notice()
    result = run_transfer(kicks, params, seed=args.seed, workers=args.workers, out=args.out)
    if args.plot:
        from omnikick.report.plots import plot_transfer

        plot_transfer(result["kicks"], args.plot)
    if args.json:
        print(dumps_json(result), file=out)
    else:
        print(format_transfer(result), file=out)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``transfer`` to the subcommands."""
    transfer = sub.add_parser(
        name, help=help_text,
        description="Run one kick set under every simulated servo profile, at the 10 ms and the NAO's 12 ms "
        "control period, with the perturbations of `omnikick stress` off and on; print per kick whether it fell, "
        "the ball's distance and direction error, the largest centre-of-pressure error and the servos' load "
        "(peak torque / stall torque, peak speed / no-load speed, the support HipRoll's RMS torque / its "
        "continuous rating), and per profile the falls and the smallest forward distance. " + FRAME_HELP)
    transfer.add_argument("--directions", type=direction, nargs="+", default=None, metavar="D",
                          help="kick directions [deg] (default 0 30 -30 45 -45 90 -90 135 -135 180)")
    add_servo(transfer, many=True, default_help="default: every profile")
    add_params(transfer)
    add_seed(transfer, "simulator seed (a perturbed kick k of the set uses SEED + k)")
    add_workers(transfer)
    add_json(transfer, "{kicks, summary}")
    transfer.add_argument("--plot", metavar="FILE",
                          help="plot the distance by direction, one line per profile (.png, .pdf or .svg)")
    transfer.add_argument("--out", metavar="FILE",
                          help="write the results to this JSON file, rewritten atomically after every kick; "
                          "a file of the same run is resumed")
    transfer.set_defaults(handler=run)
