"""``omnikick lola serve | stand | kick``: the simulated LoLA robot and the client that runs the engine on LoLA.

``stand`` and ``kick`` import no simulator: they are what runs on a NAO. ``serve``
imports :mod:`omnikick.runs.lola_serve` (MuJoCo) when it runs.
"""

from __future__ import annotations

import argparse
import sys
from typing import IO, Any

from omnikick.cli.argtypes import direction, float_within, int_within, positive_float, positive_int
from omnikick.cli.options import MAX_BALL_M, add_json, add_params, add_seed, add_servo, compile_notice, load_params
from omnikick.lola.faults import FAULT_NAMES
from omnikick.lola.protocol import DEFAULT_SOCKET, SERVE_ACCEPT_TIMEOUT_S

#: The keys of ``lola stand`` / ``lola kick`` printed first.
CLIENT_KEYS = ("exit_reason", "cycles", "replies", "missed_deadlines", "skipped_packets", "fell", "max_tilt_deg",
               "stiffness_ramp_s", "reply_latency_ms_p50", "reply_latency_ms_p99", "reply_latency_ms_max")
SERVE_KEYS = ("end_reason", "ball_distance_m", "ball_direction_deg", "fell", "cycles", "replies", "missed_replies",
              "sensor_packet_bytes", "invalid_actuator_packets")
#: --seconds of serve and stand: at most a day.
MAX_SECONDS = 86400.0


def _seconds(text: str) -> float:
    value = positive_float(text)
    if value > MAX_SECONDS:
        raise argparse.ArgumentTypeError(f"{text!r} is more than {MAX_SECONDS:.0f} s (a day)")
    return value


#: A ball coordinate [m]: the bound of ``omnikick kick --ball``.
_ball = float_within(-MAX_BALL_M, MAX_BALL_M, "m")


def _client(args: argparse.Namespace, out: IO[str]) -> int:
    from omnikick.kick.planner import KickRequest
    from omnikick.lola.runner import LolaRunner
    from omnikick.lola.stream import LolaConnection
    from omnikick.report.output import emit

    params = load_params(args.params)
    request = None
    if args.lola_command == "kick":
        ball = None if args.ball is None else (args.ball[0], args.ball[1])
        request = KickRequest(args.direction, ball, args.foot)
    compile_notice()
    runner = LolaRunner(params)
    if request is not None:
        runner.natural_ball(request)  # a ball out of reach is a usage error before anything connects
    if not args.json:
        print("omnikick: preparing the engine (compiles on first use)…", file=sys.stderr)
    runner.warm_up(planning=request is not None)
    try:
        report = runner.run(LolaConnection(args.socket, retries=args.retries), request,
                            stand_s=getattr(args, "seconds", 0.0), kicks=getattr(args, "count", 1),
                            every_s=getattr(args, "every", 0.0))
    finally:
        runner.close()
    values = report.to_dict()
    emit(values, args.json, out, CLIENT_KEYS)
    if report.exit_reason != "done":
        print(f"omnikick: lola: {report.exit_reason}; joints set soft", file=sys.stderr)
        return 1
    return 0


def _serve(args: argparse.Namespace, out: IO[str]) -> int:
    from omnikick.report.output import emit
    from omnikick.runs.lola_serve import LolaRobot, ServeSettings

    ball: tuple[float, float] | None = None
    if args.no_ball:
        pass
    elif args.ball is not None:
        ball = (args.ball[0], args.ball[1])
    else:
        from omnikick.kick.engine import KickEngine
        from omnikick.kick.planner import KickRequest
        from omnikick.lola.protocol import LOLA_CYCLE_S

        spot = KickEngine(control_dt_s=LOLA_CYCLE_S).planner.plan(KickRequest(0.0)).ball_xy_m
        ball = (float(spot[0]), float(spot[1]))
    settings = ServeSettings(args.socket, realtime=args.realtime, seconds=args.seconds, ball_xy_m=ball,
                             faults=tuple(args.fault or ()), servo=args.servo, seed=args.seed,
                             respawn_ball=args.respawn_ball, accept_timeout_s=args.wait)
    if not args.json:
        print(f"omnikick: serving a simulated NAO on {args.socket} ({'real time' if args.realtime else 'lock-step'})",
              file=sys.stderr)
    report = LolaRobot(settings).serve()  # every packet's 896 bytes are checked as it is encoded
    emit(report.to_dict(), args.json, out, SERVE_KEYS)
    return 0


