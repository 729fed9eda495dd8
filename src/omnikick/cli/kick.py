"""``omnikick kick``: one kick episode in the simulator, its metrics, optionally its plots and video."""

from __future__ import annotations

import argparse
from typing import IO, Any

from omnikick.cli.argtypes import direction, float_within, int_within
from omnikick.cli.options import (
    FRAME_HELP,
    MAX_BALL_M,
    MAX_PERTURB_LEVEL,
    add_json,
    add_params,
    add_seed,
    add_servo,
    compile_notice,
    control_period,
    load_params,
)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """Run the kick (rendered if ``--video``), plot it if ``--plot``, print its metrics."""
    params = load_params(args.params)  # a bad file is one line before the engine and the simulator load
    from omnikick.kick.planner import KickRequest
    from omnikick.report.output import emit
    from omnikick.runs.episode import METRIC_KEYS, kick_sim_factory

    request = KickRequest(args.direction, None if args.ball is None else (args.ball[0], args.ball[1]), args.foot)
    if args.plot:  # fail on a bad file name or a missing matplotlib before the episode runs, not after
        from omnikick.report.plots import check_plot_path

        check_plot_path(args.plot)
    factory = kick_sim_factory(args.perturb)
    compile_notice()
    if args.video:
        from omnikick.runs.video import render_kick_video

        result = render_kick_video(request, params, args.video, fps=args.fps, width=args.video_size[0],
                                   height=args.video_size[1], seed=args.seed, record=bool(args.plot),
                                   sim_factory=factory, control_dt_s=args.control_dt, servo=args.servo)
    else:
        from omnikick.runs.episode import run_kick

        result = run_kick(request, params, seed=args.seed, record=bool(args.plot), sim_factory=factory,
                          control_dt_s=args.control_dt, servo=args.servo)
    if args.plot:
        from omnikick.report.plots import plot_kick

        plot_kick(result, params, args.plot)
    emit(result.metrics, args.json, out, METRIC_KEYS)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``kick`` to the subcommands."""
    kick = sub.add_parser(name, help=help_text, description="Run one kick episode in the simulator and print "
                          "its metrics (ball distance and direction, fall, ZMP and CoM errors, duration, foot "
                          "speed, energy). " + FRAME_HELP)
    kick.add_argument("--direction", type=direction, required=True, metavar="DEG",
                      help="kick direction [deg]: 0 ahead, +90 left, ±180 backwards")
    kick.add_argument("--ball", type=float_within(-MAX_BALL_M, MAX_BALL_M, "m"), nargs=2, metavar=("X", "Y"),
                      help="ball position in the ground frame [m], each within ±1 (default: the planner's spot for the "
                      "direction)")
    kick.add_argument("--foot", choices=("left", "right", "auto"), default="auto",
                      help="kick foot (default auto: the planner chooses)")
    add_params(kick)
    add_seed(kick)
    add_servo(kick)
    kick.add_argument("--perturb", type=float_within(0.0, MAX_PERTURB_LEVEL), default=0.0, metavar="LEVEL",
                      help="simulator perturbations (sensor noise, latency, model error, ball placement) at LEVEL "
                           "times their defaults, 0 to 10; 0 (default) = none; replays a case of `omnikick stress`")
    kick.add_argument("--control-dt", type=control_period, default=0.01, metavar="S",
                      help="control period [s]: 0.01 (default) or 0.012, the NAO V6's LoLA cycle (a multiple of the "
                           "simulator's 2 ms step)")
    add_json(kick)
    kick.add_argument("--plot", metavar="FILE", help="write the kick's plots (.png, .pdf or .svg; needs omnikick[plot])")
    kick.add_argument("--video", metavar="FILE", help="write a video of the kick (.mp4 or .gif; needs omnikick[video])")
    kick.add_argument("--fps", type=float_within(1.0, 240.0, "1/s"), default=30.0,
                      help="video frame rate [1/s], 1 to 240 (default 30)")
    kick.add_argument("--video-size", type=int_within(16, 4096), nargs=2, default=(640, 480), metavar=("W", "H"),
                      help="video frame size [pixels], 16 to 4096 each (default 640 480)")
    kick.set_defaults(handler=run)
