"""The kick engine: ``KickEngine.step(sensors) -> command`` at a fixed control period.

Pure: no simulator, no I/O, no global state; the same inputs give the same
outputs. Per tick (DESIGN §2, §3):

1. the phase machine gives the kick-foot target (sole pose in the ground frame G)
   and the previewed ZMP reference;
2. the observer (Kalman filter, :mod:`omnikick.balance.observer`) fuses the CoM
   from forward kinematics of the measured joints with the FSR ZMP (paper eq. 5);
3. the preview controller (paper §3.2) advances the planned CoM on a reference
   corrected, at planning time, for the whole-body ZMP of the planned motion; the
   balance feedback (:meth:`KickEngine._feedback`, ``balance.zmp_feedback_gain``)
   offsets it from the observer's CoM and the measured ZMP, and the optional
   capture-point feedback (:meth:`KickEngine._dcm_feedback`) from the observer's
   CoM and velocity;
4. the CoM placement (``exact`` or ``two-link``, paper §4) finds the torso
   position, upright at the stand height, that puts the CoM there;
5. analytic leg IK for the kick leg (which sets the shared HipYawPitch) and the
   support leg (HipYawPitch fixed), then clamping to joint and speed limits;
6. the command sent adds to the support ankle the gyro damping
   (:meth:`KickEngine._damped`) and the optional ankle ZMP control
   (:meth:`KickEngine._ankle_zmp_control`), again within the limits.

A push the support foot cannot hold gives the kick up: the kick foot steps to
catch the robot (:mod:`omnikick.kick.recovery`, phase ``recover``).

Steps 2–5 run as one compiled call (:mod:`omnikick.kick.control`) in the usual
case, with the same arithmetic as the step-by-step methods.

The support sole stays where it stood; G is the stand pose's ground frame.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.signal import bilinear, lfilter, lfilter_zi, medfilt

from omnikick.balance.observer import ComKalmanFilter
from omnikick.balance.preview import PreviewController, preview_gains
from omnikick.errors import ParameterError
from omnikick.interface import JointCommand, SensorReadings
from omnikick.kick import recovery as push_recovery
from omnikick.kick.control import COM_MEASURED, COMMANDED, POSTURE_CHANGED, REACHABLE, ZMP_MEASURED, control_tick
from omnikick.kick.dry_run import dry_run_loop
from omnikick.kick.parameters import KickParameters, default_parameters
from omnikick.kick.phases import Clock, KickMotion, KickPhase, Phase, PhaseTimeline, PlannedPhase, Shift, smoothstep
from omnikick.kick.phases.motion import PLANNED, Done
from omnikick.kick.phases.recover import Recover
from omnikick.kick.planner import KickPlan, KickPlanner, KickRequest, torso_yaw
from omnikick.kick.sensor_guard import SensorGuard
from omnikick.kinematics import tick
from omnikick.kinematics.com_ik import TwoLinkModel
from omnikick.kinematics.forward import Kinematics, leg_angles
from omnikick.kinematics.kernels import np_clip
from omnikick.kinematics.leg_ik import LegIK
from omnikick.robot.nao import JOINT_INDEX, RobotModel, Side, nao_h25
from omnikick.robot.posture import bent_knee_stand
from omnikick.trajectory.via_spline import ViaPointTrajectory

_HYP_L = JOINT_INDEX["LHipYawPitch"]
_HYP_R = JOINT_INDEX["RHipYawPitch"]
_SIDE_CODE = {"left": tick.LEFT, "right": tick.RIGHT}
MAX_COMPENSATION_M = 0.03  # bound of the whole-body ZMP correction and of the feedback offset [m]
FEEDBACK_COM_GAIN = 1.2  # k_c / ω of the balance feedback (stability needs k_c > ω)
MAX_ANKLE_OFFSET_RAD = 0.08  # bound of those offsets [rad]
MAX_LANDING_OFFSET_M = 0.03  # bound of the kick foot's landing offset that foot.hold_landing follows [m]
#: ... which blends in over this much of the shift back [s]: the sooner, the shorter the feet are squeezed
#: (0.2 s: half the solver's contact updates after the touch of a blend over the whole 0.8 s shift back, measured)
LANDING_BLEND_S = 0.2
_LANDED_PHASES = (Phase.SHIFT_BACK, Phase.STAND)


@dataclass(frozen=True)
class Telemetry:
    """What the engine computed at one tick, for metrics and plots (ground frame G, m)."""

    time_s: float
    phase: Phase
    zmp_ref: np.ndarray  # desired ZMP (2,); the preview may track a compensated reference
    zmp_measured: np.ndarray | None  # FSR ZMP (2,), None when no foot force
    zmp_model: np.ndarray  # preview model ZMP C x (2,)
    com_target: np.ndarray  # (2,)
    com_estimate: np.ndarray  # observer (2,)
    com_commanded: np.ndarray  # CoM of the commanded joints (3,), model
    kick_sole_target: np.ndarray  # (3,)
    ik_reachable: bool


def _finite_reference(zref: np.ndarray) -> bool:
    """A ZMP reference the preview can take unchecked: a finite float array of shape (M ≥ 1, 2)."""
    return bool(zref.ndim == 2 and zref.shape[0] > 0 and zref.shape[1] == 2 and zref.dtype == np.float64
                and np.isfinite(zref).all())



@functools.lru_cache(maxsize=16)
def _servo_filter(omega: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The servo lag's discrete filter (``b``, ``a``) and its unit-step initial state (see ``_servo_lag``)."""
    b, a = bilinear([omega * omega], [1.0, 2.0 * omega, omega * omega], fs=1.0 / dt)
    return b, a, lfilter_zi(b, a)


def _shift_progress(t: float, duration_s: float) -> float:
    """How far a weight shift of ``duration_s`` has moved the ZMP reference at ``t`` [0..1]."""
    return smoothstep((t - 0.1 * duration_s) / (0.5 * duration_s))


