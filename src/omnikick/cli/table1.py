"""``omnikick table1``: the paper's Table 1 reproduced (three CMA-ES studies from its seed)."""

from __future__ import annotations

import argparse
from typing import IO, Any

from omnikick.cli.argtypes import int_within
from omnikick.cli.options import add_json, add_seed, add_servo, add_workers, compile_notice

_DEFAULT_TABLE1_TRIALS = 100


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """``omnikick table1``: run the three studies and print the markdown table."""
    from omnikick.optimize.table1 import table1
    from omnikick.report.output import dumps_json

    compile_notice()
    from omnikick.robot.servos import DEFAULT_SERVO

    result = table1(trials=args.trials, out=args.out, study_root=args.study_root, workers=args.workers,
                    seed=args.seed, progress=not args.json, robust=args.robust,
                    servos=tuple(args.servo or (DEFAULT_SERVO,)))
    if args.json:
        print(dumps_json({key: result[key] for key in ("rows", "paper", "out")}), file=out)
    else:
        print(result["markdown"], file=out, end="")
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``table1`` to the subcommands."""
    table = sub.add_parser(
        name, help=help_text,
        description="Run the studies run1, run2 and run3 from the paper's seed (T = 1.18 s, percent 0.5, via "
        "fractions 0.5) and write a markdown table next to the paper's numbers. Studies are kept in "
        "--study-root and resume.")
    table.add_argument("--trials", type=int_within(1, 1_000_000), default=_DEFAULT_TABLE1_TRIALS, metavar="N",
                       help=f"trials per run (default {_DEFAULT_TABLE1_TRIALS})")
    table.add_argument("--out", metavar="FILE", default="table1.md", help="markdown file (default table1.md)")
    add_workers(table, "evaluation processes")
    table.add_argument("--study-root", metavar="DIR", default=None,
                       help="folder of the three study folders (default: table1-studies beside --out)")
    add_seed(table, "sampler and simulator seed")
    table.add_argument("--robust", type=int_within(1, 1000), default=1, metavar="K",
                       help="score each candidate by the mean of K episodes (as `omnikick optimize --robust`; "
                       "default 1)")
    add_servo(table, many=True, default_help="the nominal episode runs the first, robust episode k the k-th, "
              "cycling (default: the default profile)")
    add_json(table, "{rows, paper, out}")
    table.set_defaults(handler=run)
