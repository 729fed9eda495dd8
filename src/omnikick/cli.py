"""The ``omnikick`` command line (DESIGN §7): ``stand``, ``kick``, ``sweep``, ``bench``.

Angles that people type and read are in degrees; positions are in metres in the
robot's ground frame (origin on the floor midway between the soles, x forward,
y left). ``--json`` prints exactly one JSON object on stdout, with NaN written as
``null``. Anything a user can get wrong ends in one line on stderr,
``omnikick: error: <message>``, and exit code 2, without a traceback; Ctrl-C
exits with code 130.

Heavy modules (the simulator, matplotlib, the video writer) are imported inside
the command that needs them, so ``--help`` and argument errors are fast.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from typing import IO, Any, NoReturn

from omnikick import __version__
from omnikick.argtypes import finite_float, non_negative_float, positive_float, positive_int
from omnikick.errors import OmnikickError
from omnikick.lola.commands import add_lola_parsers
from omnikick.optimize.cli_commands import add_optimize_parsers
from omnikick.push import add_push_parser
from omnikick.stress import add_stress_parser

#: The metrics of one episode (DESIGN §5), in the order they are printed.
METRIC_KEYS: tuple[str, ...] = (
    "ball_distance_m", "ball_direction_deg", "direction_error_deg", "fell", "zmp_error_max_m",
    "zmp_error_rms_m", "com_error_max_m", "kick_duration_s", "foot_speed_at_contact_mps", "energy_j",
)
EXIT_USAGE = 2  # a user error: bad option, bad file, ball out of reach
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)

_FRAME_HELP = ("Positions are in metres in the robot's ground frame: origin on the floor midway between the "
               "soles, x forward, y left. Angles are in degrees: 0 = straight ahead, +90 = to the robot's "
               "left, ±180 = backwards.")


class UsageError(OmnikickError):
    """A command-line argument is invalid (raised by the parser instead of printing usage and exiting)."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors become :class:`UsageError` (one line, exit code 2, via :func:`main`)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


# -- output --------------------------------------------------------------------------------------
def json_ready(value: Any) -> Any:
    """``value`` with NaN/inf floats replaced by None and numpy scalars/arrays made plain, recursively."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    if hasattr(value, "tolist"):  # numpy scalar or array
        return json_ready(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps_json(value: Any, indent: int | None = None) -> str:
    """Strict JSON text of ``value`` (NaN → null; never the non-standard ``NaN`` token)."""
    return json.dumps(json_ready(value), indent=indent, allow_nan=False)


_UNITS = (("_per_s", "1/s"), ("_mps", "m/s"), ("_deg", "deg"), ("_m", "m"), ("_s", "s"), ("_j", "J"))


def unit_of(key: str) -> str:
    """The unit a key's name states (``_m`` metres, ``_us_`` microseconds, …), or ``""``."""
    if "_us_" in key:
        return "µs"
    return next((unit for suffix, unit in _UNITS if key.endswith(suffix)), "")


def format_value(value: object) -> str:
    """A metric value for the human-readable tables."""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return "n/a" if not math.isfinite(value) else f"{value:.4g}"
    if isinstance(value, list | tuple):
        return "(" + ", ".join(format_value(v) for v in value) + ")"
    return str(value)


def format_table(values: Mapping[str, object], first: Sequence[str] = ()) -> str:
    """``name  value  unit`` lines: the keys of ``first`` in that order, then the others."""
    keys = [k for k in first if k in values] + [k for k in values if k not in first]
    width = max((len(k) for k in keys), default=0)
    lines = []
    for key in keys:
        lines.append(f"{key:<{width}}  {format_value(values[key]):>10}  {unit_of(key)}".rstrip())
    return "\n".join(lines)


def _emit(values: Mapping[str, object], as_json: bool, out: IO[str], first: Sequence[str] = ()) -> None:
    print(dumps_json(values) if as_json else format_table(values, first), file=out)


# -- commands ------------------------------------------------------------------------------------
def _cmd_stand(args: argparse.Namespace, out: IO[str]) -> int:
    from omnikick.sim.simulation import run_stand

    result = run_stand(args.seconds, seed=args.seed)
    values = {"fell": result.fell, "torso_height_m": result.torso_height_m,
              "com_xy_m": [float(v) for v in result.com_xy_m], "seconds_s": args.seconds}
    _emit(values, args.json, out)
    return 0