class KickEngine:
    """One kick at a time; between kicks it holds the stand pose.

    Args:
        robot: the robot table (the controller's model; never the simulator's truth).
        params: kick parameters (defaults from the packaged file).
        control_dt_s: control period [s].
        stand_q: the stand pose (26,) the kick starts from and returns to.
        com_iterations: torso corrections per tick of the exact CoM method.

    ``balance_after_kick`` (attribute, default False): after the kick's last phase, ``step`` goes on
    running the stand phase's feedback (observer, preview, CoM–ZMP feedback, ankle control, gyro
    damping) with both feet where they landed, and says ``done``, instead of holding the last
    pose open loop. The LoLA runner (:mod:`omnikick.lola.runner`) turns it on; the simulated
    episodes keep the hold.

    """

    def __init__(self, robot: RobotModel | None = None, params: KickParameters | None = None,
                 control_dt_s: float = 0.01, stand_q: np.ndarray | None = None, com_iterations: int = 1) -> None:
        if not (math.isfinite(control_dt_s) and 0.001 <= control_dt_s <= 0.05):
            raise ParameterError(f"control period {control_dt_s} s is outside [0.001, 0.05] s", field="control_dt_s")
        if com_iterations < 1:
            raise ParameterError(f"com_iterations must be >= 1, got {com_iterations}", field="com_iterations")
        self.robot = robot or nao_h25()
        self.params = params or default_parameters()
        self.dt = control_dt_s
        self.com_iterations = com_iterations
        self.kin = Kinematics(self.robot)
        self.ik = LegIK(self.kin)
        self.stand_q = np.array(bent_knee_stand() if stand_q is None else stand_q, dtype=float)
        self.planner = KickPlanner(self.robot, self.kin, self.ik, self.stand_q, self.params)
        self.stand = self.planner.stand
        b = self.params.balance
        g = self.robot.gravity_mps2
        self.gains = preview_gains(self.dt, b.com_height_m, b.q, b.r, b.preview_steps, g)
        self._lower = self.robot.lower_limits_rad
        self._upper = self.robot.upper_limits_rad
        self._max_step = self.robot.max_speeds_radps * self.dt
        self.fsr = self.robot.fsr_in_ankle_m
        self._guard = SensorGuard(self.robot)
        # the per-tick kernels' constants and work buffers (omnikick.kinematics.tick)
        (self._leg_idx, self._leg_offsets, self._leg_k, self._leg_k2, self._leg_mass, self._leg_com,
         self._hips) = self.kin.stacked_leg_tables()
        self._leg_lower, self._leg_upper = self.ik.stacked_limits()
        self._fsr_stack = np.ascontiguousarray([self.fsr["left"], self.fsr["right"]])
        self._forces = np.zeros((2, 4))
        self._pos = np.zeros((2, 6, 3))
        self._rot = np.zeros((2, 6, 3, 3))
        self._measured = np.zeros(4)
        self._no_tilt = np.full(2, np.nan)
        self._no_upper = np.zeros(3)  # stands in for the arms' moment where a kernel does not use it
        self._upper_joints = np.setdiff1d(np.arange(len(self.robot.joints)), self._leg_idx.ravel())
        self._fused = False  # step through control.control_tick (set per plan)
        self._control_constants: tuple[object, ...] = ()
        self._control_params, self._control_iterations = self.params, self.com_iterations
        self.stand_com_g = self.stand.torso_xyz + self.stand.com_in_torso
        self.preview = PreviewController(self.gains, self.stand_com_g[:2])
        self.observer = ComKalmanFilter(self.dt, b.com_height_m, g, b.kalman_com_noise_m, b.kalman_zmp_noise_m,
                                        b.kalman_jerk_noise_mps3, initial_com_xy=self.stand_com_g[:2])
        self.plan: KickPlan | None = None
        self.timeline: PhaseTimeline | None = None
        self.motion: KickMotion | None = None  # the plan's phases' kick-foot motion
        self._phase: KickPhase | None = None  # the phase running
        self._planned: dict[Phase, KickPhase] = {}  # one of each planned phase, for kick_sole_target
        self._zref = np.zeros((0, 2))
        self._zdesired = np.zeros((0, 2))
        self._psi = np.zeros(1)
        self._const = np.zeros(0, dtype=bool)
        self._two_link: TwoLinkModel | None = None
        self._tick = 0
        self._delta = np.zeros(2)
        self._torso = self.stand.torso_xyz.copy()
        self._targets: list[tuple[Phase, np.ndarray, float]] = []
        self._zref_finite = False
        self._cmd: np.ndarray
        self._upper_cmd: np.ndarray  # the arms' and head's moment of the command (Kinematics.upper_body_moment)
        self._com_cmd_in_torso: np.ndarray
        self._set_command(self.stand_q.copy())
        self._out = self._cmd.copy()  # the command last sent: _cmd plus the ankle offsets and gyro damping
        self._ankle = (0.0, 0.0)  # support ankle pitch and roll offsets of the ZMP control [rad]
        self._ankles = {side: (JOINT_INDEX[f"{side[0].upper()}AnklePitch"], JOINT_INDEX[f"{side[0].upper()}AnkleRoll"])
                        for side in ("left", "right")}
        self._hip_pitch = {side: JOINT_INDEX[f"{side[0].upper()}HipPitch"] for side in ("left", "right")}
        self._unload_m = 0.0  # how far the kick sole's target rose to free the kick foot (_unloaded) [m]
        self._landing: np.ndarray | None = None  # where the kick foot landed less its planned spot (_landed) [m]
        self._push_watch = push_recovery.PushWatch(self.dt, math.sqrt(g / b.com_height_m))
        self.last: Telemetry | None = None
        self.balance_after_kick = False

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
        assert self.timeline is not None
        self._tick = int(math.ceil(self.timeline.total_s / self.dt))
        self.balance_after_kick = True
        return plan

    def start(self, request: KickRequest) -> KickPlan:
        """Plan a kick from the stand pose; the next ``step`` calls execute it."""
        plan = self.planner.plan(request)
        p = self.params
        self.plan = plan
        self.timeline = PhaseTimeline.from_parameters(p, plan.duration_s)
        spline = ViaPointTrajectory.from_fractions(plan.retraction_m, plan.end_m, plan.duration_s,
                                                   p.kick.percent, p.via_fractions)
        self.motion = motion = KickMotion(plan, self.timeline, spline, p.foot.return_blend_s)
        self._planned = {kind: cls(motion) for kind, cls in PLANNED.items()}
        self._phase = Shift(motion)
        n = int(math.ceil(self.timeline.total_s / self.dt)) + 1
        n_prev = self.gains.n_preview
        times = np.arange(n + n_prev) * self.dt
        self._zdesired = self._zmp_references(times)
        self._zref = self._zdesired.copy()  # what the preview tracks
        self._two_link = self._make_two_link(plan.support_side)
        self._targets = []
        deviation, self._psi = self._dry_run(self._zref, n)
        self._zref[:n] -= p.balance.multibody_compensation * deviation
        self._zref_finite = _finite_reference(self._zref)
        # the usual case runs steps 2–5 in one kernel; the two-link method, or a reference the
        # preview would reject, step by step
        self._fused = self._zref_finite and not (p.balance.com_method == "two-link" and self._two_link is not None) \
            and p.balance.dcm_feedback_x <= 0.0 and p.balance.dcm_feedback_y <= 0.0  # the kernel has no DCM term
        self._control_constants = self._make_control_constants(plan)
        self._control_params, self._control_iterations = self.params, self.com_iterations
        self._const = self._constant_runs(self._zref)
        self._tick = 0
        self._delta = np.zeros(2)
        self.preview.reset(self.stand_com_g[:2])
        self.observer.reset(self.stand_com_g[:2])
        self._torso = self.stand.torso_xyz.copy()
        self._set_command(self.stand_q.copy())
        self._out = self._cmd.copy()
        self._ankle = (0.0, 0.0)
        self._phase = Shift(motion)
        self._unload_m = 0.0
        self._landing = None
        self._push_watch.reset()
        return plan

    def _constant_runs(self, zref: np.ndarray) -> np.ndarray:
        """Per tick, whether the reference stays constant over the whole preview from there, (n,) bool."""
        n_prev = self.gains.n_preview
        same = np.all(np.abs(np.diff(zref, axis=0)) < 1e-12, axis=1)
        run = np.zeros(len(zref) + 1, dtype=int)  # length of the constant run starting at k
        run[-2:] = n_prev  # past the end the reference stays where it ends
        for k in range(len(same) - 1, -1, -1):
            run[k] = run[k + 1] + 1 if same[k] else 0
        return run[: len(zref)] >= n_prev

    def _current_plan(self) -> KickPlan:
        """The plan of the kick being started or run; an error before :meth:`start`."""
        if self.plan is None:
            raise ParameterError("no kick planned: call start() first")
        return self.plan

    def _make_two_link(self, support: Side) -> TwoLinkModel:
        """The paper's two-link CoM model of the support leg, measured at the stand pose."""
        _, ankle = self.kin.ankle_in_torso(support, leg_angles(self.stand_q, support))
        return TwoLinkModel.from_pose(ankle, self.kin.hip_in_torso(support), self.stand.com_in_torso)

    def _dry_run(self, zref: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Execute the plan open loop on the model: whole-body ZMP deviation (n, 2), torso yaw (n,).

        Per tick: preview on ``zref``, the torso yaw that lets both legs share one
        HipYawPitch angle (:meth:`_torso_yaw_for`), CoM placement and IK. The deviation
        is the whole-body ZMP minus the cart-table ZMP; the whole-body ZMP of the link CoMs is
        ``p = Σ m_i (x_i (z̈_i + g) − z_i ẍ_i) / Σ m_i (z̈_i + g)`` (rotational inertia
        neglected), accelerations by central differences.
        """
        self._current_plan()
        g, dt = self.robot.gravity_mps2, self.dt
        # point masses: each leg link, and the torso with head and arms as one rigid body
        leg_links = np.concatenate([self.kin.leg_indices("left"), self.kin.leg_indices("right")]) + 1
        m_legs = self.kin.mass[leg_links]
        m_upper = self.kin.total_mass_kg - float(m_legs.sum())
        links = np.zeros((n, len(leg_links) + 1, 3))
        psi = np.zeros(n)
        # the kick-foot targets (a pure function of t): also the step's, at the same times
        self._targets = [self.kick_sole_target(k * dt) for k in range(n)]
        if not self._dry_run_compiled(zref, n, m_upper, links, psi):
            self._dry_run_stepwise(zref, n, m_upper, links, psi)
        links = self._servo_lag(links)
        acc = np.zeros_like(links)
        acc[1:-1] = (links[2:] - 2.0 * links[1:-1] + links[:-2]) / (dt * dt)
        m = np.append(m_legs, m_upper)
        weight = m[None, :] * (acc[:, :, 2] + g)  # (n, links)
        p = np.einsum("nl,nld->nd", weight, links[:, :, :2]) - np.einsum(
            "nl,nl,nld->nd", m[None, :] * np.ones_like(weight), links[:, :, 2], acc[:, :, :2])
        p /= weight.sum(axis=1)[:, None]
        com = np.einsum("l,nld->nd", m, links) / m.sum()
        com_acc = np.einsum("l,nld->nd", m, acc) / m.sum()
        cart = com[:, :2] - (self.params.balance.com_height_m / g) * com_acc[:, :2]
        deviation = p - cart
        deviation[0] = deviation[-1] = 0.0
        # Single-tick spikes (an IK branch or a clamp switching) are no motion the servos
        # could follow: a running median removes them, a Hann window smooths over ~50 ms,
        # and the correction is bounded so that a bad prediction cannot throw the CoM.
        despiked = medfilt(deviation, kernel_size=(7, 1))
        kernel = np.hanning(7)
        kernel /= kernel.sum()
        smooth = np.column_stack([np.convolve(despiked[:, i], kernel, mode="same") for i in range(2)])
        return np.clip(smooth, -MAX_COMPENSATION_M, MAX_COMPENSATION_M), psi

    def _servo_lag(self, links: np.ndarray) -> np.ndarray:
        """Link positions (n, links, 3) as the servos would follow them: a critically damped lag.

        Position servos follow their commands through a second-order response of natural
        frequency ω = ``balance.servo_bandwidth_radps`` (0 = no lag): ``ẍ = ω² (u − x) − 2 ω ẋ``,
        discretized with the bilinear transform and run forwards in time from rest at the
        first sample. The whole-body ZMP of the followed motion is smoother and later than
        that of the commands, which jump wherever a speed limit starts or stops clamping.
        """
        omega = self.params.balance.servo_bandwidth_radps
        if omega <= 0.0 or len(links) < 3:
            return links
        b, a, zi0 = _servo_filter(float(omega), float(self.dt))
        flat = links.reshape(len(links), -1)
        zi = zi0[:, None] * flat[0][None, :]
        out, _ = lfilter(b, a, flat, axis=0, zi=zi)
        return np.asarray(out).reshape(links.shape)

    def _dry_run_compiled(self, zref: np.ndarray, n: int, upper_mass: float, links: np.ndarray,
                          psi: np.ndarray) -> bool:
        """The dry run's tick loop in one kernel (:func:`omnikick.kick.dry_run.dry_run_loop`); False if it cannot.

        It covers a finite reference with the exact CoM method while the arms and head hold
        their posture; otherwise :meth:`_dry_run_stepwise` runs (the same arithmetic).
        """
        if not _finite_reference(zref) or (self.params.balance.com_method == "two-link"
                                           and self._two_link is not None):
            return False
        plan = self._current_plan()
        preview = PreviewController(self.gains, self.stand_com_g[:2])
        n_prev = self.gains.n_preview
        advances = np.array([k + 1 < len(zref) for k in range(n)])
        feedforward = np.zeros((n, 2))
        for k in np.flatnonzero(advances):
            feedforward[k] = preview.feedforward(zref[k + 1: k + 1 + n_prev])
        soles = np.array([np.asarray(target[1], dtype=float) for target in self._targets]).reshape(n, 3)
        yaws = np.array([float(target[2]) for target in self._targets])
        q = self.stand_q.copy()
        upper_joints = self._upper_joints
        x = preview.state
        gains = self.gains
        return bool(dry_run_loop(feedforward, advances, gains.A, gains.b, gains.K, x, soles, yaws,
                                 self.stand.sole_xyz[plan.support_side], float(self.stand.torso_xyz[2]),
                                 self.com_iterations, _SIDE_CODE[plan.kick_side], q,
                                 np.asarray(self.stand.com_in_torso, dtype=float), self.stand.torso_xyz.copy(),
                                 upper_joints, self.kin.upper_body_moment(q), upper_mass, self._leg_idx, self._hips,
                                 self.ik.l1, self.ik.l2, self.ik.min_reach_m, self.ik.max_reach_m, self._leg_lower,
                                 self._leg_upper, self.kin.foot_height_m, self._leg_offsets, self._leg_k,
                                 self._leg_k2, self._leg_mass, self._leg_com, self.kin.total_mass_kg,
                                 self._max_step, self._lower, self._upper, _HYP_L, _HYP_R, psi, links))

    def _dry_run_stepwise(self, zref: np.ndarray, n: int, upper_mass: float, links: np.ndarray,
                          psi: np.ndarray) -> None:
        """The dry run's tick loop in Python, one kernel call per step, into ``links`` and ``psi``."""
        plan, dt = self._current_plan(), self.dt
        preview = PreviewController(self.gains, self.stand_com_g[:2])
        # checked once here rather than every slice (a non-finite reference raises in preview.step)
        advance = preview.advance_checked if _finite_reference(zref) else preview.step
        q, c_t = self.stand_q.copy(), self.stand.com_in_torso
        torso = self.stand.torso_xyz.copy()
        for k in range(n):
            if k + 1 < len(zref):
                advance(zref[k + 1: k + 1 + self.gains.n_preview])
            _, sole, yaw = self._targets[k] if k < len(self._targets) else self.kick_sole_target(k * dt)
            psi[k] = self._torso_yaw_for(plan, torso, sole, yaw, psi[k - 1] if k else torso_yaw(yaw))
            q_new, torso, _ = self._whole_body(plan, preview.com_xy, sole, yaw, q, c_t, psi[k])
            q = self._limit(q_new, q)
            c_t = np.empty(3)  # FK of q: the link CoMs in G and the CoM in the torso frame, one kernel call
            tick.dry_run_links(q, torso, float(psi[k]), self._leg_idx, self._leg_offsets, self._leg_k,
                               self._leg_k2, self._leg_mass, self._leg_com, self.kin.total_mass_kg,
                               self.kin.upper_body_moment(q), upper_mass, self._pos, self._rot, links[k], c_t)

    def _torso_yaw_for(self, plan: KickPlan, torso: np.ndarray, kick_sole: np.ndarray, kick_yaw: float,
                       guess: float) -> float:
        """Torso yaw ψ [rad] at which the free IK of both legs asks for the same HipYawPitch.

        Secant iterations on f(ψ) = q0_kick(ψ) − q0_support(ψ), started at ``guess``
        (about half the kick foot's yaw, :func:`omnikick.kick.planner.torso_yaw`).
        """
        if abs(kick_yaw) < 1e-9:
            return 0.0
        sup_sole = self.stand.sole_xyz[plan.support_side]

        kick = _SIDE_CODE[plan.kick_side]
        kick_sole = np.asarray(kick_sole, dtype=float)
        torso = np.asarray(torso, dtype=float)

        def f(psi: float) -> float:  # both legs' free IK at torso yaw psi (tick.hip_yaw_pitch_mismatch)
            return float(tick.hip_yaw_pitch_mismatch(float(psi), float(kick_yaw), kick_sole, sup_sole, torso, kick,
                                                     self._hips, self.ik.l1, self.ik.l2, self.ik.min_reach_m,
                                                     self.ik.max_reach_m, self._leg_lower, self._leg_upper,
                                                     self.kin.foot_height_m))

        x0, x1 = guess, guess + 0.02
        f0, f1 = f(x0), f(x1)
        for _ in range(4):
            if abs(f1) < 1e-6 or abs(f1 - f0) < 1e-12:
                break
            x0, x1 = x1, x1 - f1 * (x1 - x0) / (f1 - f0)
            f0, f1 = f1, f(x1)
        return x1 if abs(x1 - torso_yaw(kick_yaw)) < abs(kick_yaw) else torso_yaw(kick_yaw)

    def _zmp_reference(self, t: float) -> np.ndarray:
        """Planned ZMP (2,) at kick time ``t``: to the support foot during the shift, back after."""
        return self._zmp_references(np.array([t]))[0]

    def _zmp_references(self, times: np.ndarray) -> np.ndarray:
        """:meth:`_zmp_reference` at each of ``times`` (n,), shape (n, 2)."""
        plan = self._current_plan()
        tl = self.timeline
        if tl is None:
            raise ParameterError("no kick timeline: call start() first")
        home = self.stand_com_g[:2]
        support = plan.zmp_support_m
        shift, back = tl.duration_of(Phase.SHIFT), tl.duration_of(Phase.SHIFT_BACK)
        t_back = tl.start_of(Phase.SHIFT_BACK)
        s = np.array([_shift_progress(t, shift) if t < t_back else 1.0 - _shift_progress(t - t_back, back)
                      for t in times.tolist()])
        return np.asarray(home + s[:, None] * (support - home))

    # -- targets ------------------------------------------------------------------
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
    def step(self, sensors: SensorReadings) -> JointCommand:
        """One control tick: sensors in, joint targets (within joint and speed limits) out.

        Implausible readings (outside the sensors' ranges, not finite, wrong shapes) are
        dropped first (:mod:`omnikick.kick.sensor_guard`); the engine then runs on the model.
        """
        if self.plan is None or self._phase is None:
            return JointCommand(self._cmd.copy(), np.ones_like(self._cmd), Phase.IDLE.value, done=False)
        clock = Clock(self._tick, self._tick * self.dt, self.balance_after_kick)
        phase = self._phase = self._phase.advanced(clock)
        if phase.holds:  # the kick is over: hold the last pose
            self._tick += 1
            out = self._cmd.copy()
            tick.limit(out, self._out, self._max_step, self._lower, self._upper, _HYP_L, _HYP_R)
            self._out = out
            return JointCommand(self._out.copy(), np.ones_like(self._cmd), Phase.DONE.value, done=True)
        plan = self.plan
        sensors = self._guard(sensors)
        k = min(self._tick, len(self._zref) - 1)
        t = clock.t_s
        phase.sense(clock, sensors)  # the recovery step's floor seek
        if isinstance(phase, PlannedPhase) and self._tick < len(self._targets):  # the dry run's, for this very t
            _, kick_sole, kick_yaw = self._targets[self._tick]
        else:
            kick_sole, kick_yaw = phase.target(t)
        if phase.kind in push_recovery.STEP_PHASES:
            direction = self._push_direction(plan, sensors, kick_sole)
            if direction is not None:
                phase = self._start_recovery(plan, k, direction, kick_sole, kick_yaw)
                kick_sole, kick_yaw = phase.target(t)
        if phase.recovery is None:
            kick_sole = self._landed(plan, phase.kind, t, self._unloaded(plan, phase.kind, t, kick_sole, sensors),
                                     sensors)
        zref = self._zref[k]
        zdesired = self._zdesired[k]

        psi = float(self._psi[min(k, len(self._psi) - 1)])
        if self._fused and self._tick_fused(k, t, phase.kind, kick_sole, kick_yaw, sensors):
            assert self.last is not None
            return self._send(phase, self.last.zmp_measured, zdesired, sensors, plan.support_side, psi)

        # 2. observer
        com_meas, zmp_meas = self._measure(sensors, plan.support_side)
        self.observer.predict(self.preview.jerk_xy)
        self.observer.update(com_meas, zmp_meas)

        # 3. preview controller (feedforward), then the balance feedback on its CoM target
        planned_state = self.preview.state  # the plan at the instant the observer estimates
        self._push_watch.observe(com_meas, planned_state[0])
        if self._const[k]:
            self.preview.step_constant(zref)
        else:
            ref = self._zref[k + 1: k + 1 + self.gains.n_preview]
            if self._zref_finite and len(ref):
                self.preview.advance_checked(ref)
            else:
                self.preview.step(ref)
        com_target = (self.preview.com_xy + self._feedback(planned_state[0], zdesired, zmp_meas)
                      + self._dcm_feedback(planned_state, sensors_usable=com_meas is not None))

        # 4.–5. CoM placement and leg IK
        q, self._torso, reachable = self._whole_body(plan, com_target, kick_sole, kick_yaw, self._cmd,
                                                     self._com_cmd_in_torso, psi)
        if tick.limit(q, self._cmd, self._max_step, self._lower, self._upper, _HYP_L, _HYP_R):  # in place
            self._set_command(q)
        com_cmd = tick.com_in_ground(self._torso, psi, self._com_cmd_in_torso)
        self._tick += 1
        self.last = Telemetry(t, phase.kind, zdesired.copy(), zmp_meas, self.preview.zmp_xy.copy(), com_target.copy(),
                              self.observer.com_xy.copy(), com_cmd, kick_sole, reachable)
        return self._send(phase, zmp_meas, zdesired, sensors, plan.support_side, psi)

    def _unloaded(self, plan: KickPlan, phase: Phase, t: float, kick_sole: np.ndarray,
                  sensors: SensorReadings) -> np.ndarray:
        """The kick-sole target raised until the kick foot bears nothing before it lifts (``foot.unload_gain``).

        With both feet on the floor the legs form a closed chain: how the weight splits
        between the feet depends on the servos' sag as much as on the CoM, and at the end
        of the shift the kick foot still bears a third of it with a CoM above the support
        foot (measured). Lifting it then throws that load onto the support foot at once.
        While the ZMP reference moves onto the support foot, the sole's height target
        rises at ``unload_gain`` times the kick foot's FSR load and that progress, up to
        ``unload_max_m``; the lift starts from there. Without usable FSRs it holds. The
        planning dry run does not know the rise (a few millimetres).
        """
        f = self.params.foot
        tl = self.timeline
        if (self._unload_m <= 0.0 and f.unload_gain <= 0.0) or tl is None:
            return kick_sole
        if phase is Phase.SHIFT and f.unload_gain > 0.0:
            load = float(np.sum(sensors.fsr_left_n if plan.kick_side == "left" else sensors.fsr_right_n))
            if math.isfinite(load):
                rise = self.dt * f.unload_gain * _shift_progress(t, tl.duration_of(Phase.SHIFT)) * load
                self._unload_m = min(f.unload_max_m, self._unload_m + rise)
            lift = self._unload_m
        elif phase is Phase.LIFT:
            lift = self._unload_m * (1.0 - smoothstep((t - tl.start_of(Phase.LIFT)) / tl.duration_of(Phase.LIFT)))
        else:
            return kick_sole
        out = kick_sole.copy()
        out[2] += lift
        return out

    def _landed(self, plan: KickPlan, phase: Phase, t: float, kick_sole: np.ndarray,
                sensors: SensorReadings) -> np.ndarray:
        """The kick-sole target moved to where the foot landed, early in the shift back (``foot.hold_landing``).

        At the first tick of the shift back the foot is down and bears weight: the encoders'
        forward kinematics of both legs give its place relative to the support sole, which
        friction then holds. The horizontal offset from the planned spot (bounded by
        :data:`MAX_LANDING_OFFSET_M`; none without finite encoders) blends in over the first
        :data:`LANDING_BLEND_S` of the shift back and stays. The planning dry run does not know it (a few millimetres).
        """
        tl = self.timeline
        if self.params.foot.hold_landing != "on" or tl is None or phase not in _LANDED_PHASES:
            return kick_sole
        if self._landing is None:
            self._landing = self._measured_landing(plan, sensors)
        blend = min(LANDING_BLEND_S, tl.duration_of(Phase.SHIFT_BACK))
        s = smoothstep((t - tl.start_of(Phase.SHIFT_BACK)) / blend) if phase is Phase.SHIFT_BACK and blend > 0.0 else 1.0
        out = kick_sole.copy()
        out[:2] += s * self._landing
        return out

    def _measured_landing(self, plan: KickPlan, sensors: SensorReadings) -> np.ndarray:
        """The kick sole's measured place less its planned rest spot, in G (2,) [m] (zeros without encoders)."""
        q = np.asarray(sensors.joint_positions_rad, dtype=float)
        if q.shape != self._cmd.shape or not np.all(np.isfinite(q)):
            return np.zeros(2)
        sup, kick = plan.support_side, plan.kick_side
        r_sup, p_sup = self.kin.sole_in_torso(sup, leg_angles(q, sup))
        _, p_kick = self.kin.sole_in_torso(kick, leg_angles(q, kick))
        offset = (self.stand.sole_xyz[sup] + r_sup.T @ (p_kick - p_sup))[:2] - plan.kick_start_m[:2]
        size = float(np.linalg.norm(offset))
        return offset if size <= MAX_LANDING_OFFSET_M else offset * (MAX_LANDING_OFFSET_M / size)

    def _send(self, phase: KickPhase, zmp_meas: np.ndarray | None, zmp_desired: np.ndarray, sensors: SensorReadings,
              support: Side, psi: float) -> JointCommand:
        """Step 6 of the tick: the ankle ZMP control, the gyro damping, and the command sent."""
        self._ankle_zmp_control(phase.kind, zmp_meas, zmp_desired)
        self._out = self._damped(self._cmd, sensors, support, psi)
        return JointCommand(self._out.copy(), np.ones_like(self._cmd), phase.reported.value, done=phase.done)

    def _damped(self, q: np.ndarray, sensors: SensorReadings, support: Side, psi: float) -> np.ndarray:
        """The command sent: ``q`` with the gyro damping offsets on the support ankle.

        The gyrometer's torso rates, turned into G by the torso yaw ``psi``, offset the
        support ankle's pitch and roll commands (``balance.gyro_damping_pitch_s``,
        ``..._roll_s``): a body rocking forwards (positive pitch rate) gets a larger ankle
        pitch command, whose servo torque tilts the shank back, and likewise for roll. A
        position servo of stiffness k so gains a damping k · gain [N m s/rad]. The
        result stays within the joint limits and the speed limits from the last command
        sent. Without a usable gyrometer (NaN from the sensor guard) there is no offset.

        The support hip's pitch command gets ``balance.gyro_damping_hip_pitch_s`` times the
        torso's pitch rate about its own y axis (the hip pitch axis when the leg's
        HipYawPitch is small), against the torso's ringing on that servo.
        """
        b = self.params.balance
        out = q.copy()
        pitch, roll = self._ankles[support]
        d_pitch, d_roll = self._ankle
        gyro = sensors.gyro_radps  # the sensor guard made it a (3,) array, NaN if unusable
        if b.gyro_damping_pitch_s > 0.0 or b.gyro_damping_roll_s > 0.0 or b.gyro_damping_hip_pitch_s != 0.0:
            gx, gy = float(gyro[0]), float(gyro[1])
            if math.isfinite(gx) and math.isfinite(gy):
                c, s_ = math.cos(psi), math.sin(psi)
                d_pitch += b.gyro_damping_pitch_s * (s_ * gx + c * gy)  # torso rates about G's y and x
                d_roll += b.gyro_damping_roll_s * (c * gx - s_ * gy)
                out[self._hip_pitch[support]] += b.gyro_damping_hip_pitch_s * gy
        out[pitch] += d_pitch
        out[roll] += d_roll
        tick.limit(out, self._out, self._max_step, self._lower, self._upper, _HYP_L, _HYP_R)
        return out

    # -- stepping out of a push (omnikick.kick.recovery) ---------------------------------
    def _push_direction(self, plan: KickPlan, sensors: SensorReadings,
                        kick_sole: np.ndarray) -> push_recovery.StepDirection | None:
        """Where a push sends the robot beyond the support foot's reach (:func:`push_recovery.push_direction`), or None."""
        if self.params.recovery.step != "on":
            return None
        error = self._push_watch.capture_point_error(self.observer.kernel_state()[3][0], self.preview.kernel_state()[4][0])
        if error is None:
            return None
        towards_kick = 1.0 if plan.kick_side == "left" else -1.0
        behind = float(kick_sole[0]) <= float(plan.kick_start_m[0]) - push_recovery.BEHIND_M
        if not push_recovery.beyond_capture(error, towards_kick, behind, self.params.recovery):
            return None  # the usual tick: no need for the sole's tilt
        return push_recovery.push_direction(error, self._support_tilt(sensors, plan.support_side), towards_kick, behind,
                                       self.params.recovery)

    def _support_tilt(self, sensors: SensorReadings, support: Side) -> tuple[float, float] | None:
        """:func:`push_recovery.sole_tilt` of the support sole from the encoders and the inertial unit; None if unusable."""
        q, tilt = self._measure_inputs(sensors)
        if q is None or not (np.all(np.isfinite(q)) and np.all(np.isfinite(tilt))):
            return None
        tick.legs_fk(q, self._leg_idx, self._leg_offsets, self._leg_k, self._leg_k2, self._pos, self._rot)
        return push_recovery.sole_tilt(self._rot[_SIDE_CODE[support], 5], float(tilt[0]), float(tilt[1]))

    def _start_recovery(self, plan: KickPlan, k: int, direction: push_recovery.StepDirection, sole: np.ndarray,
                        yaw: float) -> Recover:
        """Give the kick up: the kick foot steps from ``sole`` to :func:`push_recovery.landing_spot`, then both feet hold.

        The ZMP reference holds while the foot steps, then moves to the middle of the two
        soles in :data:`push_recovery.SHIFT_S` and stays there; the plan's whole-body correction ends.
        """
        dt = self.dt
        towards_kick = 1.0 if plan.kick_side == "left" else -1.0
        start = np.asarray(sole, dtype=float).copy()
        land = push_recovery.landing_spot(plan.kick_start_m, direction, towards_kick, self.params.recovery)
        land_ticks = push_recovery.landing_ticks(start, land, dt)
        end_tick = self._tick + land_ticks + int(round((push_recovery.SHIFT_S + push_recovery.HOLD_S) / dt))
        n_total = max(len(self._zref), end_tick + self.gains.n_preview + 2)
        if n_total > len(self._zref):
            pad = n_total - len(self._zref)
            self._zref = np.vstack([self._zref, np.repeat(self._zref[-1:], pad, axis=0)])
            self._zdesired = np.vstack([self._zdesired, np.repeat(self._zdesired[-1:], pad, axis=0)])
        if n_total > len(self._psi):
            self._psi = np.concatenate([self._psi, np.repeat(self._psi[-1:], n_total - len(self._psi))])
        now = self._zref[k].copy()
        middle = 0.5 * (self.stand.sole_xyz[plan.support_side][:2] + land[:2])
        s = np.array([smoothstep(((j - k) * dt - land_ticks * dt) / push_recovery.SHIFT_S) for j in range(k, n_total)])
        self._zref[k:] = self._zdesired[k:] = now + s[:, None] * (middle - now)
        self._psi[k:] = self._psi[min(k, len(self._psi) - 1)]
        self._const = self._constant_runs(self._zref)
        self._zref_finite = _finite_reference(self._zref)
        assert self.motion is not None
        step = push_recovery.RecoveryStep(direction, self._tick, start, float(yaw), land, land_ticks, end_tick)
        self._phase = Recover(self.motion, step, dt)
        return self._phase

    def _ankle_zmp_control(self, phase: Phase, zmp_meas: np.ndarray | None, zmp_desired: np.ndarray) -> None:
        """Update the support ankle's pitch and roll offsets [rad] that steer the measured ZMP to the desired one.

        In single support the ZMP of the support foot is set by its ankle torque, and a
        position servo's torque by its command: an offset Δq of the ankle pitch moves the
        ZMP by about k Δq / (m g) (k the servo stiffness), some 2.6 cm per degree on the NAO.
        A ZMP ahead of the desired one (too much pressure on the toes) turns the ankle
        pitch command back, one outside of it turns the roll command in:
        ``Δq̇ = ∓ balance.ankle_zmp_gain · (p − p_des) − Δq / balance.ankle_leak_s``, bounded by
        ``MAX_ANKLE_OFFSET_RAD``. Outside single support, or without an FSR ZMP, the
        offsets only leak away.
        """
        gain = self.params.balance.ankle_zmp_gain
        a_pitch, a_roll = self._ankle
        if gain <= 0.0 and a_pitch == 0.0 and a_roll == 0.0:
            return
        leak = self.params.balance.ankle_leak_s
        r_pitch, r_roll = -a_pitch / leak, -a_roll / leak
        if gain > 0.0 and phase.single_support and zmp_meas is not None:
            r_pitch -= gain * (float(zmp_meas[0]) - float(zmp_desired[0]))
            r_roll += gain * (float(zmp_meas[1]) - float(zmp_desired[1]))
        self._ankle = (np_clip(a_pitch + self.dt * r_pitch, -MAX_ANKLE_OFFSET_RAD, MAX_ANKLE_OFFSET_RAD),
                       np_clip(a_roll + self.dt * r_roll, -MAX_ANKLE_OFFSET_RAD, MAX_ANKLE_OFFSET_RAD))

    def _make_control_constants(self, plan: KickPlan) -> tuple[object, ...]:
        """The arguments of :func:`omnikick.kick.control.control_tick` that stay fixed during a kick."""
        obs_a, obs_b, obs_q, _, _, h_com, r_com, h_zmp, r_zmp = self.observer.kernel_state()
        pre_a, pre_b, pre_k, pre_c = self.preview.kernel_state()[:4]
        b = self.params.balance
        omega = math.sqrt(self.robot.gravity_mps2 / b.com_height_m)
        return (_SIDE_CODE[plan.support_side], self._fsr_stack, obs_a, obs_b, obs_q, h_com, r_com, h_zmp, r_zmp, pre_a, pre_b, pre_k, pre_c,
                b.zmp_feedback_gain, FEEDBACK_COM_GAIN * omega, b.zmp_feedback_gain * omega,
                b.com_feedback_x_fraction, b.zmp_feedback_x_fraction, b.feedback_leak_s, self.dt, MAX_COMPENSATION_M,
                self.stand.sole_xyz[plan.support_side], float(self.stand.torso_xyz[2]), self.com_iterations,
                _SIDE_CODE[plan.kick_side], self._upper_joints, self._leg_idx, self._hips, self.ik.l1, self.ik.l2,
                self.ik.min_reach_m, self.ik.max_reach_m, self._leg_lower, self._leg_upper, self.kin.foot_height_m,
                self._leg_offsets, self._leg_k, self._leg_k2, self._leg_mass, self._leg_com, self.kin.total_mass_kg,
                self._max_step, self._lower, self._upper, _HYP_L, _HYP_R, self._pos, self._rot)

    def _tick_fused(self, k: int, t: float, phase: Phase, kick_sole: np.ndarray, kick_yaw: float,
                    sensors: SensorReadings) -> bool:
        """Steps 2–5 of :meth:`step` in one kernel (:func:`omnikick.kick.control.control_tick`).

        The same arithmetic as the step-by-step code; False (nothing done) where that code
        would do something else than the kernel: a jerk that is not finite (the observer
        raises), an empty reference slice (the preview raises), or parameters replaced since
        :meth:`start` (the fixed arguments were gathered from the old ones).
        """
        if self.params is not self._control_params or self.com_iterations != self._control_iterations:
            return False
        pre_x, pre_u = self.preview.kernel_state()[4:]
        if not (math.isfinite(pre_u[0]) and math.isfinite(pre_u[1])):
            return False
        if self._const[k]:
            feedforward = self.gains.f_sum * self._zref[k]
        else:
            ref = self._zref[k + 1: k + 1 + self.gains.n_preview]
            if not len(ref):
                return False
            feedforward = self.preview.feedforward(ref)
        obs_x, obs_p = self.observer.kernel_state()[3:5]
        psi = float(self._psi[min(k, len(self._psi) - 1)])
        zdesired = self._zdesired[k]
        delta, com_target, q = np.empty(2), np.empty(2), np.empty_like(self._cmd)
        torso, com_in_torso, com_cmd, zmp_model = np.empty(3), np.empty(3), np.empty(3), np.empty(2)
        q_meas, tilt = self._measure_inputs(sensors)
        measured = np.empty(4)
        planned_com = self.preview.com_xy
        status = control_tick(
            self._cmd if q_meas is None else q_meas, q_meas is not None, tilt, self._forces, measured,
            obs_x, obs_p, pre_x, pre_u, feedforward,
            self._delta, zdesired, psi, float(kick_yaw), np.asarray(kick_sole, dtype=float), self._cmd,
            self._com_cmd_in_torso, self._upper_cmd, delta, com_target, q, torso, com_in_torso, com_cmd, zmp_model,
            *self._control_constants)
        self._delta = delta
        self._torso = torso
        if status & COMMANDED:
            self._cmd = q
            self._com_cmd_in_torso = com_in_torso  # the arms held their posture: self._upper_cmd stays
        else:
            if status & POSTURE_CHANGED:
                self._set_command(q)
            com_cmd = tick.com_in_ground(self._torso, psi, self._com_cmd_in_torso)
        self._tick += 1
        zmp_meas = measured[2:].copy() if status & ZMP_MEASURED else None
        self._push_watch.observe(measured[:2] if status & COM_MEASURED else None, planned_com)
        self.last = Telemetry(t, phase, zdesired.copy(), zmp_meas, zmp_model, com_target,
                              self.observer.com_xy, com_cmd, kick_sole, bool(status & REACHABLE))
        return True

    def _feedback(self, com_planned: np.ndarray, zmp_desired: np.ndarray, zmp_meas: np.ndarray | None) -> np.ndarray:
        """Offset (2,) [m] of the CoM target from the balance feedback (``balance.zmp_feedback_gain``).

        The CoM–ZMP law for position-controlled humanoids (Choi et al., IEEE T-RO 2007),
        ``ċ_cmd = ċ_plan + k_c (c_plan − ĉ) + k_p (p − p_des)`` with ``0 < k_p < ω < k_c``
        (ω = √(g / z_c)), integrated as an offset δ of the planned CoM: a ZMP ahead of
        its desired place moves the CoM target towards it (which pulls the ZMP back), and
        the CoM error term keeps δ from running away. ĉ is the observer's CoM estimate
        (FK of the encoders fused with the FSR ZMP; the model alone when the sensors are
        unusable, so the CoM term vanishes); p the FSR ZMP, and without one the ZMP term
        is left out. δ is bounded by ``MAX_COMPENSATION_M``.
        """
        gain = self.params.balance.zmp_feedback_gain
        if gain <= 0.0:
            return self._delta
        b = self.params.balance
        omega = math.sqrt(self.robot.gravity_mps2 / b.com_height_m)
        # per axis in scalars (the same operations as on (2,) arrays, without NumPy's per-call
        # cost), in the order of omnikick.kick.control.control_tick
        com_gain = FEEDBACK_COM_GAIN * omega
        ex, ey = self.observer.com_xy.tolist()
        px, py = np.asarray(com_planned, dtype=float).tolist()
        dx, dy = self._delta.tolist()
        rx, ry = com_gain * (px - ex) * b.com_feedback_x_fraction, com_gain * (py - ey)
        # forget old corrections: a biased sensor cannot wind δ up
        rx, ry = rx - dx / b.feedback_leak_s, ry - dy / b.feedback_leak_s
        if zmp_meas is not None:
            zmp_gain = gain * omega
            mx, my = np.asarray(zmp_meas, dtype=float).tolist()
            zx, zy = np.asarray(zmp_desired, dtype=float).tolist()
            rx, ry = rx + zmp_gain * (mx - zx) * b.zmp_feedback_x_fraction, ry + zmp_gain * (my - zy)
        dt = self.dt
        self._delta = np.array([np_clip(dx + dt * rx, -MAX_COMPENSATION_M, MAX_COMPENSATION_M),
                                np_clip(dy + dt * ry, -MAX_COMPENSATION_M, MAX_COMPENSATION_M)])
        return self._delta

    def _dcm_feedback(self, planned_state: np.ndarray, sensors_usable: bool) -> np.ndarray:
        """Offset (2,) [m] of the CoM target against the capture-point error (``balance.dcm_feedback_x/_y``).

        The divergent component of motion ``ξ = c + ċ / ω`` of the observer's estimate
        (FK of the encoders fused with the FSR ZMP) is compared with the plan's; a
        capture point ahead of the plan (a push forwards) moves the CoM target back by
        ``K`` times the part of ``ξ̂ − ξ_plan`` beyond ``balance.dcm_deadband_m`` (the kick's
        own motion leaves errors up to about 2 cm, measured), which tilts the support ankle's servo target against the fall
        and so puts the ZMP where the capture point needs it (the ankle strategy).
        Bounded by ``MAX_COMPENSATION_M``; zero when the sensors are unusable.
        """
        b = self.params.balance
        if (b.dcm_feedback_x <= 0.0 and b.dcm_feedback_y <= 0.0) or not sensors_usable:
            return np.zeros(2)
        omega = math.sqrt(self.robot.gravity_mps2 / b.com_height_m)
        est = self.observer.state
        error = (est[0] + est[1] / omega) - (planned_state[0] + planned_state[1] / omega)
        excess = np.sign(error) * np.maximum(np.abs(error) - b.dcm_deadband_m, 0.0)
        offset = -np.array([b.dcm_feedback_x, b.dcm_feedback_y]) * excess
        return np.clip(offset, -MAX_COMPENSATION_M, MAX_COMPENSATION_M)

    def _measure(self, sensors: SensorReadings, support: Side) -> tuple[np.ndarray | None, np.ndarray | None]:
        """CoM (2,) and FSR ZMP (2,) in G from the sensors; None where the readings are unusable.

        Forward kinematics of the measured legs puts the support sole flat at its stand
        place (the inertial unit's tilt, when finite, replaces the torso's roll and pitch);
        the arms and head hold their posture, so their share comes from the command.
        One kernel call (:func:`omnikick.kinematics.tick.measure`).
        """
        q, tilt = self._measure_inputs(sensors)
        if q is None:
            return None, None
        out = self._measured
        found = tick.measure(q, _SIDE_CODE[support], tilt, self._leg_idx, self._leg_offsets, self._leg_k,
                             self._leg_k2, self._leg_mass, self._leg_com, self.kin.total_mass_kg, self._upper_cmd,
                             self.kin.foot_height_m, self.stand.sole_xyz[support], self._fsr_stack, self._forces,
                             self._pos, self._rot, out)
        if found == 0:
            return None, None
        return out[:2].copy(), (out[2:].copy() if found == 2 else None)

    def _measure_inputs(self, sensors: SensorReadings) -> tuple[np.ndarray | None, np.ndarray]:
        """The measurement kernel's inputs: encoders (None if of the wrong shape) and tilt (NaN if unusable).

        The FSR readings go into ``self._forces`` (2, 4), zeros for a foot whose array has the wrong shape
        or whose finite positive readings sum to less than ``balance.fsr_contact_n``.
        """
        forces = self._forces
        for row, reading in enumerate((sensors.fsr_left_n, sensors.fsr_right_n)):
            f = np.asarray(reading, dtype=float)
            forces[row] = f if f.shape == (4,) else 0.0  # a missing foot's sensors add nothing
        contact_n = self.params.balance.fsr_contact_n
        if contact_n > 0.0:
            tick.drop_light_feet(forces, contact_n)  # a foot in the air: its offsets and noise are no pressure
        tilt = np.asarray(sensors.torso_roll_pitch_rad, dtype=float)
        if tilt.shape != (2,):
            tilt = tilt[:2] if tilt.size >= 2 and np.all(np.isfinite(tilt)) else self._no_tilt
        q = np.asarray(sensors.joint_positions_rad, dtype=float)
        return (q if q.shape == self._cmd.shape else None), tilt

    def _whole_body(self, plan: KickPlan, com_target: np.ndarray, kick_sole: np.ndarray, kick_yaw: float,
                    q_prev: np.ndarray, com_prev_in_torso: np.ndarray,
                    psi: float) -> tuple[np.ndarray, np.ndarray, bool]:
        """Joints (26,) and torso position (3,) in G putting the CoM at ``com_target`` (2,).

        ``q_prev`` and ``com_prev_in_torso`` (the CoM of ``q_prev`` in the torso frame)
        warm-start the exact method; ``psi`` is the torso yaw in G [rad]. Analytic IK of
        the kick leg (which sets HipYawPitch), then of the support leg
        (:func:`omnikick.kinematics.tick.whole_body`).
        """
        sup, kick = plan.support_side, plan.kick_side
        z = self.stand.torso_xyz[2]
        sup_sole = self.stand.sole_xyz[sup]
        if self.params.balance.com_method == "two-link" and self._two_link is not None:
            ankle_g = sup_sole + np.array([0.0, 0.0, self.kin.foot_height_m])
            com_rel = np.array([com_target[0] - ankle_g[0], com_target[1] - ankle_g[1],
                                self.stand_com_g[2] - ankle_g[2]])
            hip_xy = ankle_g[:2] + self._two_link.hip_for_com(com_rel)
            torso = np.array([*(hip_xy - self.kin.hip_in_torso(sup)[:2]), z])
            exact, iterations = False, 1
        else:
            torso = np.array([0.0, 0.0, z])
            exact, iterations = True, self.com_iterations
        upper = self.kin.upper_body_moment(q_prev) if iterations > 1 else self._no_upper
        q = np.empty_like(self._cmd)
        reachable = tick.whole_body(float(psi), float(kick_yaw), np.asarray(com_target, dtype=float),
                                    np.asarray(kick_sole, dtype=float), sup_sole, torso, exact, iterations,
                                    _SIDE_CODE[kick], np.asarray(q_prev, dtype=float),
                                    np.asarray(com_prev_in_torso, dtype=float), self._leg_idx, self._hips,
                                    self.ik.l1, self.ik.l2, self.ik.min_reach_m, self.ik.max_reach_m,
                                    self._leg_lower, self._leg_upper, self.kin.foot_height_m, self._leg_offsets,
                                    self._leg_k, self._leg_k2, self._leg_mass, self._leg_com,
                                    self.kin.total_mass_kg, upper, self._pos, self._rot, q)
        return q, torso, bool(reachable)

    def _com_of(self, q: np.ndarray, upper_moment: np.ndarray | None = None) -> np.ndarray:
        """CoM of joint vector ``q`` in the torso frame (3,) [m] (``upper_moment``: that of its arms and head)."""
        out = np.empty(3)
        tick.command_com(np.asarray(q, dtype=float), self._leg_idx, self._leg_offsets, self._leg_k, self._leg_k2,
                         self._leg_mass, self._leg_com, self.kin.total_mass_kg,
                         self.kin.upper_body_moment(q) if upper_moment is None else upper_moment,
                         self._pos, self._rot, out)
        return out

    def _limit(self, q: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        """``q`` clamped to the speed limits from ``q_prev`` and to the joint limits; HipYawPitch shared."""
        q = np.array(q, dtype=float)
        tick.limit(q, np.asarray(q_prev, dtype=float), self._max_step, self._lower, self._upper, _HYP_L, _HYP_R)
        return q

    def _set_command(self, q: np.ndarray) -> None:
        """Keep ``q`` as the current command and the CoM it puts in the torso frame."""
        self._cmd = q
        self._upper_cmd = self.kin.upper_body_moment(q)
        self._com_cmd_in_torso = self._com_of(q, self._upper_cmd)
