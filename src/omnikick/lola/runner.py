"""The control loop on LoLA: one actuator packet for every sensor packet, a kick on request.

:class:`LolaRunner` runs the engine on a NAO V6 (or on ``omnikick lola serve``):

1. **connect** with retries (LoLA may still be starting);
2. **ramp**: from wherever the robot is, joint targets move to the engine's stand
   pose at a bounded speed (``ramp_speed_radps``) while every stiffness rises
   linearly from what the robot reports to 1 within ``stiffness_ramp_s``;
3. **stand**, balancing (:meth:`KickEngine.start_stand`: the kick's stand-phase feedback
   on both feet); for a kick, after ``stand_before_kick_s``
   the plan (:meth:`KickEngine.start`, 10–60 ms, longer than a 12 ms cycle) is made
   in a planning process of its own (:class:`PlanningProcess`) while the loop keeps
   answering every packet with the stand; the planned engine takes over on the
   first cycle after it is back;
4. **kick**, then stand on for ``stand_after_kick_s``, the kick's feedback still running
   (:attr:`KickEngine.balance_after_kick`);
5. **exit**: stiffness ramps down to 0 within ``soft_ramp_s`` (the targets held; the
   last, limp packet carries the measured angles, so nothing jumps when stiffness returns).

Whatever ends the run early goes to the same safe state and names the reason in
:attr:`LolaReport.exit_reason`: a fall (``Angles`` beyond ``fall_tilt_rad``), a
joint at ``Status`` ≥ 2 (very hot), stale data (no packet for ``stale_after_s``),
a lost socket (nothing can be sent then), a malformed packet, or Ctrl-C.

Every packet sent holds 25 finite positions within the joint limits and 25
stiffnesses in [0, 1] (:func:`safe_command`). When packets were skipped (the loop
fell behind and drained a backlog, :meth:`LolaConnection.receive_newest`), the
engine is stepped once per missed cycle (at most ``max_catch_up``), so that its
timeline keeps LoLA's clock: the engine counts ticks, it does not read
``SensorReadings.time_s``. A reply is a **missed deadline** when it leaves later
than one cycle after its packet arrived, or when a packet got no reply at all.
"""

from __future__ import annotations

import gc
import math
import multiprocessing
import os
import pickle
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from multiprocessing.connection import Connection

import numpy as np

from omnikick.errors import one_line
from omnikick.interface import SensorReadings
from omnikick.kick.engine import KickEngine
from omnikick.kick.parameters import KickParameters
from omnikick.kick.planner import KickPlan, KickRequest
from omnikick.lola.mapping import sensor_readings, to_engine_joints, to_lola_joints
from omnikick.lola.protocol import (
    LOLA_CYCLE_S,
    LOLA_JOINTS,
    STATUS_VERY_HOT,
    ActuatorPacket,
    ProtocolError,
    encode_actuator_packet,
)
from omnikick.lola.stream import LolaConnection, LolaLost, StaleData
from omnikick.robot.nao import JOINT_NAMES, RobotModel, nao_h25


@dataclass(frozen=True)
class RunnerSettings:
    """The loop's limits and timings (SI units)."""

    stiffness_ramp_s: float = 1.0  # stiffness from the robot's to 1 within this
    ramp_speed_radps: float = 0.6  # joint speed of the move to the stand pose
    stand_before_kick_s: float = 0.5  # standing, after the ramp, before the kick's plan is made
    stand_after_kick_s: float = 2.0  # standing on after the engine says done
    soft_ramp_s: float = 0.3  # stiffness from 1 to 0 at the exit
    stale_after_s: float = 0.1  # no packet for this long: stale data (8 cycles)
    fall_tilt_rad: float = 0.7  # |torso roll| or |torso pitch| beyond this: fallen (40°)
    max_catch_up: int = 8  # engine steps for missed cycles, at most, per packet
    realtime_priority: int = 20  # SCHED_FIFO priority of the loop's thread, where the system allows it (0: none)
    cycle_s: float = LOLA_CYCLE_S