def _load_params(path: str | None) -> Any:
    """The kick parameters of ``--params FILE`` laid over the package defaults (defaults if None)."""
    from omnikick.kick.parameters import default_parameters, load_parameters

    return default_parameters() if path is None else load_parameters(path)


def _cmd_kick(args: argparse.Namespace, out: IO[str]) -> int:
    from omnikick.kick.planner import KickRequest

    params = _load_params(args.params)
    request = KickRequest(args.direction, None if args.ball is None else (args.ball[0], args.ball[1]), args.foot)
    if args.plot:  # fail on a bad file name or a missing matplotlib before the episode runs, not after
        from omnikick.plots import check_plot_path

        check_plot_path(args.plot)
    from omnikick.stress import kick_sim_factory

    factory = kick_sim_factory(args.perturb)
    if args.video:
        from omnikick.sim.render import render_kick_video

        result = render_kick_video(request, params, args.video, seed=args.seed, fps=args.fps,
                                   width=args.video_size[0], height=args.video_size[1], record=bool(args.plot),
                                   sim_factory=factory, control_dt_s=args.control_dt)
    else:
        from omnikick.sim.episode import run_kick

        result = run_kick(request, params, seed=args.seed, record=bool(args.plot), sim_factory=factory,
                          control_dt_s=args.control_dt)
    if args.plot:
        from omnikick.plots import plot_kick

        plot_kick(result, params, args.plot)
    _emit(result.metrics, args.json, out, METRIC_KEYS)
    return 0


def _cmd_sweep(args: argparse.Namespace, out: IO[str]) -> int:
    from omnikick.sweep import run_sweep_command

    return run_sweep_command(args, out)


def _cmd_bench(args: argparse.Namespace, out: IO[str]) -> int:
    from omnikick.bench import BENCH_KEYS, run_bench

    values = run_bench(episodes=args.episodes, progress=not args.json)
    _emit(values, args.json, out, BENCH_KEYS)
    return 0


def _control_period(text: str) -> float:
    """A control period [s]: a multiple of the simulator's 2 ms step within the engine's [0.002, 0.05] s."""
    value = positive_float(text)
    steps = value / 0.002
    if not 1 <= round(steps) <= 25 or abs(steps - round(steps)) > 1e-6:
        raise argparse.ArgumentTypeError(f"{text!r} is not a multiple of 0.002 s between 0.002 and 0.05 s")
    return value


