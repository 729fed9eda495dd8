"""``omnikick push``: the largest torso push a forward kick survives, in 4 directions."""

from __future__ import annotations

import argparse
from dataclasses import asdict
from typing import IO, Any

from omnikick.cli.argtypes import direction, float_within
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

#: The control period of the pushed episodes [s] (``run_kick``'s default), which the push's duration is rounded to.
PUSH_CONTROL_DT_S = 0.01
#: The single-support phases a push can start in (the values of ``omnikick.kick.phases.Phase``; a test checks).
PUSH_PHASES: tuple[str, ...] = ("lift", "retract", "kick", "return", "put_down")


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Bisect the survived impulse in the four directions and print it."""
    from omnikick.report.output import dumps_json, format_value
    from omnikick.runs.push import push_recovery_all

    params = given_params(args.params)
    options = {"phase": args.phase, "delay_s": args.delay, "duration_s": args.duration,
               "kick_direction_deg": args.kick_direction, "params": params, "seed": args.seed, "level": args.level, "servo": args.servo,
               "max_n_s": args.max_impulse, "tolerance_n_s": args.tolerance}
    compile_notice()
    results = push_recovery_all(workers=args.workers, **options)
    from omnikick.sim.perturbations import Push

    # the simulator applies a push over whole control cycles of the episode, at least one
    applied_s = Push(0.0, duration_s=args.duration).cycles(PUSH_CONTROL_DT_S) * PUSH_CONTROL_DT_S
    if args.json:
        print(dumps_json({"phase": args.phase, "delay_s": args.delay, "duration_s": args.duration,
                          "applied_duration_s": applied_s,
                          "kick_direction_deg": args.kick_direction, "level": args.level, "servo": args.servo.name,
                          "pushes": [asdict(r) for r in results]}), file=out)
        return 0
    print(f"largest torso push survived: kick {args.kick_direction:g} deg, push at the start of '{args.phase}' "
          f"+ {args.delay:g} s over {applied_s:g} s, bracket {args.tolerance:g} N·s", file=out)
    for r in results:
        fallen = "none up to the cap" if r.min_fallen_n_s is None else f"{r.min_fallen_n_s:.3f}"
        print(f"  {r.direction:<8} ({r.heading_deg:+6.1f} deg)  survived {format_value(r.max_survived_n_s):>7} N·s"
              f"  fell at {fallen} N·s  ({len(r.evaluations)} kicks)", file=out)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``push`` to the subcommands."""
    push = sub.add_parser(
        name, help=help_text,
        description="Bisect the impulse of a horizontal push on the torso, applied in single support, that a "
        "kick survives, for pushes forward, backward, left and right (ground frame).")
    push.add_argument("--phase", choices=PUSH_PHASES, default="kick", help="kick phase the push starts in (default kick)")
    push.add_argument("--delay", type=float_within(0.0, 5.0, "s"), default=0.0, metavar="S",
                      help="delay from the start of the phase [s], 0 to 5; the push must start before the kick ends "
                      "(default 0)")
    push.add_argument("--duration", type=float_within(0.0, 1.0, "s", low_open=True), default=0.05, metavar="S",
                      help="push duration [s], whole control cycles, up to 1 (default 0.05)")
    push.add_argument("--kick-direction", type=direction, default=0.0, metavar="DEG",
                      help="kick direction [deg] (default 0, a forward kick)")
    push.add_argument("--max-impulse", type=float_within(0.0, 100.0, "N·s", low_open=True), default=16.0, metavar="NS",
                      help="search cap [N·s], up to 100 (default 16)")
    push.add_argument("--tolerance", type=float_within(0.001, 10.0, "N·s"), default=0.05, metavar="NS",
                      help="width of the final bracket [N·s], 0.001 to 10 (default 0.05)")
    push.add_argument("--level", type=float_within(0.0, MAX_PERTURB_LEVEL), default=0.0, metavar="X",
                      help="other perturbations at X times their defaults, 0 to 10 (default 0: none)")
    add_params(push)
    add_seed(push)
    add_servo(push)
    add_workers(push)
    add_json(push)
    push.set_defaults(handler=run)