@dataclass
class LolaReport:
    """What a run did (JSON keys of ``omnikick lola stand`` / ``lola kick``)."""

    cycles: int = 0  # sensor packets LoLA sent while connected (answered or skipped)
    replies: int = 0  # actuator packets sent
    missed_deadlines: int = 0  # replies later than one cycle, plus packets never answered
    skipped_packets: int = 0  # older packets dropped when draining a backlog
    fell: bool = False
    max_tilt_deg: float = 0.0  # largest |torso roll| or |torso pitch| seen (LoLA's Angles)
    stiffness_ramp_s: float = math.nan  # from the first packet until pose and stiffness were reached
    exit_reason: str = ""
    reply_latency_ms_p50: float = math.nan  # packet arrival → reply written
    reply_latency_ms_p99: float = math.nan
    reply_latency_ms_max: float = math.nan
    planning_ms: float = math.nan  # KickEngine.start in the background thread
    kicks_requested: int = 0
    kicks_done: int = 0
    kick_direction_deg: float = math.nan
    ball_x_m: float = math.nan
    ball_y_m: float = math.nan
    kick_foot: str = ""
    robot_config: list[str] = field(default_factory=list)
    battery_charge: float = math.nan  # LoLA's Battery[0] in the last packet, 0..1
    max_joint_temperature_c: float = math.nan  # the hottest joint seen [°C]
    late_replies: list[dict[str, object]] = field(default_factory=list)  # the first 50 missed deadlines
    realtime_priority: int = 0  # the SCHED_FIFO priority the loop ran at (0: the system refused, or not asked)
    gc_collections: int = 0  # Python's garbage collections inside the loop
    gc_max_ms: float = 0.0  # the longest of them
    latencies_s: list[float] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, object]:
        out = asdict(self)
        out.pop("latencies_s")
        return out

    def count(self, skipped: int) -> None:
        """One packet read, after ``skipped`` older ones drained unanswered (each a missed deadline)."""
        self.cycles += 1 + skipped
        self.skipped_packets += skipped
        self.missed_deadlines += skipped

    def finish(self) -> None:
        if self.latencies_s:
            ms = np.asarray(self.latencies_s) * 1000.0
            self.reply_latency_ms_p50 = float(np.percentile(ms, 50))
            self.reply_latency_ms_p99 = float(np.percentile(ms, 99))
            self.reply_latency_ms_max = float(ms.max())


def _raise_priority(priority: int, report: LolaReport) -> tuple[int, int] | None:
    """Put the calling thread on SCHED_FIFO at ``priority`` if the system allows it; the old policy, or None.

    Robot frameworks run their motion thread so (LoLA itself is a real-time process): a thread of
    ordinary priority waits behind every other runnable process when it wakes for a packet.
    """
    if priority <= 0 or not hasattr(os, "sched_setscheduler"):
        return None
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError):
        return None
    report.realtime_priority = priority
    return old


def _restore_priority(previous: tuple[int, int] | None) -> None:
    if previous is not None:
        try:
            os.sched_setscheduler(0, previous[0], os.sched_param(previous[1]))
        except OSError:
            pass


class SafeExit(Exception):
    """Leave the loop through the safe state with this reason."""