def add_parser(sub: Any, name: str, help_text: str) -> None:
    """Add ``lola serve | stand | kick`` to the subcommands."""
    lola = sub.add_parser(name, help=help_text,
                          description="LoLA is the NAO V6's low-level interface: a Unix socket on which the robot "
                          "sends a sensor packet every 12 ms and takes one actuator packet back.")
    commands = lola.add_subparsers(dest="lola_command", metavar="LOLA_COMMAND", required=True)

    serve = commands.add_parser("serve", help="serve the MuJoCo simulation as a LoLA robot on a Unix socket",
                                description="Bind the socket, accept one client, send LoLA's 896-byte sensor "
                                "packets and apply the replies; print the served episode when the client leaves.")
    serve.add_argument("--socket", required=True, metavar="PATH", help="the Unix socket to bind")
    serve.add_argument("--realtime", action="store_true",
                       help="one packet every 12 ms of wall clock, as LoLA (default: lock-step, for tests)")
    serve.add_argument("--seconds", type=_seconds, default=None, metavar="S",
                       help="stop after S simulated seconds (default: when the client leaves)")
    serve.add_argument("--wait", type=_seconds, default=SERVE_ACCEPT_TIMEOUT_S, metavar="S",
                       help=f"wait up to S seconds for the client (default {SERVE_ACCEPT_TIMEOUT_S:.0f}: a client's first "
                       "run on a machine compiles the engine's kernels before it connects)")
    ball = serve.add_mutually_exclusive_group()
    ball.add_argument("--ball", type=_ball, nargs=2, metavar=("X", "Y"),
                      help="ball on the floor, ground frame [m] (default: the planner's spot for a forward kick)")
    ball.add_argument("--no-ball", action="store_true", help="no ball")
    serve.add_argument("--respawn-ball", action="store_true",
                       help="put the ball back on its spot once it stopped away from it (for repeated kicks)")
    add_servo(serve)
    serve.add_argument("--fault", choices=FAULT_NAMES, action="append", metavar="NAME",
                       help=f"inject a fault, repeatable: {', '.join(FAULT_NAMES)}")
    add_seed(serve)
    add_json(serve)
    serve.set_defaults(handler=_serve, needs_sim=True)

    for name in ("stand", "kick"):
        what = "stand on the stand pose" if name == "stand" else "kick once"
        client = commands.add_parser(name, help=f"connect to LoLA, ramp up, {what}, go soft and exit",
                                     description=f"Connect to LoLA (or `omnikick lola serve`), ramp stiffness and "
                                     f"pose to the stand pose, {what}, then ramp the stiffness down and exit. "
                                     "Imports no simulator.")
        client.add_argument("--socket", default=DEFAULT_SOCKET, metavar="PATH",
                            help=f"LoLA's socket (default {DEFAULT_SOCKET})")
        client.add_argument("--retries", type=int_within(0, 100_000), default=50, metavar="N",
                            help="connection attempts, 0.1 s apart (default 50)")
        if name == "stand":
            client.add_argument("--seconds", type=_seconds, required=True, metavar="S",
                                help="time to stand after the ramp [s]")
        else:
            client.add_argument("--direction", type=direction, required=True, metavar="DEG",
                                help="kick direction [deg]: 0 ahead, +90 left, ±180 backwards")
            client.add_argument("--ball", type=_ball, nargs=2, metavar=("X", "Y"),
                                help="ball position, ground frame [m] (default: the planner's spot)")
            client.add_argument("--foot", choices=("left", "right", "auto"), default="auto",
                                help="kick foot (default auto)")
            client.add_argument("--count", type=positive_int, default=1, metavar="N",
                                help="kicks to make, one after the other (default 1)")
            client.add_argument("--every", type=_seconds, default=0.0, metavar="S",
                                help="with --count: at least S seconds from one kick request to the next")
        add_params(client)
        add_json(client)
        client.set_defaults(handler=_client, needs_sim=False)

