"""``omnikick stand``: hold the stand pose in the simulator and report whether the robot fell."""

from __future__ import annotations

import argparse
from typing import IO, Any

from omnikick.cli.argtypes import float_within
from omnikick.cli.options import FRAME_HELP, MAX_SIM_SECONDS, add_json, add_seed, add_servo, compile_notice


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Stand for ``--seconds`` and print fell, torso height and CoM."""
    from omnikick.report.output import emit
    from omnikick.sim.simulation import run_stand

    compile_notice()
    result = run_stand(args.seconds, seed=args.seed, servo=args.servo)
    emit({"fell": result.fell, "torso_height_m": result.torso_height_m,
          "com_xy_m": [float(v) for v in result.com_xy_m], "seconds_s": args.seconds, "servo": args.servo.name},
         args.json, out)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``stand`` to the subcommands."""
    stand = sub.add_parser(name, help=help_text,
                           description="Hold the stand pose in the simulator for S seconds. " + FRAME_HELP)
    stand.add_argument("--seconds", type=float_within(0.0, MAX_SIM_SECONDS, "s"), required=True, metavar="S",
                       help="simulated time to stand [s], 0 to 3600")
    add_seed(stand)
    add_servo(stand)
    add_json(stand)
    stand.set_defaults(handler=run)
