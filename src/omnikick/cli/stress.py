"""``omnikick stress``: many kicks with random directions, ball positions and perturbations."""

from __future__ import annotations

import argparse
from typing import IO, Any

from omnikick.cli.argtypes import float_within, int_within
from omnikick.cli.options import (
    MAX_PERTURB_LEVEL,
    add_json,
    add_params,
    add_seed,
    add_servo,
    add_workers,
    compile_notice,
    given_params,
)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """The stress run: 0, or a KeyboardInterrupt after saving (exit 130 in ``main``)."""
    from omnikick.report.output import dumps_json
    from omnikick.runs.stress import DIRECTION_TOLERANCE_DEG, format_stress, run_stress

    given_params(args.params)  # a bad file is one error line before anything runs
    if args.plot:
        from omnikick.report.plots import check_plot_path

        check_plot_path(args.plot)
    compile_notice()
    result = run_stress(args.kicks, seed=args.seed, level=args.level, params=args.params, workers=args.workers,
                        out=args.out, servo=args.servo)
    if args.plot:
        from omnikick.report.plots import plot_stress

        plot_stress(result["kicks"], args.plot, DIRECTION_TOLERANCE_DEG)
    if args.json:
        print(dumps_json({k: result[k] for k in ("seed", "level", "servo", "summary", "worst", "kicks")}), file=out)
    else:
        print(format_stress(result), file=out)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``stress`` to the subcommands."""
    stress = sub.add_parser(
        name, help=help_text,
        description="Kick N times towards random directions (uniform in [-180, 180) deg) with the ball "
        "within a few cm of the planner's natural spot, the simulator's perturbations (sensor noise, "
        "latency, model error, ball placement) at LEVEL x their defaults; print the fall rate, the "
        "distributions of direction error, distance and ZMP error, and the worst kicks with the command "
        "that replays each one.")
    stress.add_argument("--kicks", type=int_within(1, 1_000_000), required=True, metavar="N",
                        help="number of kicks, 1 to 1000000")
    add_seed(stress, "run seed")
    stress.add_argument("--level", type=float_within(0.0, MAX_PERTURB_LEVEL), default=1.0, metavar="X",
                        help="perturbation level, a multiple of the defaults, 0 to 10 (default 1; 0 = none)")
    add_params(stress)
    add_servo(stress)
    add_workers(stress)
    add_json(stress, "{seed, level, servo, summary, worst, kicks}")
    stress.add_argument("--plot", metavar="FILE", help="write histograms (.png, .pdf or .svg; needs omnikick[plot])")
    stress.add_argument("--out", metavar="FILE",
                        help="write the results to this JSON file, rewritten atomically after every finished kick")
    stress.set_defaults(handler=run)
