"""The MuJoCo simulation served as a LoLA robot on a Unix socket (``omnikick lola serve``).

It does what LoLA does on the NAO V6 (:mod:`omnikick.lola.protocol`): it binds the
socket, accepts one client, writes a sensor packet of exactly 896 bytes (float32
values, integer ``Status``, 20-character IDs) and applies what comes back, one
cycle of 12 ms simulated time per packet.

* **lock-step** (default, for tests): the next packet goes out when the reply to
  the last one is in, so the result does not depend on the machine's speed;
* **real time** (``realtime=True``): one packet every 12 ms of wall clock whether
  or not the client keeps up. A cycle with no complete reply holds the last
  command and counts a missed reply.

Faults (:data:`FAULTS`) reproduce what teams met on real robots: ``split`` (each
packet in two writes), ``backlog`` (every 2 s, a client that fell behind: the robot
runs 6 cycles on the last command while their packets queue, and they arrive at
once with the current one), ``close`` (the socket closed mid-kick), ``late`` (no
packet for 0.3 s mid-kick), ``alternate-imu`` (the accelerometer and the gyrometer
update on alternate frames, as on the real robot), ``hot`` (a knee reports
``Status`` 2 mid-kick). "Mid-kick" is the first cycle after a foot has borne less
than 2 N for 0.1 s.

The robot starts on the engine's stand pose with its arms lower and its head turned,
held at stiffness 0.5, as a program before could have left it. The served episode's
metrics: the ball's displacement, and whether the robot fell while the client held
it (every leg stiffness commanded ≥ 0.5); when the client lets go (exit ramp,
disconnect) the robot is no longer judged, and the simulation runs on, holding the
last command, for 3 s and until the ball stops (``fell_after_release`` says whether it fell then).
"""

from __future__ import annotations

import math
import os
import select
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from omnikick.errors import ParameterError
from omnikick.interface import JointCommand
from omnikick.lola.faults import FAULT_NAMES
from omnikick.lola.mapping import fsr_kg, lola_accelerometer, to_engine_joints, to_lola_joints
from omnikick.lola.protocol import (
    LOLA_CYCLE_S,
    LOLA_JOINTS,
    N_JOINTS,
    SERVE_ACCEPT_TIMEOUT_S,
    ProtocolError,
    SensorPacket,
    decode_actuator_packet,
    encode_sensor_packet,
)
from omnikick.lola.stream import PacketStream
from omnikick.robot.nao import JOINT_INDEX, RobotModel, nao_h25
from omnikick.robot.posture import bent_knee_stand
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile, servo_profile
from omnikick.sim.simulation import Simulation

FAULTS = FAULT_NAMES
#: The IDs the simulated robot reports (20-character serials, NAOqi 2.8 versions).
ROBOT_CONFIG: tuple[str, str, str, str] = ("P0000SIM0OMNIKICK001", "6.0.0", "P0000SIM0OMNIKICKH01", "6.0.0")
START_STIFFNESS = 0.5
BACKLOG_EVERY_S = 2.0
BACKLOG_PACKETS = 6
LATE_PAUSE_S = 0.3
SINGLE_SUPPORT_N = 2.0
HELD_STIFFNESS = 0.5  # the client holds the robot while every leg stiffness it commands is at least this
MAX_ROLL_S = 12.0
AFTER_CLIENT_S = 3.0  # simulated on after the client left, its last command held
REALTIME_PRIORITY = 10  # below the client's 20: its physics is not LoLA's work, and the client is what is measured
BALL_STOPPED_MPS = 0.01
_LEG_LOLA = np.array([LOLA_JOINTS.index(n) for n in LOLA_JOINTS if "Hip" in n or "Knee" in n or "Ankle" in n])


