"""``omnikick optimize``: a CMA-ES study of kick parameters (resumable, parallel).

The handler takes ``(args, out)`` and return the exit code like the CLI's own.
Errors are :class:`~omnikick.errors.OmnikickError` s, which the CLI prints as one
line with exit code 2. Nothing heavy (optuna, the simulator) is imported until
a handler runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import IO, Any

from omnikick.cli.argtypes import direction, int_within
from omnikick.cli.options import (
    MAX_WORKERS,
    add_json,
    add_params,
    add_seed,
    add_servo,
    compile_notice,
    control_period,
    given_params,
)
from omnikick.errors import ParameterError

#: The names of :data:`~omnikick.optimize.spaces.SPACES` and of the command-line objectives of
#: :data:`~omnikick.optimize.objectives.OBJECTIVES`, repeated here so that building the parser imports
#: neither module (they pull in the kick engine); a test checks that they agree.
SPACE_NAMES: tuple[str, ...] = ("run1", "run2", "run3", "full", "balance", "balance-wide")
OBJECTIVE_NAMES: tuple[str, ...] = ("distance", "accuracy", "fast", "efficient", "balance", "steady-balance",
                                   "pareto")


def _space(text: str) -> str:
    """The space name ``text``, validated by :func:`~omnikick.optimize.spaces.get_space`."""
    from omnikick.optimize.spaces import get_space

    try:
        return get_space(text).name
    except ParameterError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def _dask_address(text: str) -> str:
    """A scheduler address ``[PROTOCOL://]HOST:PORT`` (a port is required: there is no default to guess)."""
    rest = text.split("://", 1)[1] if "://" in text else text
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise argparse.ArgumentTypeError(f"{text!r} is not a scheduler address HOST:PORT (e.g. tcp://10.0.0.1:8786)")
    return text


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``optimize`` to the subcommands."""
    optimize = sub.add_parser(
        name, help=help_text,
        description="CMA-ES study (Optuna) over a parameter space, stored in the study folder; a study "
        "that was stopped resumes when run again with the same --study. Writes best_params.toml "
        "(for omnikick kick --params), summary.json and convergence.png into the study folder. "
        "Spaces: run1 = T, percent; run2 = T, percent, one via fraction for x, y, z; run3 = T, percent, "
        "vx, vy, vz (the paper's Table 1); full = run3 plus retraction point and time, follow-through, "
        "lift and strike heights, kick-limit margin and ZMP offsets; balance = run3 plus retraction, "
        "follow-through, lift, retract and return times and the balance controller's gains; balance-wide = "
        "balance plus the ZMP target offsets, shift and put-down times, lift and strike heights, the "
        "reach margin, the return's blend time, the feedback's leak time constants, the support hip's gyro "
        "damping and the kick foot's unloading before the lift.")
    optimize.add_argument("--space", type=_space, required=True, metavar="NAME",
                          help=f"parameter space: {', '.join(SPACE_NAMES)}")
    optimize.add_argument("--trials", type=int_within(1, 1_000_000), required=True, metavar="N",
                          help="COMPLETE trials the study holds at the end, the seed trial included, 1 to 1000000")
    optimize.add_argument("--workers", type=int_within(1, MAX_WORKERS), default=None, metavar="W",
                          help="evaluations in parallel: local processes (default: all cores) or Dask tasks, up to "
                          f"{MAX_WORKERS}")
    optimize.add_argument("--study", metavar="DIR", default=None,
                          help="study folder (default: studies/SPACE-OBJECTIVE)")
    add_seed(optimize, "sampler and simulator seed")
    optimize.add_argument("--objective", choices=OBJECTIVE_NAMES, default="distance",
                          help="distance (default): maximize the ball distance, falls, ground strikes and direction "
                          "errors beyond 5 deg penalized; accuracy: minimize the direction error; fast: minimize the kick "
                          "duration; efficient: minimize the energy (fast and efficient kicks must move the "
                          "ball >= 1 m); balance: minimize the largest ZMP error in single support, FSR or true centre of "
                          "pressure (the ball must move >= 2 m); steady-balance: balance without the two sensor "
                          "reads after the foot meets the ball (the strike's impact); "
                          "pareto: Pareto front of distance against duration and energy (NSGA-II)")
    optimize.add_argument("--robust", type=int_within(1, 1000), default=1, metavar="K",
                          help="score each candidate by the mean of K episodes (ball moved by up to 1 cm, "
                          "sensor noise and model error in episodes 2..K; default 1); with several --servo "
                          "profiles, episode k runs the k-th of them, cycling")
    optimize.add_argument("--storage", metavar="URL", default=None,
                          help="RDB storage URL (e.g. postgresql://user@host/db) instead of the journal file")
    optimize.add_argument("--dask", type=_dask_address, metavar="ADDRESS", default=None,
                          help="run evaluations on this existing Dask scheduler (e.g. tcp://10.0.0.1:8786)")
    add_servo(optimize, many=True, default_help="the nominal episode runs the first, robust episode k the k-th, "
              "cycling (default: the default profile)")
    add_params(optimize, "seed parameters: TOML file laid over the package defaults")
    optimize.add_argument("--direction", type=direction, nargs="+", default=[0.0], metavar="DEG",
                          help="kick direction [deg] (default 0 ahead); the ball is where the planner puts it. "
                          "Several: the nominal episode kicks towards the first, and with S --servo profiles "
                          "robust episode k towards the (k // S)-th, cycling (--robust S × D meets every profile "
                          "in every direction once)")
    optimize.add_argument("--control-dt", type=control_period, nargs="+", default=[0.01], metavar="S",
                          help="control period(s) [s] (default 0.01; 0.012 is the NAO V6's LoLA cycle). Several: "
                          "the nominal episode runs the first, robust episode k the (k %% S + k // S)-th, cycling, so "
                          "that every profile and every direction meets every period")
    optimize.add_argument("--popsize", type=int_within(2, 10_000), default=None, metavar="P",
                          help="CMA-ES population (NSGA-II generation) size (default: the sampler's)")
    add_json(optimize)
    optimize.set_defaults(handler=run)


def run(args: argparse.Namespace, out: IO[str]) -> int:
    """``omnikick optimize``: run or resume a study and print its summary."""
    from omnikick.optimize.config import StudyConfig
    from omnikick.optimize.study import run_study
    from omnikick.optimize.summary import SUMMARY_KEYS
    from omnikick.report.output import dumps_json, format_table
    from omnikick.robot.servos import DEFAULT_SERVO, servo_profile

    params = given_params(args.params)
    study_dir = Path(args.study) if args.study else Path("studies") / f"{args.space}-{args.objective}"
    config = StudyConfig(args.space, args.trials, study_dir, objective=args.objective, seed=args.seed,
                         robust=args.robust, workers=args.workers, storage=args.storage, dask_address=args.dask,
                         params=params, direction_deg=args.direction[0],
                         extra_directions_deg=tuple(args.direction[1:]), control_dts_s=tuple(args.control_dt),
                         popsize=args.popsize, progress=not args.json,
                         servos=tuple(args.servo or (servo_profile(DEFAULT_SERVO),)))
    compile_notice()  # after the configuration is checked: a bad option is one line, nothing else
    summary = run_study(config)
    if args.json:
        print(dumps_json(summary), file=out)
        return 0
    shown = {key: summary[key] for key in (*SUMMARY_KEYS, "evals_to_95pct", "trials_failed", "wall_time_s",
                                           "evals_per_s", "storage_overhead_fraction", "convergence_plot")
             if key in summary}
    best_value = summary.get("best_value")
    if isinstance(best_value, float) and summary.get("objective") != "distance":  # the study's own score
        shown[f"best score ({summary['objective']})"] = best_value
    shown.update({f"best {name}": value for name, value in (summary["best_params"] or {}).items()})
    print(format_table(shown, SUMMARY_KEYS), file=out)
    for row in summary.get("pareto_front", []):
        print(f"pareto trial {row['trial']}: distance {row['ball_distance_m']:.3f} m, duration "
              f"{row['kick_duration_s']:.3f} s, energy {row['energy_j']:.1f} J", file=out)
    print(f"replay: {summary['replay']}", file=out)
    return 0
