"""One kick episode in the simulator and its metrics (DESIGN §4, §5).

The robot starts standing with the ball where the plan puts it; the engine runs
the kick; the simulation goes on, the engine balancing the robot on both feet, until
the ball stops and at least ``STAND_AFTER_S`` after the kick (or a time cap).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from omnikick._jit import jit
from omnikick.errors import ParameterError, SimulationError
from omnikick.interface import JointCommand
from omnikick.kick.engine import KickEngine, Telemetry
from omnikick.kick.parameters import KickParameters
from omnikick.kick.phases import Phase
from omnikick.kick.planner import KickPlan, KickRequest
from omnikick.robot.nao import Side, nao_h25
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile, servo_profile
from omnikick.sim.ball import BallRollout
from omnikick.sim.simulation import GroundTruth, Simulation

#: The metrics of one episode, in the order they are printed.
METRIC_KEYS: tuple[str, ...] = (
    "ball_distance_m", "ball_direction_deg", "direction_error_deg", "fell", "zmp_error_max_m",
    "zmp_error_rms_m", "com_error_max_m", "kick_duration_s", "foot_speed_at_contact_mps", "energy_j",
    "peak_torque_ratio", "peak_speed_ratio", "rms_torque_ratio", "servo",
)
STAND_AFTER_S = 2.0  # the ball is followed at least this long after the kick, the robot too if it fell
SETTLE_S = 0.2  # stand still before the kick starts
#: After the kick the robot is *still* once every speed of its free joint stays under STILL_SPEED
#: [m/s, rad/s] and every joint's under STILL_JOINT_SPEED [rad/s] for STILL_TICKS control ticks, with
#: its CoM's ground projection at least STILL_MARGIN_M inside the convex hull of its floor contacts:
#: at rest in static equilibrium, it cannot fall any more, and the episode stops simulating it. The
#: engine goes on balancing after the kick, and with sensor noise its commands jitter: the joints'
#: threshold leaves room for that (measured: up to 0.055 rad/s, the torso below 0.02 m/s).
STILL_SPEED = 0.02
STILL_JOINT_SPEED = 0.1
STILL_TICKS = 20
STILL_MARGIN_M = 0.01
#: A rolling ball is finished without the robot only this far [m] from both soles, rolling away from them.
BALL_CLEAR_M = 0.3
BALL_STOPPED_MPS = 0.01
MAX_ROLL_S = 12.0  # cap on the time the ball may roll after the kick
SINGLE_SUPPORT_N = 2.0  # the kick foot's FSRs read less than this in single support
#: Sensor reads after the kick foot first touches the ball that the ``..._outside_impact_m`` errors leave out:
#: the read that ends the control period of the touch, and the next. With the soft, unwedged ball of
#: :mod:`omnikick.sim.mjcf` the impact moves the support foot's true centre of pressure by 0.5–0.9 cm
#: (measured at every physics step; the history of the ball model: docs/measurements.md).
IMPACT_READS = 2


@dataclass
class Trace:
    """Per control tick, for plots: ground truth and the engine's telemetry."""

    time_s: list[float] = field(default_factory=list)
    telemetry: list[Telemetry] = field(default_factory=list)
    com_true: list[np.ndarray] = field(default_factory=list)
    cop_true: list[np.ndarray | None] = field(default_factory=list)
    kick_sole_true: list[np.ndarray] = field(default_factory=list)
    ball: list[np.ndarray] = field(default_factory=list)
    ball_touch: list[bool] = field(default_factory=list)  # a foot touched the ball in the period before
    joint_speed: list[np.ndarray] = field(default_factory=list)  # (26,) [rad/s]
    joint_torque: list[np.ndarray] = field(default_factory=list)  # (26,) servo torques [N·m]
    #: the servo profile's kind and, per joint (26,), its stall torque [N·m] and no-load speed [rad/s]
    servo_kind: str = ""
    stall_torque_nm: np.ndarray = field(default_factory=lambda: np.zeros(0))
    no_load_speed_radps: np.ndarray = field(default_factory=lambda: np.zeros(0))


