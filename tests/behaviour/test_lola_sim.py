"""The engine on the simulated LoLA robot, over a real Unix socket (``omnikick lola serve`` + the client).

The server runs as its own process (``omnikick lola serve``) on a socket in a fresh
temporary directory, in lock-step, and checks every actuator packet it reads (25
finite positions within the joint limits, 25 stiffnesses in [0, 1]); every sensor
packet it writes is 896 bytes. The kick through LoLA is compared with the same kick
run by :func:`omnikick.runs.episode.run_kick` at the same 12 ms control period: only
the wire (float32, kilograms, the accelerometer's sign, 25 joints), the stiffness ramp
and the stand before the kick lie between them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator

import pytest

from omnikick.kick.engine import KickEngine
from omnikick.kick.planner import KickRequest
from omnikick.lola.protocol import LOLA_CYCLE_S
from omnikick.lola.runner import LolaRunner
from omnikick.lola.stream import LolaConnection
from omnikick.runs.episode import run_kick

CLI = [sys.executable, "-m", "omnikick.cli"]


@pytest.fixture(scope="module")
def runner() -> Iterator[LolaRunner]:
    r = LolaRunner()
    r.warm_up()
    yield r
    r.close()


def serve(path: str, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*CLI, "lola", "serve", "--socket", path, "--json", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def served(proc: subprocess.Popen[str]) -> dict:
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    return json.loads(out)


def _ball(direction_deg: float) -> tuple[float, float]:
    spot = KickEngine(control_dt_s=LOLA_CYCLE_S).natural_ball(direction_deg)
    return float(spot[0]), float(spot[1])


def _check_wire(server: dict) -> None:
    assert server["sensor_packet_bytes"] == [896]
    assert server["invalid_actuator_packets"] == 0, server["invalid_reasons"]


@pytest.mark.parametrize("direction", [0.0, 90.0, -90.0])
def test_lockstep_kick_matches_the_episode(runner: LolaRunner, socket_path: str, direction: float) -> None:
    """Through LoLA the robot stands, the ball goes where asked, within 5 cm of run_kick at 12 ms."""
    ball = _ball(direction)
    proc = serve(socket_path, "--ball", f"{ball[0]!r}", f"{ball[1]!r}")
    report = runner.run(LolaConnection(socket_path, retries=100), KickRequest(direction, ball))
    server = served(proc)
    _check_wire(server)
    assert report.exit_reason == "done" and report.kicks_done == 1
    assert report.replies == report.cycles == server["replies"]
    assert report.skipped_packets == 0
    # Deadlines are wall-clock figures (they depend on the machine's load): measured by `omnikick bench`
    # and `omnikick lola kick --json`, never asserted here. Only their accounting is checked.
    assert report.missed_deadlines == sum(latency > LOLA_CYCLE_S for latency in report.latencies_s)
    assert not report.fell and not server["fell"]
    episode = run_kick(KickRequest(direction, ball), control_dt_s=LOLA_CYCLE_S).metrics
    assert not episode["fell"]
    assert abs(server["ball_distance_m"] - episode["ball_distance_m"]) < 0.05
    error = abs((server["ball_direction_deg"] - direction + 180.0) % 360.0 - 180.0)
    assert error < 10.0


def test_cli_stand_and_kick(socket_path: str) -> None:
    """`omnikick lola kick` as a command: one JSON object with the issue's keys, exit 0, the ball kicked."""
    proc = serve(socket_path)
    client = subprocess.run([*CLI, "lola", "kick", "--socket", socket_path, "--direction", "0", "--json"],
                            capture_output=True, text=True, timeout=300)
    server = served(proc)
    assert client.returncode == 0, client.stderr
    values = json.loads(client.stdout)
    for key in ("cycles", "replies", "missed_deadlines", "skipped_packets", "fell", "max_tilt_deg",
                "stiffness_ramp_s", "exit_reason"):
        assert key in values
    assert values["exit_reason"] == "done" and values["fell"] is False
    assert values["stiffness_ramp_s"] == pytest.approx(1.0, abs=0.05)  # the robot's 0.5 → 1 within 1 s
    _check_wire(server)
    assert server["ball_distance_m"] > 2.0 and server["fell"] is False


def test_serve_waits_for_its_client_as_long_as_asked(socket_path: str) -> None:
    """`lola serve --wait S` with no client: it gives up after about S seconds, says so, and removes its socket."""
    proc = serve(socket_path, "--wait", "0.5", "--no-ball")
    server = served(proc)
    assert server["end_reason"] == "no client within 0.5 s" and server["cycles"] == 0
    assert not os.path.exists(socket_path)


def _fault_run(runner: LolaRunner, path: str, fault: str) -> tuple[dict, object]:
    ball = _ball(0.0)
    proc = serve(path, "--fault", fault, "--ball", f"{ball[0]!r}", f"{ball[1]!r}")
    report = runner.run(LolaConnection(path, retries=100), KickRequest(0.0, ball))
    return served(proc), report


@pytest.mark.parametrize("fault", ["split", "alternate-imu"])
def test_faults_the_client_survives(runner: LolaRunner, socket_path: str, fault: str) -> None:
    """Split packets and alternating IMU frames: the kick goes on as without them, nothing falls."""
    server, report = _fault_run(runner, socket_path, fault)
    _check_wire(server)
    assert report.exit_reason == "done" and not server["fell"] and server["ball_distance_m"] > 2.0
    assert report.skipped_packets == 0


