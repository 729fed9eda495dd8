"""The kick engine: ``KickEngine.step(sensors) -> command`` at a fixed control period.

Pure: no simulator, no I/O, no global state; the same inputs give the same outputs. A tick
(DESIGN §2, §3) is a pipeline of stages (:mod:`omnikick.kick.stages`), each owning its state:

1. the phase running (:mod:`omnikick.kick.phases`) gives the kick-foot target; a push the
   support foot cannot hold gives the kick up for a recovery step (:mod:`omnikick.kick.recovery`);
   the foot aids adjust the target to what the feet feel;
2. the measurement and the observer (Kalman filter) fuse the CoM from forward kinematics of the
   measured joints with the FSR ZMP (paper eq. 5);
3. the preview controller (paper §3.2) advances the planned CoM on the plan's reference
   (:mod:`omnikick.kick.references`); the CoM–ZMP feedback and the capture-point feedback
   offset the CoM target from it;
4. the CoM placement (``exact`` or ``two-link``, paper §4) finds the torso position that puts
   the CoM there, and analytic leg IK both legs' joints;
5. the joint limits clamp them to the joint and speed limits;
6. the ankle ZMP control and the gyro damping add the support ankle's offsets to the command sent,
   the strike's timing (:mod:`omnikick.kick.timing`) the kick foot's pitch.

Steps 2–7 run as one compiled call (:mod:`omnikick.kick.control`) in the usual case, with the same
arithmetic as the stages. The support sole stays where it stood; G is the stand pose's ground frame.
"""

from __future__ import annotations

import math

import numpy as np

from omnikick.balance.observer import ComKalmanFilter, ObserverNoise
from omnikick.balance.preview import PreviewController, preview_gains
from omnikick.errors import ParameterError
from omnikick.interface import SensorReadings
from omnikick.kick import recovery as push_recovery
from omnikick.kick.control import BalanceResult, BalanceStages, CommandTick, FusedTick
from omnikick.kick.dry_run import DryRun
from omnikick.kick.model import LegModel
from omnikick.kick.parameters import KickParameters, default_parameters
from omnikick.kick.phases import Clock, KickMotion, KickPhase, Phase, PhaseTimeline, Shift
from omnikick.kick.phases.motion import PLANNED, Done
from omnikick.kick.phases.recover import Recover
from omnikick.kick.planner import KickPlan, KickPlanner, KickRequest
from omnikick.kick.references import ZmpReferences, zmp_references
from omnikick.kick.sensor_guard import SensorGuard
from omnikick.kick.stages.ankle import AnkleZmpControl, GyroDamping, ankle_roll_stiffness, roll_shares
from omnikick.kick.stages.feedback import CapturePointFeedback, ComZmpFeedback, FeedbackInputs
from omnikick.kick.stages.foot_aids import LandingAid, UnloadAid
from omnikick.kick.stages.limits import JointLimits
from omnikick.kick.stages.measurement import Measurement
from omnikick.kick.stages.placement import ComPlacement, PlacementInputs, Posture
from omnikick.kick.stages.sag import SagCompensation
from omnikick.kick.stages.stillness import Stillness
from omnikick.kick.stages.tracking import FootTracking, tracking_lags_s
from omnikick.kick.stages.yaw_lead import YawLead, hip_yaw_lag_s
from omnikick.kick.telemetry import KickCommand, Telemetry
from omnikick.kinematics import tick
from omnikick.kinematics.forward import Kinematics
from omnikick.kinematics.leg_ik import LegIK
from omnikick.robot.nao import JOINT_INDEX, RobotModel, nao_h25
from omnikick.robot.posture import bent_knee_stand
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile
from omnikick.trajectory.via_spline import ViaPointTrajectory

KICK_ANKLE_PITCH = {"left": JOINT_INDEX["LAnklePitch"], "right": JOINT_INDEX["RAnklePitch"]}
HIP_YAW_PITCH = (JOINT_INDEX["LHipYawPitch"], JOINT_INDEX["RHipYawPitch"])  # one motor