@dataclass(frozen=True)
class EpisodeMetrics(Mapping[str, float | bool | str]):
    """What one kick episode measured; also a read-only mapping of these names (for JSON and tables).

    Attributes:
        ball_distance_m: how far the ball's centre moved on the floor, from before the kick to where it stopped [m].
        ball_direction_deg: the direction of that displacement in the ground frame [deg] (NaN if it did not move).
        direction_error_deg: |ball direction − requested direction|, wrapped to [0, 180] [deg] (180 if it did not move).
        fell: the torso tilted more than 45° or came below 0.20 m at any time of the episode.
        zmp_error_max_m: largest |ZMP from the foot sensors − ZMP reference| in single support [m].
        zmp_error_rms_m: RMS of the same [m].
        cop_error_max_m: largest |true centre of pressure − ZMP reference| in single support [m].
        cop_error_rms_m: RMS of the same [m].
        zmp_error_max_outside_impact_m: ``zmp_error_max_m`` without the sensor reads of the ball's impact [m].
        cop_error_max_outside_impact_m: ``cop_error_max_m`` without the same reads [m].
        com_error_max_m: largest horizontal |true CoM − the engine's CoM target| until the engine is done [m].
        kick_duration_s: from the start of the kick to the start of the shift back onto both feet [s].
        foot_speed_at_contact_mps: the kick sole's speed at its first touch of the ball [m/s] (0: no touch in the kick).
        energy_j: Σ |τ · q̇| dt over the servos, from the kick's start to the episode's end [J].
        hold_s: how long the robot was simulated after the engine said done, until it stood still [s].
        peak_torque_ratio: the largest |τ| of any servo ÷ that servo's stall torque in the profile, from the kick's
            start to the episode's end (sampled at the control ticks) [-].
        peak_speed_ratio: the largest |q̇| of any servo ÷ its no-load speed, over the same time [-].
        rms_torque_ratio: the RMS torque of the support leg's HipRoll from the kick's start until the engine is
            done ÷ its motor's continuous rating [-] (above 1: the motor heats up).
        envelope_margin_ratio: the planned strike's least margin in the kick leg's torque–speed envelope, by the
            planner's inverse dynamics (:mod:`omnikick.kick.envelope`: 0 on it, negative beyond it) [-].
        planned_speed_ratio: the planned strike's largest kick-leg joint speed ÷ that drive's no-load speed [-].
        envelope_stretch_ratio: the factor the planner stretched the strike's duration by to keep the margin (1: none) [-].
        servo: the name of the simulated servo profile (:mod:`omnikick.robot.servos`).
        ground_strike: the kick foot pressed on the floor (more than 2 N) during the retract, strike or return phase,
            where it should be in the air.
        recovery_step: the direction of the step the engine took to catch a push (``"none"``: the kick went on).
        kick_foot: ``"left"`` or ``"right"``.
        surface: the part of the foot that struck (``"front"``, ``"inner"``, ``"outer"``, ``"heel"``).
        ball_x_m: the planned ball position's x in the ground frame [m].
        ball_y_m: its y [m].
        direction_deg: the requested kick direction [deg].

    """

    ball_distance_m: float
    ball_direction_deg: float
    direction_error_deg: float
    fell: bool
    zmp_error_max_m: float
    zmp_error_rms_m: float
    cop_error_max_m: float
    cop_error_rms_m: float
    zmp_error_max_outside_impact_m: float
    cop_error_max_outside_impact_m: float
    com_error_max_m: float
    kick_duration_s: float
    foot_speed_at_contact_mps: float
    energy_j: float
    hold_s: float
    peak_torque_ratio: float
    peak_speed_ratio: float
    rms_torque_ratio: float
    envelope_margin_ratio: float
    planned_speed_ratio: float
    envelope_stretch_ratio: float
    servo: str
    ground_strike: bool
    recovery_step: str
    kick_foot: str
    surface: str
    ball_x_m: float
    ball_y_m: float
    direction_deg: float

    def __getitem__(self, key: str) -> float | bool | str:
        if key not in _METRIC_FIELDS:
            raise KeyError(key)
        value: float | bool | str = getattr(self, key)
        return value

    def __iter__(self) -> Iterator[str]:
        return iter(_METRIC_FIELDS)

    def __len__(self) -> int:
        return len(_METRIC_FIELDS)