def test_backlog_the_client_keeps_the_robots_clock(runner: LolaRunner, socket_path: str) -> None:
    """A client that fell behind (6 cycles queued, every 2 s): drained to the newest, counted, and caught up.

    The robot ran those 6 cycles on the last command; the client steps its engine once per
    skipped packet, so its count of cycles is the robot's. Where the 72 ms freeze falls in the
    kick depends on how long planning took (a process of its own, wall clock), so the distance
    is not the clean kick's: a freeze in the strike costs most of it (0.66 m measured, the
    burst's phase swept over its 2 s in steps of 72 ms; 2.91–4.95 m elsewhere). The kick still
    goes forward and nothing falls.
    """
    server, report = _fault_run(runner, socket_path, "backlog")
    _check_wire(server)
    assert report.exit_reason == "done" and not server["fell"]
    # the burst goes out with the packet after every 167th: (cycles − 1) // 167 of them, not
    # cycles // 167 (a run that ends on a 167th packet has not had its next burst)
    bursts = (server["cycles"] - 1) // int(round(2.0 / LOLA_CYCLE_S))
    assert bursts >= 3 and report.skipped_packets == 6 * bursts
    # the engine's clock is the robot's: every packet the client read, answered or skipped, counted once; the
    # robot may have written one more as the client was leaving after its last reply (written or not, depending
    # on which process the machine ran first: seen on a loaded machine), which the client never read
    assert server["cycles"] - report.cycles in (0, 1)
    error = abs((server["ball_direction_deg"] + 180.0) % 360.0 - 180.0)
    assert server["ball_distance_m"] > 0.3 and error < 10.0


@pytest.mark.parametrize("fault, reason", [("close", "socket lost"), ("late", "stale data"),
                                           ("hot", "hot joint: LKneePitch")])
def test_faults_that_end_the_run(runner: LolaRunner, socket_path: str, fault: str, reason: str) -> None:
    """A closed socket, late data or a hot joint mid-kick: the client stops with the reason, soft where it can."""
    server, report = _fault_run(runner, socket_path, fault)
    _check_wire(server)
    assert report.exit_reason.startswith(reason)
    assert server["fault_at_s"] == server["fault_at_s"]  # the fault fired (not NaN)
    if fault != "close":  # the stiffness went down: the last command LoLA holds is limp
        assert server["end_reason"] in ("client gone", "client disconnected")


def test_balance_after_kick_keeps_the_feedback_running() -> None:
    """By default (balance_after_kick) the engine says done and goes on balancing: the commands follow the sensors.

    Two engines kick identically; after done, one sees the true sensors and the other the same
    sensors with the FSR loads moved towards the toes. Their commands must differ (a hold would
    not react) and the robot stays up for 3 s of closed-loop stand.
    """
    import numpy as np

    from omnikick.sim.simulation import Simulation

    engine = KickEngine(control_dt_s=LOLA_CYCLE_S)
    assert engine.balance_after_kick
    plan = engine.start(KickRequest(0.0))
    sim = Simulation(control_dt_s=LOLA_CYCLE_S, ball_xy=tuple(plan.ball_xy_m))
    sim.reset(engine.stand_q)
    done_at = None
    commands = []
    for i in range(int(round(8.0 / LOLA_CYCLE_S))):
        sensors = sim.read_sensors()
        command = engine.step(sensors)
        if command.done and done_at is None:
            done_at = i
        if done_at is not None:
            commands.append(command.positions_rad.copy())
        sim.apply(command)
        sim.step()
        assert not sim.fell()
    assert done_at is not None and len(commands) > int(3.0 / LOLA_CYCLE_S)
    moving = np.abs(np.diff(np.array(commands), axis=0)).max(axis=1)
    assert moving.max() > 1e-6  # not a frozen pose: the feedback acts on what the sensors read
    held = KickEngine(control_dt_s=LOLA_CYCLE_S)
    held.balance_after_kick = False  # the open-loop hold of old, on request
    held.start(KickRequest(0.0))
    for _ in range(done_at + 5):
        out = held.step(sim.read_sensors())
    frozen = [held.step(sim.read_sensors()).positions_rad for _ in range(20)]
    assert out.done and np.abs(np.diff(np.array(frozen), axis=0)).max() == 0.0  # a hold does not react


def test_start_stand_balances_on_both_feet() -> None:
    """start_stand: from the first step the stand's feedback runs (commands follow the sensors); 5 s, no fall, still."""
    import numpy as np

    from omnikick.sim.simulation import Simulation

    engine = KickEngine(control_dt_s=LOLA_CYCLE_S)
    engine.start_stand()
    sim = Simulation(control_dt_s=LOLA_CYCLE_S, ball_xy=None)
    sim.reset(engine.stand_q)
    commands, coms = [], []
    for _ in range(int(round(5.0 / LOLA_CYCLE_S))):
        command = engine.step(sim.read_sensors())
        assert command.done and engine.last is not None and engine.last.phase.value == "stand"
        sim.apply(command)
        sim.step()
        assert not sim.fell()
        commands.append(command.positions_rad.copy())
        coms.append(sim.com_position()[:2].copy())
    assert np.abs(np.diff(np.array(commands), axis=0)).max() > 1e-5  # closed loop, not a held pose
    late = np.array(coms)[-int(round(2.0 / LOLA_CYCLE_S)):]
    assert np.ptp(late, axis=0).max() < 0.001  # standing still: the CoM moves < 1 mm over the last 2 s