@dataclass
class ServeSettings:
    """What ``omnikick lola serve`` was asked."""

    socket_path: str
    realtime: bool = False
    seconds: float | None = None  # simulated time cap of the served episode [s]
    ball_xy_m: tuple[float, float] | None = None  # None: no ball
    faults: tuple[str, ...] = ()
    servo: str | ServoProfile = DEFAULT_SERVO
    seed: int = 0
    respawn_ball: bool = False  # put the ball back on its spot once it has stopped away from it (repeated kicks)
    accept_timeout_s: float = SERVE_ACCEPT_TIMEOUT_S  # how long to wait for the client [s]
    reply_timeout_s: float = 10.0  # lock-step: a client silent this long is gone

    def __post_init__(self) -> None:
        unknown = [f for f in self.faults if f not in FAULTS]
        if unknown:
            raise ParameterError(f"unknown fault {unknown[0]!r}; the faults are {', '.join(FAULTS)}", field="fault")
        servo_profile(self.servo)  # an unknown name or a bad servo file: ParameterError
        if self.seconds is not None and not (math.isfinite(self.seconds) and 0 < self.seconds <= 24 * 3600):
            raise ParameterError(f"--seconds must be in (0, 86400], got {self.seconds}", field="seconds")
        if not (math.isfinite(self.accept_timeout_s) and self.accept_timeout_s > 0):
            raise ParameterError(f"the wait for a client must be > 0 s, got {self.accept_timeout_s}", field="wait")
        if len(self.socket_path.encode()) > 100:
            raise ParameterError(f"socket path too long for a Unix socket (100 bytes at most): {self.socket_path}",
                                 field="socket")


@dataclass
class ServeReport:
    """The served episode: what the simulated robot saw and did (JSON of ``omnikick lola serve``)."""

    cycles: int = 0  # sensor packets written, each one cycle of the robot (a backlog's included)
    replies: int = 0  # actuator packets read
    missed_replies: int = 0  # cycles without a complete reply in time (the last command held)
    sensor_packet_bytes: list[int] = field(default_factory=list)  # the distinct sizes written
    invalid_actuator_packets: int = 0  # not 25 finite positions within the limits and 25 stiffnesses in [0, 1]
    invalid_reasons: list[str] = field(default_factory=list)
    fell: bool = False  # while the client held the robot
    fell_after_release: bool = False  # after the client let go (exit ramp, disconnect), not judged above
    held_s: float = 0.0  # simulated time the client held it
    ball_distance_m: float = math.nan
    ball_direction_deg: float = math.nan
    ball_start_m: list[float] = field(default_factory=list)
    ball_end_m: list[float] = field(default_factory=list)
    ball_distances_m: list[float] = field(default_factory=list)  # with respawn_ball: each kick's, before the respawn
    simulated_s: float = 0.0
    faults: list[str] = field(default_factory=list)
    fault_at_s: float = math.nan  # when the mid-kick fault fired
    servo: str = DEFAULT_SERVO
    realtime: bool = False
    realtime_priority: int = 0  # the SCHED_FIFO priority it served at (0: not real time, or refused)
    overruns: int = 0  # real time: cycles this process itself ran more than half a cycle late
    end_reason: str = ""

    def to_dict(self) -> dict[str, object]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def start_pose() -> np.ndarray:
    """The pose the served robot starts in: the stand pose, arms 0.25 rad lower, head turned 0.3 rad."""
    q = bent_knee_stand()
    for name in ("LShoulderPitch", "RShoulderPitch"):
        q[JOINT_INDEX[name]] += 0.25
    q[JOINT_INDEX["HeadYaw"]] = 0.3
    return q