_METRIC_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(EpisodeMetrics))


@dataclass
class EpisodeResult:
    """One episode: its :class:`EpisodeMetrics`, the plan, and the per-tick trace when recorded."""

    metrics: EpisodeMetrics
    plan: KickPlan
    trace: Trace | None


def wrap_deg(a: float) -> float:
    """Angle wrapped to (−180, 180] [deg]."""
    return -math.remainder(-a, 360.0)


def run_kick(request: KickRequest, params: KickParameters | None = None, seed: int = 0, record: bool = False,
             on_tick: Callable[[Simulation], None] | None = None,
             sim_factory: Callable[..., Simulation] | None = None, control_dt_s: float = 0.01,
             servo: str | ServoProfile = DEFAULT_SERVO) -> EpisodeResult:
    """Run one kick episode and measure it.

    Args:
        request: the kick to make.
        params: kick parameters (package defaults if None).
        seed: seed of the simulator.
        record: keep a per-tick :class:`Trace` for plots.
        on_tick: called after every control tick (e.g. to render video frames).
        sim_factory: builds the :class:`Simulation`, with its arguments: the robot table (the NAO H25's,
            :func:`~omnikick.robot.nao.nao_h25`, which the engine uses too) and the keywords
            ``control_dt_s``, ``ball_xy``, ``seed``, ``servo``. A simulator of another body (model error,
            :mod:`omnikick.sim.perturbations`) is one that builds its own robot table from it.
        control_dt_s: the engine's and the simulator's control period [s] (0.012: the NAO V6's LoLA cycle).
        servo: the simulated servo profile, or its name (``sim_factory`` gets it as ``servo=``).

    """
    robot = nao_h25()
    engine = KickEngine(robot, params, control_dt_s=control_dt_s, servo=servo)  # it balances on after the kick
    plan = engine.start(request)
    factory = sim_factory or Simulation
    sim = factory(robot, control_dt_s=engine.dt, ball_xy=tuple(plan.ball_xy_m), seed=seed,
                  servo=servo_profile(servo))
    sim.reset(engine.stand_q)
    stand = JointCommand(engine.stand_q.copy(), np.ones_like(engine.stand_q), Phase.IDLE.value)
    sim.apply(stand)
    for _ in range(int(round(SETTLE_S / engine.dt))):
        sim.step()
    ball_start = sim.truth().ball_pos_m
    if ball_start is None:
        raise SimulationError("the kick episode's simulator has no ball")
    trace = Trace() if record else None
    if trace is not None:
        ratings = [sim.servo.joint(j) for j in robot.joints]
        trace.servo_kind = sim.servo.kind
        trace.stall_torque_nm = np.array([r.stall_torque_nm for r in ratings])
        trace.no_load_speed_radps = np.array([r.no_load_speed_radps for r in ratings])
    kick, dt = plan.kick_side, engine.dt
    fell = False
    ground_strike = False
    energy = 0.0
    contact_speed: float | None = None
    kick_end_s: float | None = None
    zmp_err: list[float] = []
    cop_err: list[float] = []  # the same, with the true centre of pressure of the floor contacts
    zmp_steady: list[float] = []  # both without the reads of the ball's impact (IMPACT_READS)
    cop_steady: list[float] = []
    reads = 0  # sensor reads so far
    impact_read: int | None = None  # index of the first read after the foot met the ball
    com_err: list[float] = []
    # the loop reads only a few ground-truth fields per tick: a simulator whose truth() is the stock one
    # gives them without building a whole GroundTruth (the same values)
    light = type(sim).truth is Simulation.truth and trace is None
    prev_sole = sim.truth().sole_pos_m[kick]
    load = _ServoLoad(sim, "RHipRoll" if kick == "left" else "LHipRoll")
    t0 = sim.time_s
    command_done = False
    while not command_done:
        sensors = sim.read_sensors()
        reads += 1
        command = engine.step(sensors)
        tel = engine.last
        kick_load = float(np.asarray(sensors.fsr_left_n if kick == "left" else sensors.fsr_right_n).sum())
        single = (tel is not None and not command.done and tel.phase.single_support and tel.zmp_measured is not None
                  and kick_load < SINGLE_SUPPORT_N)  # a tick of the ZMP errors' window
        # in it, the true CoP at the instant the sensors were read (the simulator has not moved since),
        # where the kick foot truly bears nothing (a perturbed simulator's FSRs may be late)
        cop_now = sim.centre_of_pressure() if single and sim.foot_normal_force_n(kick) < SINGLE_SUPPORT_N else None
        sim.apply(command)
        sim.step()
        truth = None if light else sim.truth()
        if on_tick is not None:
            on_tick(sim)
        fell = fell or sim.fell()
        energy += sim.joint_power_w() * dt
        load.sample(support=not command.done)
        sole = sim.sole_position(kick) if truth is None else truth.sole_pos_m[kick]
        if contact_speed is None and (sim.ball_foot_contact() if truth is None else truth.ball_foot_contact):
            contact_speed = _norm(sole - prev_sole) / dt
            sim.watch_ball_contact = False  # only the first touch is measured
            impact_read = reads + 1
        prev_sole = sole
        command_done = command.done
        if tel is not None and not command_done:
            if tel.phase in (Phase.RETRACT, Phase.KICK, Phase.RETURN) and _foot_on_floor(sim, kick):
                ground_strike = True
            if single:
                zmp_err.append(_norm(tel.zmp_measured - tel.zmp_ref))
                if cop_now is not None:
                    cop_err.append(_norm(cop_now[:2] - tel.zmp_ref))
                if impact_read is None or not impact_read <= reads < impact_read + IMPACT_READS:
                    zmp_steady.append(zmp_err[-1])
                    if cop_now is not None:
                        cop_steady.append(cop_err[-1])
            com = sim.com_position() if truth is None else truth.com_m
            com_err.append(_norm(com[:2] - tel.com_target))
            if kick_end_s is None and tel.phase in (Phase.SHIFT_BACK, Phase.STAND, Phase.DONE):
                kick_end_s = sim.time_s - t0
            if trace is not None and truth is not None:
                _record(trace, sim.time_s - t0, tel, truth, kick)
    # the kick is over: the engine keeps the robot balanced while the ball rolls out
    done_at = sim.time_s
    still_ticks = 0  # control ticks in a row with the robot's speeds under STILL_SPEED, STILL_JOINT_SPEED
    rollout: BallRollout | None = None
    ball_end: np.ndarray | None
    while True:
        sim.apply(engine.step(sim.read_sensors()))
        sim.step()
        if on_tick is not None:
            on_tick(sim)
        fell = fell or sim.fell()
        energy += sim.joint_power_w() * dt
        load.sample(support=False)
        if contact_speed is None and (sim.ball_foot_contact() if light else sim.truth().ball_foot_contact):
            contact_speed = 0.0
            sim.watch_ball_contact = False
        after = sim.time_s - done_at
        if after >= MAX_ROLL_S or (fell and after >= STAND_AFTER_S):
            break
        if fell:
            continue
        root, joints = sim.robot_speeds_max()
        still_ticks = still_ticks + 1 if root < STILL_SPEED and joints < STILL_JOINT_SPEED else 0
        if still_ticks < STILL_TICKS or sim.support_margin_m() < STILL_MARGIN_M:
            continue
        # the robot stands still, in static equilibrium: it will not fall any more
        stopped = sim.ball_speed_mps() < BALL_STOPPED_MPS
        if stopped and after >= STAND_AFTER_S:
            break
        if on_tick is None and (_ball_rolls_clear(sim) or (stopped and not sim.ball_foot_contact())):
            rollout = BallRollout(sim.model, sim.data, sim.substeps)
            break
    hold_s = sim.time_s - done_at
    if rollout is not None:  # the rest of the roll without the robot, to the same end as with it
        while rollout.time_s - done_at < MAX_ROLL_S and not (
                rollout.speed_mps() < BALL_STOPPED_MPS and rollout.time_s - done_at >= STAND_AFTER_S):
            rollout.step()
        ball_end = rollout.position_m()
    else:
        ball_end = sim.truth().ball_pos_m
    if ball_end is None:
        raise SimulationError("the kick episode's simulator has no ball")
    disp = ball_end[:2] - ball_start[:2]
    distance = float(np.linalg.norm(disp))
    direction = math.degrees(math.atan2(disp[1], disp[0])) if distance > 1e-6 else float("nan")
    # the request wrapped first: a direction of 1e16° or more would lose every digit of the difference
    error = abs(wrap_deg(direction - wrap_deg(request.direction_deg))) if distance > 1e-6 else 180.0
    metrics = EpisodeMetrics(
        ball_distance_m=distance,
        ball_direction_deg=direction,
        direction_error_deg=error,
        fell=bool(fell),
        zmp_error_max_m=max(zmp_err) if zmp_err else float("nan"),
        zmp_error_rms_m=float(np.sqrt(np.mean(np.square(zmp_err)))) if zmp_err else float("nan"),
        cop_error_max_m=max(cop_err) if cop_err else float("nan"),
        cop_error_rms_m=float(np.sqrt(np.mean(np.square(cop_err)))) if cop_err else float("nan"),
        zmp_error_max_outside_impact_m=max(zmp_steady) if zmp_steady else float("nan"),
        cop_error_max_outside_impact_m=max(cop_steady) if cop_steady else float("nan"),
        com_error_max_m=max(com_err) if com_err else float("nan"),
        kick_duration_s=kick_end_s if kick_end_s is not None else float("nan"),
        foot_speed_at_contact_mps=contact_speed if contact_speed is not None else 0.0,
        energy_j=energy,
        hold_s=hold_s,
        peak_torque_ratio=load.peak_torque_ratio,
        peak_speed_ratio=load.peak_speed_ratio,
        rms_torque_ratio=load.rms_torque_ratio,
        envelope_margin_ratio=plan.envelope.margin if plan.envelope is not None else float("nan"),
        planned_speed_ratio=plan.envelope.peak_speed_ratio if plan.envelope is not None else float("nan"),
        envelope_stretch_ratio=plan.envelope.stretch if plan.envelope is not None else 1.0,
        servo=sim.servo.name,
        ground_strike=bool(ground_strike),
        recovery_step=engine.recovery.direction if engine.recovery is not None else "none",
        kick_foot=plan.kick_side,
        surface=plan.surface,
        ball_x_m=float(plan.ball_xy_m[0]),
        ball_y_m=float(plan.ball_xy_m[1]),
        direction_deg=float(request.direction_deg),
    )
    return EpisodeResult(metrics, plan, trace)