__all__ = ["KickCommand", "KickEngine", "Telemetry"]


class KickEngine:
    """One kick at a time; between kicks it holds the stand pose.

    Args:
        robot: the robot table (the controller's model; never the simulator's truth).
        params: kick parameters (defaults from the packaged file); read by each :meth:`start`.
        control_dt_s: control period [s].
        stand_q: the stand pose (26,) the kick starts from and returns to.
        com_iterations: torso corrections per tick of the exact CoM method.
        fused: run steps 2–7 as one compiled call where it applies, else steps 6–7 at least
            (:mod:`omnikick.kick.control`); False runs every tick stage by stage (the same results: the
            compiled calls' test oracle).
        servo: the robot's servo profile (name or :class:`~omnikick.robot.servos.ServoProfile`): the planner
            checks each strike against its torque–speed envelope (:mod:`omnikick.kick.envelope`).

    ``balance_after_kick`` (attribute, default True): after the kick's last phase, or a push-recovery
    step, ``step`` goes on running the stand phase's feedback (observer, preview, CoM–ZMP feedback,
    ankle control, gyro damping, sag compensation) with both feet where they landed, and says ``done``
    (:class:`omnikick.kick.phases.PostKickStand`, :class:`omnikick.kick.phases.recover.RecoveredStand`),
    for as long as it is called. False: the engine
    holds the last pose open loop after the kick instead (the behaviour before; a robot that is
    still rocking may then fall).

    """

    def __init__(self, robot: RobotModel | None = None, params: KickParameters | None = None,
                 control_dt_s: float = 0.01, stand_q: np.ndarray | None = None, com_iterations: int = 1,
                 fused: bool = True, servo: str | ServoProfile = DEFAULT_SERVO) -> None:
        if not (math.isfinite(control_dt_s) and 0.001 <= control_dt_s <= 0.05):
            raise ParameterError(f"control period {control_dt_s} s is outside [0.001, 0.05] s", field="control_dt_s")
        if com_iterations < 1:
            raise ParameterError(f"com_iterations must be >= 1, got {com_iterations}", field="com_iterations")
        self.robot = robot or nao_h25()
        self.params = params or default_parameters()
        self.dt = control_dt_s
        self.com_iterations = com_iterations
        self.fused = fused
        self.kin = Kinematics(self.robot)
        self.ik = LegIK(self.kin)
        self.stand_q = np.array(bent_knee_stand() if stand_q is None else stand_q, dtype=float)
        self._full_stiffness = np.ones_like(self.stand_q)  # every command's stiffness (copied: np.ones_like costs more)
        self.planner = KickPlanner(self.robot, self.kin, self.ik, self.stand_q, self.params, servo)
        self.stand = self.planner.stand
        self.stand_com_g = self.stand.torso_xyz + self.stand.com_in_torso
        self.model = LegModel.of(self.robot, self.kin, self.ik, self.dt)
        self._guard = SensorGuard(self.robot)
        self.plan: KickPlan | None = None
        self.timeline: PhaseTimeline | None = None
        self.motion: KickMotion | None = None  # the plan's phases' kick-foot motion
        self._phase: KickPhase | None = None  # the phase running
        self._planned: dict[Phase, KickPhase] = {}  # one of each planned phase, for kick_sole_target
        self._targets: list[tuple[Phase, np.ndarray, float]] = []  # the dry run's kick-foot targets per tick
        self._pitches: list[float] = []  # the kick foot's pitch per tick [rad] (omnikick.kick.timing)
        self._tick = 0
        self.last: Telemetry | None = None  # the last tick's telemetry (also in its command)
        self.balance_after_kick = True
        self._make_stages()

    def _make_stages(self) -> None:
        """The stages of the tick, for the current parameters, at the stand pose."""
        b, g, dt = self.params.balance, self.robot.gravity_mps2, self.dt
        omega = math.sqrt(g / b.com_height_m)
        self.gains = preview_gains(dt, b.com_height_m, b.q, b.r, b.preview_steps, g)
        self.measurement = Measurement(self.model, b.fsr_contact_n)
        noise = ObserverNoise(b.kalman_com_noise_m, b.kalman_zmp_noise_m, b.kalman_jerk_noise_mps3)
        self.observer = ComKalmanFilter(dt, b.com_height_m, g, noise, initial_com_xy=self.stand_com_g[:2])
        self.preview = PreviewController(self.gains, self.stand_com_g[:2])
        self.references = ZmpReferences.empty(self.gains)
        self.feedback = ComZmpFeedback(b, omega, dt)
        self.capture_point = CapturePointFeedback(b, omega)
        self.placement = ComPlacement(self.kin, self.model, self.stand, self.stand_q, self.com_iterations)
        self.limits = JointLimits(self.model)
        self.ankle = AnkleZmpControl(b, dt)
        self.gyro = GyroDamping(b, self.limits, ankle_roll_stiffness(self.robot, self.planner.servo))
        self.unload = UnloadAid(self.params.foot, dt)
        self.landing = LandingAid(self.params.foot, self.model, self.stand)
        self.push = push_recovery.PushDetector(dt, omega, self.params.recovery)
        self.posture = Posture(self.kin, self.model, self.stand_q.copy())
        self.sag = SagCompensation(dt, b.sag_compensation_s, b.sag_max_offset_rad, b.sag_plausible_factor)
        self.stillness = Stillness(b, dt)
        self.yaw_lead = YawLead(self.params.foot, hip_yaw_lag_s(self.robot, self.planner.servo), dt)
        self.tracking = FootTracking(self.params.foot, self.model, self.stand,
                                     tracking_lags_s(self.robot, self.planner.servo), dt)
        self._sent = self.posture.q.copy()  # the command meant last: the posture plus the ankle offsets
        self._command = self._sent.copy()  # the command last sent: that plus the sag offsets
        self._fused_tick = FusedTick(BalanceStages(self.measurement, self.observer, self.preview, self.feedback,
                                                   self.placement), self.model, self.stand, b, dt)
        self._command_tick = CommandTick(self.ankle, self.gyro, self.model)
        self._use_fused = False

    # -- planning --------------------------------------------------------------
    def natural_ball(self, direction_deg: float, foot: str = "auto") -> np.ndarray:
        """Where the planner wants the ball for a kick towards ``direction_deg`` (ground frame, (2,) [m]).

        The plan's ``ball_xy_m`` for a request without a ball; nothing of the engine changes.
        """
        return self.planner.plan(KickRequest(direction_deg, None, foot)).ball_xy_m.copy()  # type: ignore[arg-type]

    def start_stand(self) -> KickPlan:
        """Balance on both feet at the stand pose, with no kick: the stand phase's feedback from the first step.

        A forward kick's plan is made (its stand phase is the reference: the ZMP between the feet,
        both soles at their stand spots) and the engine starts past its end, with
        ``balance_after_kick`` on, so that every ``step`` runs the closed-loop stand and says ``done``.
        """
        plan = self.start(KickRequest(0.0))
        self._tick = int(math.ceil(self.motion_of().timeline.total_s / self.dt))
        self.balance_after_kick = True
        self.stillness.settled = True  # no kick to wait for
        return plan

    def start(self, request: KickRequest) -> KickPlan:
        """Plan a kick from the stand pose; the next ``step`` calls execute it."""
        plan = self.planner.plan(request)
        p = self.params
        self._make_stages()
        self.plan = plan
        self.timeline = PhaseTimeline.from_parameters(p, plan.duration_s)
        spline = ViaPointTrajectory.from_fractions(plan.retraction_m, plan.end_m, plan.duration_s,
                                                   p.kick.percent, p.via_fractions)
        self.motion = motion = KickMotion(plan, self.timeline, spline, p.foot.return_blend_s)
        self._planned = {kind: cls(motion) for kind, cls in PLANNED.items()}
        self._phase = Shift(motion)
        self.measurement.configure(plan.support_side, self.stand.sole_xyz[plan.support_side])
        self.placement.configure(plan, p.balance.com_method)
        self.unload.configure(plan, self.timeline)
        self.landing.configure(plan, self.timeline)
        self.tracking.configure(plan, self.timeline)
        n = int(math.ceil(self.timeline.total_s / self.dt)) + 1
        times = np.arange(n + self.gains.n_preview) * self.dt
        desired = zmp_references(times, self.timeline, self.stand_com_g[:2], plan.zmp_support_m)
        tracked = desired.copy()  # what the preview tracks
        # the kick-foot targets and pitches (pure functions of t): also the step's, at the same times
        self._targets = [self.kick_sole_target(k * self.dt) for k in range(n)]
        self._pitches = [(self._planned.get(kind) or Done(motion)).foot_pitch(k * self.dt)
                         for k, (kind, _, _) in enumerate(self._targets)]
        dry_run = DryRun(self.kin, self.model, self.placement, self.limits, self.gains, p.balance,
                         (self.stand, self.stand_q))
        deviation, psi = dry_run.run(plan, tracked, self._targets, self.dt, self.robot.gravity_mps2)
        tracked[:n] -= p.balance.multibody_compensation * deviation
        self.references = ZmpReferences(tracked, desired, psi, self.gains)
        # the usual case runs steps 2–5 in one kernel; the two-link method, the capture-point
        # feedback (the kernel has neither) or a reference the preview would reject, stage by stage
        self._use_fused = self.fused and self.references.finite and self.placement.exact \
            and not self.capture_point.active
        self._fused_tick.configure(plan)
        self._command_tick.configure(plan)
        self._tick = 0
        return plan

    def motion_of(self) -> KickMotion:
        """The motion of the kick being run; an error before :meth:`start`."""
        if self.motion is None:
            raise ParameterError("no kick planned: call start() first")
        return self.motion

    @property
    def recovery(self) -> push_recovery.RecoveryStep | None:
        """The push-recovery step that gave the kick up (:class:`omnikick.kick.phases.recover.Recover`), if any."""
        return None if self._phase is None else self._phase.recovery

    @property
    def phase(self) -> KickPhase | None:
        """The phase running (None before :meth:`start`)."""
        return self._phase

    def kick_sole_target(self, t: float) -> tuple[Phase, np.ndarray, float]:
        """Phase, kick-sole position (3,) in G and its yaw [rad] at kick time ``t``."""
        if self.motion is None or self._phase is None:
            return Phase.IDLE, np.zeros(3), 0.0
        if self._phase.recovery is not None:  # the kick was given up: the step's target
            return (Phase.RECOVER, *self._phase.target(t))
        kind, _ = self.motion.timeline.at(t)
        phase = self._planned.get(kind) or Done(self.motion)
        return (kind, *phase.target(t))

    # -- the tick -------------------------------------------------------------------
    def step(self, sensors: SensorReadings) -> KickCommand:
        """One control tick: sensors in, joint targets (within joint and speed limits) and telemetry out.

        Implausible readings (outside the sensors' ranges, not finite, wrong shapes) are
        dropped first (:mod:`omnikick.kick.sensor_guard`); the engine then runs on the model.
        """
        if self.plan is None or self._phase is None:
            return KickCommand(self.posture.q.copy(), self._full_stiffness.copy(), Phase.IDLE.value, done=False)
        clock = Clock(self._tick, self._tick * self.dt, self.balance_after_kick)
        phase = self._phase = self._phase.advanced(clock)
        if phase.holds:  # the kick is over: hold the last pose
            return self._hold()
        sensors = self._guard(sensors)
        refs, plan = self.references, self.plan
        sag = self.sag.step(self._sent, sensors.joint_positions_rad, plan.support_side)
        k, t = refs.tick_index(self._tick), clock.t_s
        # 1. the kick foot's target
        phase.sense(clock, sensors)  # the recovery step's floor seek
        kick_sole, kick_yaw = self._target(phase, t)
        kick_sole = self.tracking.sole(phase.kind, t, kick_sole, sensors.joint_positions_rad, self.posture.q)
        if phase.kind in push_recovery.STEP_PHASES:
            direction = self.push.step(push_recovery.PushInputs(
                self.observer.com_xy, self.preview.com_xy, kick_sole, plan,
                lambda: self.measurement.support_tilt(sensors)))
            if direction is not None:
                phase = self._start_recovery(k, direction, (kick_sole, kick_yaw))
                kick_sole, kick_yaw = phase.target(t)
        else:
            self.push.pause()  # the sole's tilt of the tick before is that of a step phase
        if phase.recovery is None:
            kick_sole = self.landing.step(phase.kind, t, self.unload.step(phase.kind, t, kick_sole, sensors), sensors)
        # 2.–7. observer, preview and feedback, placement and IK, limits; the support ankle's offsets (ZMP control,
        # gyro damping), the support leg's sag compensation, the kick foot's pitch and the shared hip yaw's lead
        zmp_desired, psi = refs.desired[k], refs.yaw_at(k)
        result, self._sent, command = self._balance_and_command(phase, k, (kick_sole, kick_yaw, psi), sensors, sag)
        self.push.watch.observe(result.com_measured, result.planned_com)
        self._tick += 1
        self.last = Telemetry(t, phase.kind, zmp_desired.copy(), result.zmp_measured, result.zmp_model,
                              result.com_target, self.observer.com_xy, result.com_commanded, kick_sole,
                              result.reachable, self._guard.saturated)
        self._command = command
        # 8. past the timetable, done once the robot is still (it stands balanced until then, and after)
        done = phase.done and self.stillness.step(self.observer.com_vel_xy, result.zmp_measured, zmp_desired)
        name = phase.command_phase if done or not phase.done else Phase.STAND.value
        return KickCommand(command.copy(), self._full_stiffness.copy(), name, done=done, telemetry=self.last)

    def _balance_and_command(self, phase: KickPhase, k: int, target: tuple[np.ndarray, float, float],
                             sensors: SensorReadings, sag: np.ndarray) -> tuple[BalanceResult, np.ndarray, np.ndarray]:
        """Steps 2–7 at reference row ``k``: the balance, the command meant and the command sent.

        ``target``: the kick sole (3,) [m], its yaw and the torso's [rad]. The command meant is the posture
        with the ankle offsets; the command sent adds the sag, pitch and lead offsets. One compiled call in the
        usual case (:meth:`omnikick.kick.control.FusedTick.step_and_command`); with the yaw lead on, two (the
        lead between them); with the two-link method or the capture-point feedback, the stages of 2–5 and one
        call of 6–7; with ``fused`` off, the stages.
        """
        t = self._tick * self.dt
        zmp_desired, psi = self.references.desired[k], target[2]
        shares = roll_shares(phase.kind, t, self.timeline, self.params.foot.return_blend_s, phase.recovery is not None)
        pitch = self._pitches[self._tick] if phase.planned and self._tick < len(self._pitches) else phase.foot_pitch(t)
        result: BalanceResult | None = None
        if self._use_fused and self.yaw_lead.gain_s <= 0.0:
            merged = self._fused_tick.step_and_command(k, self.references, target, sensors, self.posture, (
                self._command_tick, (phase.single_support, sensors.gyro_radps, (shares.support, shares.kick), sag,
                                     pitch, self.tracking.lead_gain(phase.kind)), self._sent, self._command))
            if merged is not None:
                return merged  # else the fused call does not apply this tick: the stages
        elif self._use_fused:
            result = self._fused_tick.step(k, self.references, target, sensors, self.posture)
        if result is None:
            result = self._balance(k, target[:2], sensors)
        planned_yaw = float(self.posture.q[HIP_YAW_PITCH[0]])
        lead = self.yaw_lead.step(phase.kind, planned_yaw) \
            if self.yaw_lead.gain_s > 0.0 else 0.0  # off by default: no call on the tick's path
        lead += self.tracking.hip_yaw(phase.kind, planned_yaw, sensors.joint_positions_rad)
        if self.fused:  # one kernel call, the stages' arithmetic
            zmp_measured = result.zmp_measured
            sent, command = self._command_tick.step((  # CommandInputs, as a plain tuple (numba reads it faster)
                self.posture.q, (zmp_desired if zmp_measured is None else zmp_measured, zmp_desired),
                zmp_measured is not None, phase.single_support, sensors.gyro_radps, psi, (shares.support, shares.kick),
                sag, pitch, lead), self._sent, self._command)
            return result, sent, command
        plan = self.motion_of().plan
        offsets = self.ankle.step(phase.single_support, result.zmp_measured, zmp_desired)
        sent = self.gyro.step(self.posture.q, offsets, sensors.gyro_radps, plan.support_side, psi, self._sent, shares)
        command = sent + sag
        if pitch != 0.0:
            command[KICK_ANKLE_PITCH[plan.kick_side]] += pitch
        if lead != 0.0:
            command[HIP_YAW_PITCH[0]] += lead
            command[HIP_YAW_PITCH[1]] += lead
        self.limits.step(command, self._command)
        return result, sent, command

    def _target(self, phase: KickPhase, t: float) -> tuple[np.ndarray, float]:
        """The phase's kick-sole target at kick time ``t``: the dry run's, for a planned phase at that very t."""
        if phase.planned and self._tick < len(self._targets):
            _, kick_sole, kick_yaw = self._targets[self._tick]
            return kick_sole, kick_yaw
        return phase.target(t)

    def _balance(self, k: int, target: tuple[np.ndarray, float], sensors: SensorReadings) -> BalanceResult:
        """Steps 2–5 stage by stage (what :class:`omnikick.kick.control.FusedTick` does in one call)."""
        refs, posture = self.references, self.posture
        com_meas, zmp_meas = self.measurement.step(sensors, posture.upper_moment)
        self.observer.step(self.preview.jerk_xy, com_meas, zmp_meas)
        planned = self.preview.state  # the plan at the instant the observer estimates
        refs.advance(self.preview, k)
        offset = self.feedback.step(FeedbackInputs(planned[0], self.observer.com_xy, refs.desired[k], zmp_meas))
        com_target = (self.preview.com_xy + offset
                      + self.capture_point.step(planned, self.observer.state, sensors_usable=com_meas is not None))
        psi = refs.yaw_at(k)
        placed = self.placement.step(PlacementInputs(com_target, target[0], target[1], posture.q,
                                                     posture.com_in_torso, psi))
        if self.limits.step(placed.q, posture.q):  # in place
            posture.set(placed.q)
        com_cmd = tick.com_in_ground(placed.torso, psi, posture.com_in_torso)
        return BalanceResult(zmp_meas, self.preview.zmp_xy.copy(), com_target.copy(), com_cmd, com_meas, planned[0],
                             placed.torso, placed.reachable)

    def _hold(self) -> KickCommand:
        """The last pose, within the speed limits from the command last sent; the kick counts as done."""
        self._tick += 1
        out = self.posture.q.copy()
        self.limits.step(out, self._command)
        self._sent, self._command = out, out.copy()
        return KickCommand(out.copy(), self._full_stiffness.copy(), Phase.DONE.value, done=True)

    def _start_recovery(self, k: int, direction: push_recovery.StepDirection,
                        target: tuple[np.ndarray, float]) -> Recover:
        """Give the kick up: the kick foot steps from ``target`` to :func:`~omnikick.kick.recovery.landing_spot`.

        The ZMP reference holds while the foot steps, then moves to the middle of the two
        soles in ``recovery.shift_s`` and stays there; both feet then hold.
        """
        motion = self.motion_of()
        step = self.push.plan_step(motion.plan, self._tick, direction, target, self.dt)
        middle = 0.5 * (self.stand.sole_xyz[motion.plan.support_side][:2] + step.land[:2])
        self.references.hold_for_step(k, (step.land_ticks, step.end_tick), middle, self.dt,
                                      self.params.recovery.shift_s)
        self._phase = Recover(motion, step, self.dt, self.params.recovery)
        return self._phase