class LolaRobot:
    """One served episode (module docstring); :meth:`serve` blocks until the client leaves."""

    def __init__(self, settings: ServeSettings, robot: RobotModel | None = None) -> None:
        self.settings = settings
        self.robot = robot or nao_h25()
        self.sim = Simulation(self.robot, control_dt_s=LOLA_CYCLE_S, ball_xy=settings.ball_xy_m, seed=settings.seed,
                              servo=settings.servo)
        self.report = ServeReport(faults=list(settings.faults), servo=self.sim.servo.name, realtime=settings.realtime)
        self.lower = self.robot.lower_limits_rad[[JOINT_INDEX[n] for n in LOLA_JOINTS]]
        self.upper = self.robot.upper_limits_rad[[JOINT_INDEX[n] for n in LOLA_JOINTS]]
        q0 = start_pose()
        self.sim.reset(q0)
        self.command = JointCommand(q0.copy(), np.full(len(q0), START_STIFFNESS), "lola")
        self.sim.apply(self.command)
        for _ in range(int(round(0.2 / LOLA_CYCLE_S))):  # settle on the floor before LoLA starts
            self.sim.step()
        truth = self.sim.truth()
        self.ball_start = None if truth.ball_pos_m is None else truth.ball_pos_m.copy()
        self._stream = PacketStream()
        self._imu: tuple[np.ndarray, np.ndarray] | None = None
        self._unloaded_s = 0.0
        self._fault_fired = False
        self._held = False

    # -- packets ---------------------------------------------------------------------------
    def sensor_packet(self) -> bytes:
        """The simulator's sensors now, laid out as LoLA's 896-byte packet."""
        s = self.sim.read_sensors()
        gyro, accel = s.gyro_radps, s.accel_mps2
        if "alternate-imu" in self.settings.faults:
            if self._imu is None:
                self._imu = (accel.copy(), gyro.copy())
            elif self.report.cycles % 2 == 0:
                self._imu = (accel.copy(), self._imu[1])  # this frame brings a new accelerometer sample only
            else:
                self._imu = (self._imu[0], gyro.copy())
            accel, gyro = self._imu
        status = np.zeros(N_JOINTS, dtype=np.int64)
        if "hot" in self.settings.faults and self._fault_fired:
            status[LOLA_JOINTS.index("LKneePitch")] = 2
        packet = SensorPacket(
            position_rad=to_lola_joints(s.joint_positions_rad),
            stiffness=to_lola_joints(np.clip(self.command.stiffness, 0.0, 1.0)),
            fsr_kg=fsr_kg(s.fsr_left_n, s.fsr_right_n, self.robot.gravity_mps2),
            accelerometer_raw_mps2=lola_accelerometer(accel),
            gyroscope_radps=gyro,
            angles_rad=s.torso_roll_pitch_rad,
            temperature_c=np.full(N_JOINTS, 35.0),
            current_a=np.zeros(N_JOINTS),
            status=status,
            battery=np.array([1.0, -32708.0, -1.0, 30.0]),
            sonar_m=np.full(2, 2.55),
            touch=np.zeros(14),
            robot_config=ROBOT_CONFIG,
        )
        data = encode_sensor_packet(packet)
        if len(data) not in self.report.sensor_packet_bytes:
            self.report.sensor_packet_bytes.append(len(data))
        return data

    def _backlog_due(self) -> bool:
        return "backlog" in self.settings.faults and self.report.cycles > 0 \
            and self.report.cycles % int(round(BACKLOG_EVERY_S / LOLA_CYCLE_S)) == 0

    def _queue_backlog(self, t0: float, cycle: int) -> list[bytes]:
        """The cycles a client that fell behind did not read: the robot runs on its last command meanwhile.

        Each queued packet is a real cycle of the robot (its sensors then, one step of physics
        after it), so that a client stepping its engine once per skipped packet keeps the robot's
        clock. The packets go out in one write with the current one (:meth:`_write`). In real
        time each queued cycle takes its 12 ms, as it would on the robot.
        """
        queued = []
        for i in range(1, BACKLOG_PACKETS + 1):
            queued.append(self.sensor_packet())
            self.report.cycles += 1
            self._advance()
            pause = t0 + (cycle + i) * LOLA_CYCLE_S - time.monotonic()
            if self.settings.realtime and pause > 0:
                time.sleep(pause)
        return queued

    def _write(self, conn: socket.socket, data: bytes, queued: Sequence[bytes] = ()) -> None:
        stale = b"".join(queued)  # with "backlog": the packets the client did not read in time, in the same write
        if "split" in self.settings.faults:
            cut = 1 + self.report.cycles * 97 % (len(data) - 1)
            conn.sendall(stale + data[:cut])
            time.sleep(0.0005)
            conn.sendall(data[cut:])
        else:
            conn.sendall(stale + data)
        self.report.cycles += 1

    def _take(self, values: object) -> None:
        """Apply one actuator map: 25 finite positions inside the limits, 25 stiffnesses in [0, 1], or it is refused."""
        self.report.replies += 1
        try:
            packet = decode_actuator_packet(values)
        except ProtocolError as error:
            self._refuse(str(error))
            return
        q, k = packet.position_rad, packet.stiffness
        if np.any(q < self.lower - 1e-6) or np.any(q > self.upper + 1e-6):
            self._refuse("a position outside the joint limits")
            return
        if np.any(k < 0.0) or np.any(k > 1.0):
            self._refuse("a stiffness outside [0, 1]")
            return
        self.command = JointCommand(to_engine_joints(q), to_engine_joints(k), "lola")
        self.sim.apply(self.command)
        self._held = bool(np.all(k[_LEG_LOLA] >= HELD_STIFFNESS))

    def _refuse(self, reason: str) -> None:
        self.report.invalid_actuator_packets += 1
        if reason not in self.report.invalid_reasons:
            self.report.invalid_reasons.append(reason)

    # -- the episode -----------------------------------------------------------------------
    def _mid_kick(self) -> bool:
        """The first cycle after a foot has borne less than 2 N for 0.1 s (the fault's moment)."""
        if self._fault_fired:
            return False
        light = min(self.sim.foot_normal_force_n("left"), self.sim.foot_normal_force_n("right")) < SINGLE_SUPPORT_N
        self._unloaded_s = self._unloaded_s + LOLA_CYCLE_S if light else 0.0
        if self._unloaded_s >= 0.1:
            self._fault_fired = True
            self.report.fault_at_s = self.sim.time_s
            return True
        return False

    def _advance(self) -> None:
        self.sim.step()
        if self.settings.respawn_ball and self.ball_start is not None:
            self._respawn()
        if self._held:
            self.report.held_s += LOLA_CYCLE_S
            self.report.fell = self.report.fell or self.sim.fell()
        elif self.report.replies:
            self.report.fell_after_release = self.report.fell_after_release or self.sim.fell()

    def _respawn(self) -> None:
        """A ball that stopped more than 0.5 m from its spot goes back there, at rest (between kicks)."""
        if self.ball_start is None or self.sim.ball_speed_mps() >= BALL_STOPPED_MPS:
            return
        m, d = self.sim.model, self.sim.data
        body = m.body("ball").id
        adr = int(m.jnt_qposadr[m.body_jntadr[body]])
        dof = int(m.jnt_dofadr[m.body_jntadr[body]])
        away = float(np.hypot(*(d.qpos[adr:adr + 2] - self.ball_start[:2])))
        if away < 0.5:
            return
        self.report.ball_distances_m.append(away)
        d.qpos[adr:adr + 3] = self.ball_start
        d.qpos[adr + 3:adr + 7] = (1.0, 0.0, 0.0, 0.0)
        d.qvel[dof:dof + 6] = 0.0

    def serve(self) -> ServeReport:
        """Bind, accept one client, serve it until it leaves (or ``seconds``), then finish the ball's roll."""
        path = self.settings.socket_path
        if os.path.exists(path):
            os.unlink(path)
        server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            server.bind(path)
            server.listen(1)
            server.settimeout(self.settings.accept_timeout_s)
            try:
                conn, _ = server.accept()
            except TimeoutError:
                self.report.end_reason = f"no client within {self.settings.accept_timeout_s:g} s"
                return self.report
            with conn:
                self.report.end_reason = self._session(conn)
        finally:
            server.close()
            if os.path.exists(path):
                os.unlink(path)
        self._roll_out()
        return self.report

    def _session(self, conn: socket.socket) -> str:
        conn.setblocking(True)
        if self.settings.realtime and hasattr(os, "sched_setscheduler"):
            try:  # LoLA is a real-time process: so is its stand-in, where the system allows it
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(REALTIME_PRIORITY))
                self.report.realtime_priority = REALTIME_PRIORITY
            except OSError:
                pass
        t0 = time.monotonic()
        cycle = 0
        start_sim = self.sim.time_s
        while True:
            if self.settings.seconds is not None and self.sim.time_s - start_sim >= self.settings.seconds:
                return "time up"
            fault_now = self._mid_kick()
            if fault_now and "close" in self.settings.faults:
                conn.shutdown(socket.SHUT_RDWR)
                return "closed mid-kick (fault)"
            if fault_now and "late" in self.settings.faults:
                time.sleep(LATE_PAUSE_S)
                if self.settings.realtime:
                    t0 += LATE_PAUSE_S
            queued = self._queue_backlog(t0, cycle) if self._backlog_due() else []
            cycle += len(queued)
            try:
                self._write(conn, self.sensor_packet(), queued)
            except OSError:
                return "client gone"
            cycle += 1
            deadline = t0 + cycle * LOLA_CYCLE_S if self.settings.realtime else time.monotonic() + \
                self.settings.reply_timeout_s
            got = self._collect(conn, deadline, lock_step=not self.settings.realtime)
            if got is None:
                return "client disconnected"
            if not got:
                self.report.missed_replies += 1
                if not self.settings.realtime:
                    return f"no reply for {self.settings.reply_timeout_s:.0f} s"
            self._advance()
            if self.settings.realtime:
                pause = t0 + cycle * LOLA_CYCLE_S - time.monotonic()
                if pause > 0:
                    time.sleep(pause)
                elif pause < -0.5 * LOLA_CYCLE_S:  # an overrun of this process: the next cycle starts now, as
                    self.report.overruns += 1      # LoLA's does, instead of a burst of packets to catch up
                    t0 -= pause

    def _collect(self, conn: socket.socket, deadline: float, lock_step: bool) -> bool | None:
        """Read replies until ``deadline`` (real time) or the first complete one (lock-step); None at EOF."""
        got = False
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or (lock_step and got):
                return got
            ready, _, _ = select.select([conn], [], [], remaining)
            if not ready:
                return got
            try:
                data = conn.recv(65536)
            except OSError:
                return None
            if not data:
                return None if not got else got
            try:
                objects = self._stream.feed(data)
            except ProtocolError as error:
                self._refuse(str(error))
                return None
            for values in objects:
                self._take(values)
                got = True

    def _roll_out(self) -> None:
        """The client is gone: hold its last command and let the ball stop; then measure it."""
        self._held = False
        settle = self.sim.time_s + AFTER_CLIENT_S
        while self.sim.time_s < settle:  # long enough to see whether the robot falls without the client
            self._advance()
        if self.ball_start is not None:
            end = self.sim.time_s + MAX_ROLL_S
            while self.sim.time_s < end and self.sim.ball_speed_mps() >= BALL_STOPPED_MPS:
                self._advance()
            ball = self.sim.truth().ball_pos_m
            assert ball is not None
            disp = ball[:2] - self.ball_start[:2]
            self.report.ball_start_m = [float(v) for v in self.ball_start[:2]]
            self.report.ball_end_m = [float(v) for v in ball[:2]]
            self.report.ball_distance_m = float(np.hypot(*disp))
            self.report.ball_direction_deg = float(math.degrees(math.atan2(disp[1], disp[0])))
        self.report.simulated_s = self.sim.time_s