class _ServoLoad:
    """The servos' torque and speed against the profile's ratings, sampled once per control tick."""

    def __init__(self, sim: Simulation, support_hip_roll: str) -> None:
        self.sim = sim
        self._inv_stall = 1.0 / sim.stall_torque_nm
        self._inv_speed = 1.0 / sim.no_load_speed_radps
        self._hip = sim.actuator_names.index(support_hip_roll)
        self._rating = float(sim.continuous_torque_nm[self._hip])
        self.peak_torque_ratio = 0.0
        self.peak_speed_ratio = 0.0
        self._square_sum = 0.0
        self._samples = 0

    def sample(self, support: bool) -> None:
        torque = self.sim.actuator_torques()
        self.peak_torque_ratio = _peak_ratio(torque, self._inv_stall, self.peak_torque_ratio)
        self.peak_speed_ratio = _peak_ratio(self.sim.actuator_speeds(), self._inv_speed, self.peak_speed_ratio)
        if support:
            self._square_sum += float(torque[self._hip]) ** 2
            self._samples += 1

    @property
    def rms_torque_ratio(self) -> float:
        return math.sqrt(self._square_sum / self._samples) / self._rating if self._samples else float("nan")


@jit
def _peak_ratio(values: np.ndarray, inv_rating: np.ndarray, peak: float) -> float:
    """``max(peak, float(np.max(np.abs(values) * inv_rating)))`` in one pass: a NaN anywhere keeps ``peak``."""
    largest = -math.inf
    for i in range(values.shape[0]):
        v = abs(values[i]) * inv_rating[i]
        if math.isnan(v):
            return peak
        if v > largest:
            largest = v
    return largest if largest > peak else peak


