"""The LoLA control loop against a scripted LoLA on a real Unix socket (no simulator).

A thread plays LoLA: it binds a socket in a temporary directory, writes sensor packets
of a robot that does not move (encoded with msgpack directly, not with the codec under
test) and records every actuator packet the client writes back, in lock-step. The
tests check what a robot would feel: the ramp starts where the robot is, stiffness
rises linearly, the safe exit ramps it down, nothing non-finite or outside the limits
is ever sent, and a fall or a hot joint ends the run.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator

import msgpack
import numpy as np
import pytest

from omnikick.lola.mapping import to_lola_joints
from omnikick.lola.runner import LolaRunner, RunnerSettings
from omnikick.lola.stream import LolaConnection
from omnikick.robot.nao import JOINT_INDEX, nao_h25
from omnikick.robot.posture import bent_knee_stand

LOLA_ORDER = ("HeadYaw", "HeadPitch", "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LWristYaw",
              "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll", "RHipRoll",
              "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll", "RShoulderPitch", "RShoulderRoll",
              "RElbowYaw", "RElbowRoll", "RWristYaw", "LHand", "RHand")
SETTINGS = RunnerSettings(stiffness_ramp_s=0.24, ramp_speed_radps=0.6, soft_ramp_s=0.12)


def sensor_map(position25: list[float], stiffness: float, roll: float = 0.0, status: int = 0) -> bytes:
    """A LoLA sensor packet built by hand: 13 keys, float32 values, int Status, in reversed key order."""
    values = {
        "Status": [status] * 25, "Touch": [0.0] * 14, "Temperature": [30.0] * 25, "Stiffness": [stiffness] * 25,
        "Sonar": [1.0, 1.0], "Position": position25, "Gyroscope": [0.0, 0.0, 0.0], "FSR": [0.7] * 8,
        "Current": [0.0] * 25, "Battery": [1.0, 0.0, -1.0, 30.0], "Angles": [roll, 0.0],
        "Accelerometer": [0.0, 0.0, -9.81], "RobotConfig": ["P0000073A07S94700012", "6.0.0",
                                                            "P0000074A05S93M00061", "6.0.0"],
    }
    return msgpack.packb(values, use_single_float=True)


class ScriptedLola:
    """Writes ``packets`` sensor maps, each after the reply to the one before; records the replies."""

    def __init__(self, path: str, make_packet, packets: int, linger_s: float = 0.0) -> None:
        self.path, self.make_packet, self.packets, self.linger_s = path, make_packet, packets, linger_s
        self.replies: list[dict] = []
        self.server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.server.bind(path)
        self.server.listen(1)
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        conn, _ = self.server.accept()
        unpacker = msgpack.Unpacker(raw=False)
        with conn:
            for i in range(self.packets):
                try:
                    conn.sendall(self.make_packet(i))
                except OSError:
                    return
                conn.settimeout(2.0)
                while True:  # lock-step: the next packet when the reply is in
                    try:
                        data = conn.recv(65536)
                    except (TimeoutError, OSError):
                        return
                    if not data:
                        return
                    unpacker.feed(data)
                    got = list(unpacker)
                    self.replies.extend(got)
                    if got:
                        break
            conn.settimeout(self.linger_s or 0.01)  # silent but open: what the client sends meanwhile is kept
            try:
                while data := conn.recv(65536):
                    unpacker.feed(data)
                    self.replies.extend(unpacker)
            except (TimeoutError, OSError):
                pass

    def close(self) -> None:
        self.thread.join(timeout=10)
        self.server.close()


@pytest.fixture(scope="module")
def runner() -> Iterator[LolaRunner]:
    r = LolaRunner(settings=SETTINGS)
    r.warm_up()
    yield r
    r.close()


def _crouched() -> np.ndarray:
    """A pose away from the stand pose (knees more bent, head turned), in the engine's order, within the limits."""
    q = bent_knee_stand(-0.7)
    q[JOINT_INDEX["HeadYaw"]] = 0.4
    return q