# -- parser --------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The argument parser of all subcommands."""
    parser = _Parser(prog="omnikick", description="Omni-directional kick engine for the NAO H25 V6, "
                     "run in an embedded MuJoCo simulator. " + _FRAME_HELP)
    parser.add_argument("--version", action="version", version=f"omnikick {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    stand = sub.add_parser("stand", help="let the robot stand and report whether it fell",
                           description="Hold the stand pose in the simulator for S seconds. " + _FRAME_HELP)
    stand.add_argument("--seconds", type=non_negative_float, required=True, metavar="S",
                       help="simulated time to stand [s]")
    stand.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    stand.add_argument("--json", action="store_true", help="print one JSON object")
    stand.set_defaults(handler=_cmd_stand)

    kick = sub.add_parser("kick", help="run one kick in the simulator and print its metrics",
                          description="Run one kick episode in the simulator and print the metrics of "
                          "DESIGN §5. " + _FRAME_HELP)
    kick.add_argument("--direction", type=finite_float, required=True, metavar="DEG",
                      help="kick direction [deg]: 0 ahead, +90 left, ±180 backwards")
    kick.add_argument("--ball", type=finite_float, nargs=2, metavar=("X", "Y"),
                      help="ball position in the ground frame [m] (default: the planner's spot for the direction)")
    kick.add_argument("--foot", choices=("left", "right", "auto"), default="auto",
                      help="kick foot (default auto: the planner chooses)")
    kick.add_argument("--params", metavar="FILE", help="kick parameter TOML file laid over the package defaults")
    kick.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    kick.add_argument("--perturb", type=non_negative_float, default=0.0, metavar="LEVEL",
                      help="simulator perturbations (sensor noise, latency, model error, ball placement) at LEVEL "
                           "times their defaults; 0 (default) = none; replays a case of `omnikick stress`")
    kick.add_argument("--control-dt", type=_control_period, default=0.01, metavar="S",
                      help="control period [s]: 0.01 (default) or 0.012, the NAO V6's LoLA cycle (a multiple of the "
                           "simulator's 2 ms step)")
    kick.add_argument("--json", action="store_true", help="print one JSON object (NaN as null)")
    kick.add_argument("--plot", metavar="FILE", help="write the kick's plots (.png, .pdf or .svg; needs omnikick[plot])")
    kick.add_argument("--video", metavar="FILE", help="write a video of the kick (.mp4 or .gif; needs omnikick[video])")
    kick.add_argument("--fps", type=positive_float, default=30.0, help="video frame rate [1/s] (default 30)")
    kick.add_argument("--video-size", type=positive_int, nargs=2, default=(640, 480), metavar=("W", "H"),
                      help="video frame size [pixels] (default 640 480)")
    kick.set_defaults(handler=_cmd_kick)

    sweep = sub.add_parser("sweep", help="kick in every direction and summarize",
                           description="Kick in the directions -180, -180+STEP, ... < 180 [deg], one episode "
                           "each, in parallel worker processes. " + _FRAME_HELP)
    sweep.add_argument("--step", type=positive_float, required=True, metavar="DEG",
                       help="spacing of the directions [deg]")
    sweep.add_argument("--params", metavar="FILE", help="kick parameter TOML file laid over the package defaults")
    sweep.add_argument("--seed", type=int, default=0, help="simulator seed (default 0)")
    sweep.add_argument("--workers", type=positive_int, default=None, metavar="W",
                       help="worker processes (default: all cores)")
    sweep.add_argument("--json", action="store_true", help="print one JSON object {directions, summary}")
    sweep.add_argument("--plot", metavar="FILE", help="write the polar kick map (.png, .pdf or .svg)")
    sweep.add_argument("--out", metavar="FILE",
                       help="write the results to this JSON file, rewritten after every finished kick")
    sweep.set_defaults(handler=_cmd_sweep)

    bench = sub.add_parser("bench", help="measure the engine's and the simulator's speed (DESIGN §8)",
                           description="Benchmarks: engine tick time, episode cost over bare physics, and "
                           "kick episodes per second with all cores busy.")
    bench.add_argument("--episodes", type=positive_int, default=None, metavar="N",
                       help="episodes for evals_per_s (default: 2 x cores)")
    bench.add_argument("--json", action="store_true", help="print one JSON object")
    bench.set_defaults(handler=_cmd_bench)
    add_optimize_parsers(sub)
    add_stress_parser(sub)
    add_push_parser(sub)
    add_lola_parsers(sub)
    return parser


def _import_mujoco() -> None:
    """Import mujoco, turning a failure of its OpenGL set-up (a bad ``MUJOCO_GL``) into a one-line error.

    mujoco chooses its OpenGL platform from ``MUJOCO_GL`` when it is first
    imported and fails there (with whatever exception the platform library
    raises) if that platform is not installed.
    """
    try:
        import mujoco  # noqa: F401
    except ModuleNotFoundError as error:
        if error.name != "mujoco":
            raise
        raise OmnikickError("this command runs the simulator, which needs the Python package 'mujoco'; install it "
                            "with: pip install 'omnikick[sim]' (`omnikick lola stand` and `lola kick` need no "
                            "simulator)") from None
    except Exception as error:  # the GL libraries raise AttributeError, OSError, ImportError, RuntimeError
        gl = os.environ.get("MUJOCO_GL")
        hint = f" with MUJOCO_GL={gl}; unset it or choose another platform (egl, osmesa)" if gl else ""
        raise OmnikickError(f"cannot import mujoco{hint}: {type(error).__name__}: {error}") from None


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        handler: Callable[[argparse.Namespace, IO[str]], int] = args.handler
        if getattr(args, "needs_sim", True):
            _import_mujoco()
        return handler(args, sys.stdout)
    except SystemExit as exit_:  # --help and --version
        return exit_.code if isinstance(exit_.code, int) else 0
    except OmnikickError as error:
        message = " ".join(str(error).split())  # one line, whatever the message holds
        print(f"omnikick: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("omnikick: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
