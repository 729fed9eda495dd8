"""``omnikick bench``: the engine's and the simulator's speed figures."""

from __future__ import annotations

import argparse
from typing import IO, Any

from omnikick.cli.argtypes import int_within
from omnikick.cli.options import add_json, compile_notice


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the benchmarks and print their figures."""
    from omnikick.report.output import emit
    from omnikick.runs.bench import BENCH_KEYS, run_bench

    compile_notice()
    emit(run_bench(episodes=args.episodes, progress=not args.json), args.json, out, BENCH_KEYS)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``bench`` to the subcommands."""
    bench = sub.add_parser(name, help=help_text, description="Benchmarks: engine tick time, episode cost over "
                           "bare physics, and kick episodes per second with all cores busy.")
    bench.add_argument("--episodes", type=int_within(1, 10_000), default=None, metavar="N",
                       help="episodes for evals_per_s, 1 to 10000 (default: 4 x cores)")
    add_json(bench)
    bench.set_defaults(handler=run)