def _check_packets(replies: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    robot = nao_h25()
    lower = to_lola_joints(robot.lower_limits_rad)
    upper = to_lola_joints(robot.upper_limits_rad)
    q = np.array([r["Position"] for r in replies])
    k = np.array([r["Stiffness"] for r in replies])
    assert q.shape[1] == 25 and k.shape[1] == 25
    assert np.isfinite(q).all() and np.isfinite(k).all()
    assert (q >= lower - 1e-6).all() and (q <= upper + 1e-6).all()
    assert (k >= 0.0).all() and (k <= 1.0).all()
    assert all(r["Sonar"] == [True, True] for r in replies)
    return q, k


def test_ramp_from_where_the_robot_is_then_stand_then_soft(runner: LolaRunner, socket_path: str) -> None:
    """The first target is the measured pose; stiffness rises linearly from the robot's 0; the exit ramps it to 0."""
    measured = to_lola_joints(_crouched()).tolist()
    lola = ScriptedLola(socket_path, lambda i: sensor_map(measured, 0.0), packets=400)
    report = runner.run(LolaConnection(socket_path, retries=20, retry_delay_s=0.05), stand_s=0.5)
    lola.close()
    assert report.exit_reason == "done"
    assert report.replies == len(lola.replies) == report.cycles
    q, k = _check_packets(lola.replies)
    step = SETTINGS.ramp_speed_radps * SETTINGS.cycle_s
    assert np.abs(q[0] - np.float32(measured)).max() <= step + 1e-6  # no jump at the start
    stand = runner.stand_q
    reach = int(np.ceil(np.abs(to_lola_joints(stand) - np.float32(measured)).max() / step))
    assert np.abs(np.diff(q[:reach], axis=0)).max() <= step + 1e-5  # the ramp's bounded speed
    ramp = int(round(SETTINGS.stiffness_ramp_s / SETTINGS.cycle_s))
    expected = np.minimum(1.0, np.arange(ramp) * SETTINGS.cycle_s / SETTINGS.stiffness_ramp_s)
    np.testing.assert_allclose(k[:ramp, 0], expected, atol=1e-6)
    np.testing.assert_allclose(q[reach - 1], to_lola_joints(stand), atol=1e-6)  # the stand pose reached
    soft = int(np.ceil(SETTINGS.soft_ramp_s / SETTINGS.cycle_s))
    # then balancing about it: this scripted robot never moves, so the engine's sag compensation pulls the
    # support leg's commands towards where it should be, by at most its largest offset
    sag = runner.stand_engine.params.balance.sag_max_offset_rad
    assert np.abs(q[reach:-soft] - to_lola_joints(stand)).max() < 0.01 + sag
    assert np.all(np.diff(k[-soft:, 0]) < 0) and k[-1].max() == 0.0  # down to limp at the exit
    assert report.stiffness_ramp_s == pytest.approx(reach * SETTINGS.cycle_s, abs=2 * SETTINGS.cycle_s)


def test_fall_goes_soft(runner: LolaRunner, socket_path: str) -> None:
    """A torso roll beyond the fall limit ends the run with 'fell' and a stiffness ramp down to 0."""
    stand = to_lola_joints(runner.stand_q).tolist()
    lola = ScriptedLola(socket_path, lambda i: sensor_map(stand, 1.0, roll=0.0 if i < 30 else 1.0), packets=200)
    report = runner.run(LolaConnection(socket_path, retries=20, retry_delay_s=0.05), stand_s=10.0)
    lola.close()
    assert report.fell and report.exit_reason.startswith("fell")
    assert report.max_tilt_deg == pytest.approx(np.degrees(1.0), abs=1e-3)
    _, k = _check_packets(lola.replies)
    assert len(lola.replies) == 30 + int(np.ceil(SETTINGS.soft_ramp_s / SETTINGS.cycle_s))
    assert k[29].min() > 0.9 and k[-1].max() == 0.0


def test_hot_joint_goes_soft(runner: LolaRunner, socket_path: str) -> None:
    """A joint Status of 2 (very hot) ends the run, naming the joint."""
    stand = to_lola_joints(runner.stand_q).tolist()
    lola = ScriptedLola(socket_path, lambda i: sensor_map(stand, 1.0, status=2 if i >= 10 else 1), packets=100)
    report = runner.run(LolaConnection(socket_path, retries=20, retry_delay_s=0.05), stand_s=10.0)
    lola.close()
    assert report.exit_reason.startswith("hot joint: HeadYaw") and not report.fell
    _, k = _check_packets(lola.replies)
    assert k[-1].max() == 0.0


def test_silence_is_stale_data(runner: LolaRunner, socket_path: str) -> None:
    """LoLA stopping mid-run is stale data after stale_after_s; one limp packet is still sent."""
    stand = to_lola_joints(runner.stand_q).tolist()
    lola = ScriptedLola(socket_path, lambda i: sensor_map(stand, 1.0), packets=20, linger_s=1.0)
    report = runner.run(LolaConnection(socket_path, retries=20, retry_delay_s=0.05), stand_s=10.0)
    lola.close()
    assert report.exit_reason.startswith("stale data")
    assert report.replies == 20 == len(report.latencies_s)
    assert report.missed_deadlines == sum(latency > SETTINGS.cycle_s for latency in report.latencies_s)
    _, k = _check_packets(lola.replies)
    assert len(lola.replies) == 21 and k[-2].min() == 1.0 and k[-1].max() == 0.0  # the limp packet


def test_no_simulator_import() -> None:
    """The LoLA client and its command import neither MuJoCo nor matplotlib."""
    import subprocess
    import sys

    code = ("import sys, omnikick.lola.runner, omnikick.cli.lola, omnikick.cli; "
            "omnikick.cli.build_parser().parse_args(['lola', 'stand', '--seconds', '1']); "
            "print(sorted(m for m in ('mujoco', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_trouble_at_the_first_packet_never_stiffens_a_limp_robot(runner: LolaRunner, socket_path: str) -> None:
    """A joint already very hot when the run starts: the exit ramps down from the robot's own stiffness (0)."""
    measured = to_lola_joints(_crouched()).tolist()
    lola = ScriptedLola(socket_path, lambda i: sensor_map(measured, 0.0, status=2), packets=50)
    report = runner.run(LolaConnection(socket_path, retries=20, retry_delay_s=0.05), stand_s=10.0)
    lola.close()
    assert report.exit_reason.startswith("hot joint")
    q, k = _check_packets(lola.replies)
    assert len(lola.replies) > 0 and k.max() == 0.0
    np.testing.assert_allclose(q[0], np.float32(measured), atol=1e-6)  # the robot's own angles, no jump
