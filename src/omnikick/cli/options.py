"""What every ``omnikick`` command shares: the parser class, the frame help, and the common options.

``--params``, ``--seed``, ``--workers``, ``--servo`` and ``--json`` are defined once here
and added to a command's parser by the ``add_*`` functions, so that their names,
types and help read the same everywhere.
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING, NoReturn

from omnikick.cli.argtypes import int_within, params_file, positive_float
from omnikick.errors import OmnikickError

if TYPE_CHECKING:
    from omnikick.kick.parameters import KickParameters
    from omnikick.robot.servos import ServoProfile

FRAME_HELP = ("Positions are in metres in the robot's ground frame: origin on the floor midway between the "
              "soles, x forward, y left. Angles are in degrees: 0 = straight ahead, +90 = to the robot's "
              "left, ±180 = backwards.")
#: Bounds of the shared options: seeds are NumPy's 32-bit seed words; more workers than this is a typo.
MAX_SEED = 2**32 - 1
MAX_WORKERS = 256
#: Bounds of the simulated quantities a user types [m], [s].
MAX_BALL_M = 1.0  # a ball coordinate: the ball is within reach of the robot's feet
MAX_SIM_SECONDS = 3600.0  # an hour of simulated time
MAX_PERTURB_LEVEL = 10.0  # ten times the default perturbations


class UsageError(OmnikickError):
    """A command-line argument is invalid (raised by the parser instead of printing usage and exiting)."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors become :class:`UsageError` (one line, exit code 2, via ``main``)."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(message)


def add_params(parser: argparse.ArgumentParser, what: str = "kick parameter TOML file laid over the package "
               "defaults") -> None:
    """``--params FILE``."""
    parser.add_argument("--params", type=params_file, metavar="FILE", default=None, help=what)


def add_seed(parser: argparse.ArgumentParser, what: str = "simulator seed") -> None:
    """``--seed SEED``: an integer >= 0, default 0."""
    parser.add_argument("--seed", type=int_within(0, MAX_SEED), default=0, metavar="SEED",
                        help=f"{what}, 0 to 2**32 - 1 (default 0)")


def add_workers(parser: argparse.ArgumentParser, what: str = "worker processes") -> None:
    """``--workers W``: an integer >= 1, default all cores."""
    parser.add_argument("--workers", type=int_within(1, MAX_WORKERS), default=None, metavar="W",
                        help=f"{what}, 1 to {MAX_WORKERS} (default: all cores)")


def servo_arg(text: str) -> ServoProfile:
    """A servo profile by name, or a servo file ``NAME.json`` (:func:`omnikick.robot.servos.servo_profile`)."""
    from omnikick.robot.servos import servo_profile

    try:
        return servo_profile(text)
    except OmnikickError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_servo(parser: argparse.ArgumentParser, many: bool = False, default_help: str = "") -> None:
    """``--servo NAME``: the simulated servo profile (``many``: one or more; None when not given)."""
    from omnikick.robot.servos import DEFAULT_SERVO, SERVO_PROFILES

    names = ", ".join(SERVO_PROFILES)
    if many:
        parser.add_argument("--servo", type=servo_arg, nargs="+", default=None, metavar="NAME",
                            help=f"servo profiles ({names}) or servo files NAME.json; {default_help}")
    else:
        parser.add_argument("--servo", type=servo_arg, default=servo_arg(DEFAULT_SERVO), metavar="NAME",
                            help=f"the simulated servos: {names}, or a servo file NAME.json "
                                 f"(default {DEFAULT_SERVO}; docs/servos.md)")


def add_json(parser: argparse.ArgumentParser, keys: str = "") -> None:
    """``--json``: print one JSON object (``keys`` names its top-level keys in the help)."""
    parser.add_argument("--json", action="store_true",
                        help=f"print one JSON object{' ' + keys if keys else ''} (NaN as null)")


def given_params(path: str | None) -> KickParameters | None:
    """The kick parameters of ``--params FILE`` laid over the package defaults; None without the option.

    None lets the library pick its defaults (and worker processes build them themselves).
    """
    from omnikick.kick.parameters import load_parameters

    return None if path is None else load_parameters(path)


def load_params(path: str | None) -> KickParameters:
    """The kick parameters of ``--params FILE`` laid over the package defaults (the defaults if None)."""
    from omnikick.kick.parameters import default_parameters

    params = given_params(path)
    return default_parameters() if params is None else params


def control_period(text: str) -> float:
    """A control period [s]: a whole number of the simulator's 2 ms steps within the engine's [0.002, 0.05] s."""
    from omnikick.sim.simulation import is_control_period  # only when the option is given: --help stays light

    value = positive_float(text)
    if not is_control_period(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a multiple of 0.002 s between 0.002 and 0.05 s")
    return value


#: Compiled kernels in numba's cache below which the engine is taken as not compiled yet.
_CACHED_KERNELS_MIN = 20
_noticed = False


def compile_notice() -> None:
    """Say once on stderr that the engine's kernels are being compiled, if numba's cache does not hold them yet.

    numba compiles each kernel on its first call and caches the machine code next to the
    sources (or in ``NUMBA_CACHE_DIR``); the first run after an install spends about 40 s
    on it, later runs none. Called by the commands right before they run the engine.
    """
    global _noticed  # noqa: PLW0603 - once per process
    if _noticed:
        return
    _noticed = True
    import os
    from pathlib import Path

    import omnikick

    roots = [Path(omnikick.__file__).parent]
    if os.environ.get("NUMBA_CACHE_DIR"):
        roots.append(Path(os.environ["NUMBA_CACHE_DIR"]))
    cached = sum(1 for root in roots for _ in root.rglob("*.nbi"))
    if cached < _CACHED_KERNELS_MIN:
        import sys

        print("omnikick: first run: compiling the engine's kernels for this machine (about 40 s, once; later runs "
              "use the cache)", file=sys.stderr, flush=True)
