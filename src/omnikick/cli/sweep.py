"""``omnikick sweep``: one kick per direction −180, −180+STEP, … < 180 [deg], in parallel."""

from __future__ import annotations

import argparse
from typing import IO, Any

from omnikick.cli.argtypes import float_within
from omnikick.cli.options import (
    FRAME_HELP,
    add_json,
    add_params,
    add_seed,
    add_servo,
    add_workers,
    compile_notice,
    given_params,
)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """The sweep: returns 0, or raises KeyboardInterrupt after saving (exit 130 in ``main``)."""
    from omnikick.report.output import dumps_json
    from omnikick.runs.sweep import format_sweep_table, run_sweep, summarize

    params = given_params(args.params)
    if args.plot:
        from omnikick.report.plots import check_plot_path

        check_plot_path(args.plot)
    compile_notice()
    results = run_sweep(args.step, params, seed=args.seed, workers=args.workers, out=args.out, servo=args.servo)
    summary = summarize(results)
    if args.plot:
        from omnikick.report.plots import plot_sweep

        plot_sweep(results, args.plot)
    if args.json:
        print(dumps_json({"servo": args.servo.name, "directions": results, "summary": summary}), file=out)
    else:
        print(format_sweep_table(results, summary), file=out)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``sweep`` to the subcommands."""
    sweep = sub.add_parser(name, help=help_text, description="Kick in the directions -180, -180+STEP, ... < 180 "
                           "[deg], one episode each, in parallel worker processes. " + FRAME_HELP)
    sweep.add_argument("--step", type=float_within(0.1, 360.0, "deg"), required=True, metavar="DEG",
                       help="spacing of the directions [deg], 0.1 to 360")
    add_params(sweep)
    add_seed(sweep)
    add_servo(sweep)
    add_workers(sweep)
    add_json(sweep, "{servo, directions, summary}")
    sweep.add_argument("--plot", metavar="FILE", help="write the polar kick map (.png, .pdf or .svg)")
    sweep.add_argument("--out", metavar="FILE",
                       help="write the results to this JSON file, rewritten after every finished kick")
    sweep.set_defaults(handler=run)
