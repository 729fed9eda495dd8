"""The ``omnikick`` command line: one dispatch table, one module per command.

Angles that people type and read are in degrees; positions are in metres in the
robot's ground frame (origin on the floor midway between the soles, x forward,
y left). ``--json`` prints exactly one JSON object on stdout, with NaN written as
``null``. Anything a user can get wrong ends in one line on stderr,
``omnikick: error: <message>``, and exit code 2, without a traceback; Ctrl-C
exits with code 130.

:data:`COMMANDS` maps each command to the module that builds its parser and runs
it. Only the module of the command being run is imported, and command modules
import nothing heavy at their top (the engine, the simulator, matplotlib are
imported by the handler that needs them), so ``--help`` and argument errors
answer at once.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import threading
from collections.abc import Callable, Collection, Sequence
from typing import IO

from omnikick import __version__
from omnikick.cli.options import FRAME_HELP, Parser, UsageError
from omnikick.errors import OmnikickError, one_line
from omnikick.report.output import dumps_json, format_table, format_value, json_ready

__all__ = ["COMMANDS", "EXIT_INTERRUPTED", "EXIT_USAGE", "UsageError", "build_parser", "dumps_json", "format_table",
           "format_value", "json_ready", "main"]

EXIT_USAGE = 2  # a user error: bad option, bad file, ball out of reach
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT)
EXIT_BROKEN_PIPE = 141  # the output's reader closed the pipe (128 + SIGPIPE), as a shell reports it

#: command → (the module whose ``add_parser(subparsers, name)`` builds it, its one-line help).
COMMANDS: dict[str, tuple[str, str]] = {
    "stand": ("omnikick.cli.stand", "let the robot stand and report whether it fell"),
    "kick": ("omnikick.cli.kick", "run one kick in the simulator and print its metrics"),
    "sweep": ("omnikick.cli.sweep", "kick in every direction and summarize"),
    "bench": ("omnikick.cli.bench", "measure the engine's and the simulator's speed"),
    "optimize": ("omnikick.cli.optimize", "optimize kick parameters with CMA-ES (resumable, parallel)"),
    "table1": ("omnikick.cli.table1", "reproduce the paper's Table 1 (three CMA-ES studies from its seed)"),
    "stress": ("omnikick.cli.stress", "many kicks with random directions, ball positions and perturbations"),
    "push": ("omnikick.cli.push", "largest torso push a forward kick survives, in 4 directions"),
    "transfer": ("omnikick.cli.transfer", "the same kicks under every servo profile, control period and perturbation"),
    "lola": ("omnikick.cli.lola", "run the engine on a NAO through LoLA, or serve the simulator as one"),
}


def build_parser(full: Collection[str] | None = None) -> argparse.ArgumentParser:
    """The argument parser: the commands in ``full`` (default: all) in full, the others as their names and help."""
    parser = Parser(prog="omnikick", description="Omni-directional kick engine for the NAO H25 V6, "
                    "run in an embedded MuJoCo simulator. " + FRAME_HELP)
    parser.add_argument("--version", action="version", version=f"omnikick {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name, (module, help_text) in COMMANDS.items():
        if full is None or name in full:
            importlib.import_module(module).add_parser(sub, name, help_text)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def _command_of(argv: Sequence[str]) -> str | None:
    """The command ``argv`` names (its first argument that is not an option), if it is one of :data:`COMMANDS`."""
    first = next((arg for arg in argv if not arg.startswith("-")), None)
    return first if first in COMMANDS else None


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


def _terminate(signum: int, frame: object) -> None:
    """SIGTERM handler: stop like Ctrl-C (finished work saved, trials in flight queued again, workers gone)."""
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line with ``argv`` (default ``sys.argv[1:]``); returns the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _terminate)  # `kill PID`: save and clean up as after Ctrl-C
    try:
        command = _command_of(argv)
        parser = build_parser(() if command is None else (command,))
        args = parser.parse_args(argv)
        handler: Callable[[argparse.Namespace, IO[str]], int] = args.handler
        if getattr(args, "needs_sim", True):
            _import_mujoco()
        return handler(args, sys.stdout)
    except SystemExit as exit_:  # --help and --version
        return exit_.code if isinstance(exit_.code, int) else 0
    except OmnikickError as error:
        message = one_line(error)
        print(f"omnikick: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("omnikick: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # the reader went away (`omnikick … | head`): stop quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())  # Python's final flush of stdout must not fail again
        return EXIT_BROKEN_PIPE