def safe_command(positions: np.ndarray, stiffness: np.ndarray, lower: np.ndarray,
                 upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions within [lower, upper] (a non-finite one: the middle of its range) and stiffness in [0, 1] (NaN: 0)."""
    q = np.array(positions, dtype=float)
    bad = ~np.isfinite(q)
    q[bad] = 0.5 * (lower[bad] + upper[bad])
    k = np.array(stiffness, dtype=float)
    k[~np.isfinite(k)] = 0.0
    return np.clip(q, lower, upper), np.clip(k, 0.0, 1.0)


def _planner_main(conn: Connection, robot: RobotModel, params: KickParameters | None, dt: float) -> None:
    """The planning process: one engine, warmed up, planning each request it is sent; the planned engine goes back."""
    engine = KickEngine(robot, params, control_dt_s=dt)
    engine.balance_after_kick = True  # after a kick, the stand keeps its feedback
    warm_up(engine)
    conn.send_bytes(b"ready")
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return
        if request is None:
            return
        try:
            engine.start(request)
            reply: tuple[str, object] = ("ok", engine)
        except Exception as error:  # a refused kick goes back to the loop, which exits safely with it
            reply = ("error", error)
        conn.send_bytes(pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL))


class PlanningProcess:
    """:meth:`KickEngine.start` in a process of its own, so that planning never holds the control loop's interpreter.

    In a thread of the loop's process, the planner's NumPy calls held Python's interpreter lock for
    up to 14 ms at a time (measured), longer than a 12 ms LoLA cycle. The process plans on its own
    engine and sends the planned engine back (about 90 kB); a thread of the loop's process receives
    and unpickles it (about 3 ms).
    """

    def __init__(self, robot: RobotModel, params: KickParameters | None, dt: float, start_timeout_s: float = 300.0) -> None:
        context = multiprocessing.get_context("spawn")
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_planner_main, args=(child, robot, params, dt), daemon=True,
                                        name="omnikick-planner")
        self._process.start()
        child.close()
        if not self._conn.poll(start_timeout_s) or self._conn.recv_bytes() != b"ready":
            self.close()
            raise LolaLost("the planning process did not start")

    def submit(self, request: KickRequest) -> _Planning:
        return _Planning(self._conn, request)

    def close(self) -> None:
        try:
            self._conn.send(None)
        except (OSError, ValueError):
            pass
        self._conn.close()
        self._process.join(timeout=5)
        if self._process.is_alive():
            self._process.kill()
            self._process.join()


class _Planning:
    """One request to the :class:`PlanningProcess`, waited for in a background thread; :attr:`engine` when done."""

    def __init__(self, conn: Connection, request: KickRequest) -> None:
        self.request = request
        self.engine: KickEngine | None = None
        self.plan: KickPlan | None = None
        self.error: BaseException | None = None
        self.seconds = math.nan
        self._conn = conn
        self._thread = threading.Thread(target=self._run, name="omnikick-plan", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        start = time.perf_counter()
        try:
            self._conn.send(self.request)
            kind, value = pickle.loads(self._conn.recv_bytes())
            if kind == "ok":
                self.engine = value
                self.plan = value.plan
            else:
                self.error = value
        except BaseException as error:  # a lost planner: the loop exits safely with it
            self.error = error
        self.seconds = time.perf_counter() - start

    @property
    def ready(self) -> bool:
        return not self._thread.is_alive()


def warm_up(engine: KickEngine) -> None:
    """Compile and exercise the engine's kernels before the loop: plan a forward kick, step it a few ticks.

    The first plan in a new install compiles the kernels (tens of seconds, cached on disk after);
    none of that may happen inside a 12 ms cycle. The engine is left planned; start() resets it.
    """
    engine.start(KickRequest(0.0))
    load = np.full(4, engine.kin.total_mass_kg * engine.robot.gravity_mps2 / 8.0)  # the weight on both feet
    for k in range(3):
        engine.step(SensorReadings(time_s=k * engine.dt, joint_positions_rad=engine.stand_q.copy(),
                                   fsr_left_n=load.copy(), fsr_right_n=load.copy()))


class LolaRunner:
    """The engine on LoLA: ramp, stand, an optional kick, safe exit (module docstring).

    Args:
        params: kick parameters (package defaults if None).
        robot: the controller's robot table.
        settings: the loop's timings and limits.

    """

    def __init__(self, params: KickParameters | None = None, robot: RobotModel | None = None,
                 settings: RunnerSettings | None = None) -> None:
        self.settings = settings or RunnerSettings()
        self.robot = robot or nao_h25()
        self.params = params
        dt = self.settings.cycle_s
        self.stand_engine = KickEngine(self.robot, params, control_dt_s=dt)
        self._planner: PlanningProcess | None = None
        self._max_step = self.robot.max_speeds_radps * dt
        self._last_sent: np.ndarray | None = None
        self.lower = self.robot.lower_limits_rad
        self.upper = self.robot.upper_limits_rad
        self.stand_q = self.stand_engine.stand_q.copy()
        self.report = LolaReport()
        self._warm = False
        self._gc_start = 0.0
        self._state = ""
        self._planning_now = False
        self._engine_done = False

    def warm_up(self, planning: bool = True) -> None:
        """Compile the kernels here and start the planning process (before :meth:`run`; ``run`` does it if needed).

        ``planning=False`` leaves the planning process out (a run that only stands needs none).
        """
        warm_up(self.stand_engine)  # compiles this process's kernels; run() re-plans it as a stand
        if planning and self._planner is None:
            self._planner = PlanningProcess(self.robot, self.params, self.settings.cycle_s)
        self._warm = True

    def _gc_timer(self, phase: str, info: dict[str, int]) -> None:
        if phase == "start":
            self._gc_start = time.perf_counter()
            return
        self.report.gc_collections += 1
        self.report.gc_max_ms = max(self.report.gc_max_ms, (time.perf_counter() - self._gc_start) * 1000.0)

    def close(self) -> None:
        """Stop the planning process."""
        if self._planner is not None:
            self._planner.close()
            self._planner = None

    def natural_ball(self, request: KickRequest) -> np.ndarray:
        """Where the planner puts the ball for ``request`` (its own ball if it has one), ground frame [m]."""
        return self.stand_engine.planner.plan(request).ball_xy_m.copy()

    # -- the loop -----------------------------------------------------------------------------------
    def run(self, connection: LolaConnection, request: KickRequest | None = None,
            stand_s: float = 0.0, kicks: int = 1, every_s: float = 0.0) -> LolaReport:
        """Connect and run: stand ``stand_s`` after the ramp (no ``request``), or kick; then exit safely.

        With ``kicks`` > 1 the request is repeated, each at least ``every_s`` after the one before
        (and after ``stand_after_kick_s`` of standing); each plan comes back from the planning process
        as a new engine, and the one before holds the robot until it does.
        """
        if not self._warm or (request is not None and self._planner is None):
            self.warm_up(planning=request is not None)
        report = self.report = LolaReport()
        self._last_sent = None
        self.stand_engine.start_stand()  # the closed-loop stand (10-60 ms: before connecting)
        if request is not None:
            report.kick_direction_deg = float(request.direction_deg)
        gc.collect()
        gc.freeze()  # what the engines hold stays out of the collector's scans inside the loop
        gc.callbacks.append(self._gc_timer)
        previous_policy = _raise_priority(self.settings.realtime_priority, report)
        previous_switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0005)  # the thread that receives a plan yields the interpreter to the loop soon
        connection.connect()
        try:
            self._loop(connection, request, stand_s, max(1, kicks), every_s)
        finally:
            sys.setswitchinterval(previous_switch)
            gc.callbacks.remove(self._gc_timer)
            _restore_priority(previous_policy)
            connection.close()
            report.finish()
        return report

    def _loop(self, conn: LolaConnection, request: KickRequest | None, stand_s: float, kicks: int,
              every_s: float) -> None:
        s, report = self.settings, self.report
        state = "ramp"
        start_k = None
        q_cmd = self.stand_q.copy()
        k_cmd = np.zeros(len(JOINT_NAMES))  # until the first packet says what the robot has
        first = True
        t_state = 0.0
        planning: _Planning | None = None
        engine = self.stand_engine
        pending: float | None = None  # arrival of the packet not yet answered
        last_request = -math.inf  # LoLA time of the last kick request [s]
        try:
            while True:
                try:
                    received = conn.receive_newest(5.0 if first else s.stale_after_s)
                except StaleData as error:
                    raise SafeExit(f"stale data: {error}") from None
                packet = received.packet
                pending = received.arrival_s
                report.count(received.skipped)
                if first:
                    first = False
                    report.robot_config = list(packet.robot_config)
                    start_k = np.clip(to_engine_joints(packet.stiffness), 0.0, 1.0)
                    q_cmd, k_cmd = to_engine_joints(packet.position_rad), start_k.copy()
                now = (report.cycles - 1) * s.cycle_s  # LoLA's clock: its packets, answered or skipped
                readings = sensor_readings(packet, now, self.robot.gravity_mps2)
                report.battery_charge = float(packet.battery[0])
                if np.isfinite(packet.temperature_c).any():
                    hottest = float(np.nanmax(packet.temperature_c))
                    known = report.max_joint_temperature_c
                    report.max_joint_temperature_c = hottest if math.isnan(known) else max(known, hottest)
                tilt = float(np.max(np.abs(packet.angles_rad)))
                report.max_tilt_deg = max(report.max_tilt_deg, math.degrees(tilt))
                if tilt > s.fall_tilt_rad:
                    report.fell = True
                    raise SafeExit(f"fell: torso tilt {math.degrees(tilt):.0f} deg")
                hot = np.flatnonzero(packet.status >= STATUS_VERY_HOT)
                if hot.size:
                    names = ", ".join(LOLA_JOINTS[i] for i in hot)
                    raise SafeExit(f"hot joint: {names} at status {int(packet.status[hot].max())}")

                if state == "ramp":
                    assert start_k is not None
                    step = s.ramp_speed_radps * s.cycle_s * (1 + received.skipped)
                    q_cmd = q_cmd + np.clip(self.stand_q - q_cmd, -step, step)
                    frac = min(1.0, now / s.stiffness_ramp_s) if s.stiffness_ramp_s > 0 else 1.0
                    k_cmd = start_k + frac * (1.0 - start_k)
                    if frac >= 1.0 and np.allclose(q_cmd, self.stand_q, atol=1e-9):
                        report.stiffness_ramp_s = now
                        state, t_state = "stand", now
                elif state == "stand":
                    q_cmd, k_cmd = self._engine_step(engine, readings, received.skipped)
                    standing = now - t_state
                    if request is None:
                        if standing >= stand_s:
                            raise SafeExit("done")
                    elif planning is None and standing >= s.stand_before_kick_s and now - last_request >= every_s:
                        assert self._planner is not None
                        planning = self._planner.submit(request)
                        last_request = now
                        report.kicks_requested += 1
                    elif planning is not None and planning.ready:
                        report.planning_ms = planning.seconds * 1000.0
                        if planning.error is not None:
                            raise SafeExit(f"kick refused: {one_line(planning.error)}")
                        plan = planning.plan
                        assert plan is not None and planning.engine is not None
                        report.ball_x_m, report.ball_y_m = (float(v) for v in plan.ball_xy_m)
                        report.kick_foot = plan.kick_side
                        engine = planning.engine
                        planning = None
                        self._engine_done = False
                        state, t_state = "kick", now
                elif state == "kick":
                    command_done = self._engine_done
                    q_cmd, k_cmd = self._engine_step(engine, readings, received.skipped)
                    if self._engine_done and not command_done:
                        report.kicks_done += 1
                        state, t_state = "after", now
                elif state == "after":
                    q_cmd, k_cmd = self._engine_step(engine, readings, received.skipped)
                    if now - t_state >= s.stand_after_kick_s:
                        if report.kicks_done >= kicks:
                            raise SafeExit("done")
                        state, t_state = "stand", now
                self._state, self._planning_now = state, planning is not None and not planning.ready
                self._send(conn, q_cmd, k_cmd, received.arrival_s)
                pending = None
        except SafeExit as exit_:
            report.exit_reason = str(exit_)
            self._soft_exit(conn, q_cmd, k_cmd, pending)
        except LolaLost as error:
            report.exit_reason = f"socket lost: {error}"
        except ProtocolError as error:
            report.exit_reason = f"bad packet: {error}"
            self._soft_exit(conn, q_cmd, k_cmd, pending)
        except KeyboardInterrupt:
            report.exit_reason = "interrupted"
            self._soft_exit(conn, q_cmd, k_cmd, pending)
            raise

    def _engine_step(self, engine: KickEngine, readings: SensorReadings, skipped: int) -> tuple[np.ndarray, np.ndarray]:
        """One engine tick, and one more per missed cycle (the engine's clock is its tick count)."""
        command = None
        for _ in range(1 + min(skipped, self.settings.max_catch_up)):
            command = engine.step(readings)
        assert command is not None
        self._engine_done = command.done
        return np.asarray(command.positions_rad, dtype=float), np.asarray(command.stiffness, dtype=float)

    def _send(self, conn: LolaConnection, q: np.ndarray, k: np.ndarray, arrival_s: float) -> None:
        if self._last_sent is not None:  # never faster than the servos' speed limits (a switch of engines)
            q = self._last_sent + np.clip(q - self._last_sent, -self._max_step, self._max_step)
        q_safe, k_safe = safe_command(q, k, self.lower, self.upper)
        self._last_sent = q_safe
        data = encode_actuator_packet(ActuatorPacket(to_lola_joints(q_safe), to_lola_joints(k_safe)))
        conn.send(data)
        latency = time.monotonic() - arrival_s
        self.report.replies += 1
        self.report.latencies_s.append(latency)
        if latency > self.settings.cycle_s:
            self.report.missed_deadlines += 1
            if len(self.report.late_replies) < 50:
                self.report.late_replies.append({"cycle": self.report.cycles, "state": self._state,
                                                 "latency_ms": latency * 1000.0,
                                                 "planning": self._planning_now})

    def _soft_exit(self, conn: LolaConnection, q: np.ndarray, k: np.ndarray, pending: float | None) -> None:
        """Ramp every stiffness to 0 within ``soft_ramp_s``, one packet a cycle (the first answers ``pending``).

        The targets are held while the stiffness falls; the last packet, at stiffness 0, carries the
        measured angles (so that nothing jumps when stiffness comes back). If LoLA stops sending, one
        limp packet is tried.
        """
        s = self.settings
        cycles = max(1, int(math.ceil(s.soft_ramp_s / s.cycle_s)))
        k_start = np.clip(np.nan_to_num(k, nan=0.0), 0.0, 1.0)
        target = q
        try:
            for i in range(1, cycles + 1):
                if pending is None:
                    received = conn.receive_newest(s.stale_after_s)
                    self.report.count(received.skipped)
                    pending = received.arrival_s
                    if i == cycles:  # limp: the measured angles, so that nothing jumps when stiffness returns
                        target = to_engine_joints(received.packet.position_rad)
                self._send(conn, target, k_start * (1.0 - i / cycles), pending)
                pending = None
        except (LolaLost, StaleData, ProtocolError):
            try:  # LoLA stopped sending: one last limp command, if the socket still takes it
                zero = np.zeros(len(JOINT_NAMES))
                limp = safe_command(target, zero, self.lower, self.upper)[0]
                conn.send(encode_actuator_packet(ActuatorPacket(to_lola_joints(limp), np.zeros(len(LOLA_JOINTS)))))
            except (LolaLost, ProtocolError):
                pass