def _norm(v: np.ndarray) -> float:
    """``float(np.linalg.norm(v))`` of a real vector: its ``sqrt(v·v)``, without the dispatch."""
    v = np.asarray(v)
    if v.ndim != 1 or v.dtype != np.float64:
        return float(np.linalg.norm(v))
    return math.sqrt(float(v.dot(v)))


def _ball_rolls_clear(sim: Simulation) -> bool:
    """The ball is more than BALL_CLEAR_M from both soles and moving away from each: it cannot meet the robot again.

    On a flat floor a free ball rolls on a straight line and slows down, so once its velocity points away
    from both feet its distance to them only grows.
    """
    ball = sim.ball_position()
    velocity = sim.ball_velocity()
    for side in ("left", "right"):
        offset = ball[:2] - sim.sole_position(side)[:2]
        if _norm(offset) < BALL_CLEAR_M or float(offset @ velocity[:2]) <= 0.0:
            return False
    return True


def _foot_on_floor(sim: Simulation, side: Side) -> bool:
    """The kick foot presses on the floor (more than 2 N)."""
    if type(sim).foot_contacts is Simulation.foot_contacts:
        return sim.foot_normal_force_n(side) > 2.0  # the same number without the per-foot records
    return sim.foot_contacts()[side].normal_force_n > 2.0


def _record(trace: Trace, t: float, tel: Telemetry, truth: GroundTruth, kick: str) -> None:
    trace.time_s.append(t)
    trace.telemetry.append(tel)
    trace.com_true.append(truth.com_m.copy())
    trace.cop_true.append(None if truth.cop_m is None else truth.cop_m.copy())
    trace.kick_sole_true.append(truth.sole_pos_m[kick].copy())
    trace.ball.append(np.zeros(3) if truth.ball_pos_m is None else truth.ball_pos_m.copy())
    trace.ball_touch.append(bool(truth.ball_foot_contact))
    trace.joint_speed.append(truth.joint_velocities_radps.copy())
    trace.joint_torque.append(truth.joint_torques_nm.copy())


def kick_sim_factory(level: float) -> Callable[..., Simulation] | None:
    """The simulator factory of ``omnikick kick --perturb LEVEL``: None (plain simulator) for level 0."""
    from omnikick.sim.perturbations import Perturbations, sim_factory

    if not (math.isfinite(level) and level >= 0.0):
        raise ParameterError(f"perturbation level must be a finite number >= 0, got {level!r}", field="level")
    return None if level == 0.0 else sim_factory(Perturbations().scaled(level))
