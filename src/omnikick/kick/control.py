"""Steps 2–7 of the engine's tick, from the measurement to the command sent, as compiled kernels.

:meth:`omnikick.kick.engine.KickEngine.step` runs, per tick, the measurement, the observer's predict and
update, the preview controller's advance, the balance feedback, the CoM placement with
both legs' IK, the joint and speed limits and the command's CoM, each a stage of
:mod:`omnikick.kick.stages`. Each is a small kernel or a few scalar operations;
:func:`control_tick` runs them all in one call with the same arithmetic in the same order
(the same kernels where there are), so only the per-call overhead goes. The stages are its
readable version and its test oracle (``tests/behaviour/test_engine_safety.py``).

The engine takes this path (:class:`FusedTick`) in the usual case (exact CoM method, no
capture-point feedback, a finite reference and jerk); anything else goes stage by stage.
:func:`command_tick` (:class:`CommandTick`) does the same for steps 6–7, the ankle ZMP control, the
gyro damping and the command's sag, pitch and lead offsets within the limits, whenever the engine is
``fused``; the stages of :mod:`omnikick.kick.stages.ankle` are its oracle. :func:`tick_and_command`
(:meth:`FusedTick.step_and_command`) runs both in one call, the engine's usual tick (the yaw lead off).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from omnikick._jit import jit, mv
from omnikick.balance.observer import ComKalmanFilter, predict_state, scalar_update
from omnikick.balance.preview import PreviewController, advance_state
from omnikick.interface import SensorReadings
from omnikick.kick.model import LegModel, pack
from omnikick.kick.parameters import BalanceParams
from omnikick.kick.planner import KickPlan, StandGeometry
from omnikick.kick.references import ZmpReferences
from omnikick.kick.stages.ankle import ANKLES, HIP_PITCH, AnkleZmpControl, GyroDamping
from omnikick.kick.stages.feedback import ComZmpFeedback
from omnikick.kick.stages.measurement import SIDE_CODE, Measurement
from omnikick.kick.stages.placement import ComPlacement, Posture
from omnikick.kinematics import tick
from omnikick.kinematics.kernels import np_clip
from omnikick.kinematics.tick import Warmstart

#: :func:`control_tick` status bits.
REACHABLE = 1  # both legs reached their targets
COMMANDED = 2  # the new joints were finite and are the command now; their CoM is in ``com_in_torso``
POSTURE_CHANGED = 4  # finite, but the arms or head moved: the caller works out the command's CoM
COM_MEASURED = 8  # ``measured[:2]`` holds a CoM measurement
ZMP_MEASURED = 16  # ``measured[2:]`` holds an FSR ZMP


@jit
def _same_float(a: float, b: float) -> bool:
    """``a`` and ``b`` are the same float, zero signs included."""
    return a == b and (a != 0.0 or math.copysign(1.0, a) == math.copysign(1.0, b))


class TickInputs(NamedTuple):
    """What :func:`control_tick` reads of one tick (G frame, SI units)."""

    q_meas: np.ndarray  # (26,) encoders (the command where they are of the wrong shape: not measurable)
    measurable: bool  # the encoders have the right shape
    tilt: np.ndarray  # (2,) the inertial unit's roll and pitch (NaN if unusable)
    fsr: tuple[np.ndarray, np.ndarray]  # (4,) each: the left and the right foot's FSR readings [N]
    forces: np.ndarray  # (2, 4) where they go (Measurement.forces), a foot bearing less than ``contact_n`` zeroed
    feedforward: np.ndarray  # (2,) the preview's Σ f_i p_ref(k + i)
    zmp_desired: np.ndarray  # (2,) [m]
    psi: float  # torso yaw [rad]
    kick_yaw: float  # [rad]
    kick_sole: np.ndarray  # (3,) [m]


class TickState(NamedTuple):
    """The stages' state :func:`control_tick` updates in place: observer, preview, and the feedback's offset in."""

    obs_x: np.ndarray  # (3, 2) the observer's [c, ċ, c̈]
    obs_p: np.ndarray  # (3, 3) its covariance
    pre_x: np.ndarray  # (3, 2) the preview's state
    pre_u: np.ndarray  # (2,) its last jerk
    delta: np.ndarray  # (2,) the CoM–ZMP feedback's offset before the tick [m]


class TickOutputs(NamedTuple):
    """Where :func:`control_tick` writes."""

    measured: np.ndarray  # (4,) measured CoM (x, y) and FSR ZMP (x, y) [m]
    new_delta: np.ndarray  # (2,) the feedback's offset after the tick [m]
    com_target: np.ndarray  # (2,) [m]
    q: np.ndarray  # (26,) the new command [rad]
    torso: np.ndarray  # (3,) [m]
    com_in_torso: np.ndarray  # (3,) the command's CoM in the torso frame [m]
    com_cmd: np.ndarray  # (3,) the command's CoM in G [m]
    zmp_model: np.ndarray  # (2,) the preview's model ZMP [m]


def plan_record(fields: dict[str, object]) -> np.ndarray:
    """The constants of a plan for :func:`control_tick` as one record (:func:`omnikick.kick.model.pack`).

    Fields: ``support``, ``kick`` (0 left, 1 right), ``support_sole`` (3,), the torso height ``z``, ``iterations``,
    ``contact_n`` (``balance.fsr_contact_n``); the
    observer's ``obs_a`` (3, 3), ``obs_b`` (3,), ``obs_q`` (3, 3), ``h_com`` (3,), ``r_com``, ``h_zmp``
    (3,), ``r_zmp``; the preview's ``pre_a``, ``pre_b``, ``pre_k``, ``pre_c``; the feedback's
    ``feedback_gain``, ``com_gain``, ``zmp_gain``, ``com_x_fraction``, ``zmp_x_fraction``,
    ``leak_s``, ``dt``, ``max_offset``.
    """
    return pack(fields)


@jit
def control_tick(inputs: TickInputs, posture: Warmstart, state: TickState, out: TickOutputs, plan: np.ndarray,
                 model: np.ndarray) -> int:
    """One tick from the sensor readings to the new command; returns the status bits.

    In order: the FSR readings into ``forces`` (a foot bearing less than ``contact_n`` in all zeroed); the
    measured CoM and FSR ZMP (:func:`omnikick.kinematics.tick.measure`, if
    ``measurable``) into ``measured``; observer predict with the preview's last jerk
    ``pre_u`` and update with the usable measurements; the preview advance with
    ``feedforward``; the feedback offset ``new_delta`` from ``delta`` (with the ZMP term when
    there is a measured ZMP); the CoM target; CoM placement and IK from ``posture`` (the
    command, its CoM and its arms' moment) into ``q`` and ``torso``; the limits; then, if ``q``
    is finite and the arms held their posture, its CoM into ``com_in_torso`` and ``com_cmd``
    (in G). ``zmp_model`` gets the preview's model ZMP. ``plan``: :func:`plan_record`; ``model``:
    :attr:`omnikick.kick.model.LegModel.packed`.
    """
    q_meas, measurable, tilt, fsr, forces, feedforward, zmp_desired, psi, kick_yaw, kick_sole = inputs
    q_prev, _, upper_moment = posture
    obs_x, obs_p, pre_x, pre_u, delta = state
    measured, new_delta, com_target, q, torso, com_in_torso, com_cmd, zmp_model = out
    c = plan[0]
    m = model[0]
    # 1. the FSR readings (Measurement.readings)
    for i in range(4):
        forces[0, i] = fsr[0][i]
        forces[1, i] = fsr[1][i]
    if c.contact_n > 0.0:
        tick.drop_light_feet(forces, c.contact_n)
    found = 0
    if measurable:
        found = tick.measure(q_meas, c.support, tilt, upper_moment, c.support_sole, forces, model, measured)
    com_ok, zmp_ok = found >= 1, found == 2
    com_meas, zmp_meas = measured[0:2], measured[2:4]
    measured_bits = (COM_MEASURED if com_ok else 0) | (ZMP_MEASURED if zmp_ok else 0)
    # 2. observer
    predict_state(c.obs_a, c.obs_b, c.obs_q, pre_u, obs_x, obs_p)
    if com_ok and math.isfinite(com_meas[0]) and math.isfinite(com_meas[1]):
        scalar_update(obs_x, obs_p, c.h_com, com_meas, c.r_com)
    if zmp_ok and math.isfinite(zmp_meas[0]) and math.isfinite(zmp_meas[1]):
        scalar_update(obs_x, obs_p, c.h_zmp, zmp_meas, c.r_zmp)
    # 3. preview (feedforward), then the balance feedback on its CoM target
    planned_x, planned_y = pre_x[0, 0], pre_x[0, 1]
    advance_state(c.pre_a, c.pre_b, c.pre_k, feedforward, pre_x, pre_u)
    if c.feedback_gain <= 0.0:
        new_delta[0] = delta[0]
        new_delta[1] = delta[1]
    else:
        rx = c.com_gain * (planned_x - obs_x[0, 0]) * c.com_x_fraction
        ry = c.com_gain * (planned_y - obs_x[0, 1])
        rx = rx - delta[0] / c.leak_s
        ry = ry - delta[1] / c.leak_s
        if zmp_ok:
            rx = rx + c.zmp_gain * (zmp_meas[0] - zmp_desired[0]) * c.zmp_x_fraction
            ry = ry + c.zmp_gain * (zmp_meas[1] - zmp_desired[1])
        new_delta[0] = np_clip(delta[0] + c.dt * rx, -c.max_offset, c.max_offset)
        new_delta[1] = np_clip(delta[1] + c.dt * ry, -c.max_offset, c.max_offset)
    com_target[0] = pre_x[0, 0] + new_delta[0]
    com_target[1] = pre_x[0, 1] + new_delta[1]
    zm = mv(pre_x.T, c.pre_c)  # C x
    zmp_model[0] = zm[0]
    zmp_model[1] = zm[1]
    # 4.–5. CoM placement, leg IK, limits
    torso[0] = 0.0
    torso[1] = 0.0
    torso[2] = c.z
    reachable = tick.whole_body(tick.SoleTargets(psi, kick_yaw, com_target, kick_sole), posture,
                                tick.Stance(c.support_sole, True, c.iterations, c.kick), model, torso, q)
    status = (REACHABLE if reachable else 0) | measured_bits
    if not tick.limit(q, q_prev, m.max_step, m.lower, m.upper, m.hyp_left, m.hyp_right):
        return status
    upper_joints = m.upper_joints
    for i in range(upper_joints.shape[0]):
        j = upper_joints[i]
        if not _same_float(q[j], q_prev[j]):
            return status | POSTURE_CHANGED
    tick.command_com(q, upper_moment, model, com_in_torso)
    g = tick.com_in_ground(torso, psi, com_in_torso)
    for a in range(3):
        com_cmd[a] = g[a]
    return status | COMMANDED


class CommandInputs(NamedTuple):
    """What :func:`command_tick` reads of one tick (steps 6–7 of :meth:`omnikick.kick.engine.KickEngine.step`)."""

    q: np.ndarray  # (26,) the posture's joints [rad]
    zmp: tuple[np.ndarray, np.ndarray]  # (2,) each: the measured FSR ZMP (any values if not ``zmp_measured``), the desired one
    zmp_measured: bool
    single_support: bool
    gyro: np.ndarray  # (3,) [rad/s] (NaN if unusable)
    psi: float  # torso yaw [rad]
    shares: tuple[float, float]  # :func:`omnikick.kick.stages.ankle.roll_shares`: support, kick
    sag: np.ndarray  # (26,) the sag compensation's offsets [rad]
    pitch: float  # the kick foot's pitch [rad] (omnikick.kick.timing)
    lead: float  # the hip yaw's lead [rad] (yaw lead and hip-yaw tracking)


class CommandState(NamedTuple):
    """What :func:`command_tick` updates: the ankle offsets (2,) [rad] in place, the new commands into the buffers."""

    ankle: np.ndarray  # (2,) the ankle ZMP control's pitch and roll offsets [rad]
    last_sent: np.ndarray  # (26,) the command meant last tick [rad]
    last_command: np.ndarray  # (26,) the command sent last tick [rad]
    sent: np.ndarray  # (26,) out: the command meant (posture, ankle offsets, gyro damping)
    command: np.ndarray  # (26,) out: the command sent (with sag, pitch and lead)


def command_record(fields: dict[str, object]) -> np.ndarray:
    """The constants of :func:`command_tick` for a plan as one record (:func:`omnikick.kick.model.pack`).

    Joint indices ``sup_pitch``, ``sup_roll`` (the support ankle), ``sup_hip_pitch``, ``kick_roll``,
    ``kick_pitch`` (the kick ankle); the ``balance`` gains ``ankle_gain``, ``ankle_leak_s``, ``ankle_bound``,
    ``pitch_s``, ``roll_s``, ``roll_after_s``, ``roll_kick_nms``, ``hip_pitch_s``; ``kick_roll_kp`` (the kick
    ankle roll servo's stiffness) and ``dt``.
    """
    return pack(fields)


@jit
def command_tick(inputs: CommandInputs, state: CommandState, consts: np.ndarray, model: np.ndarray) -> None:
    """Steps 6–7 of the tick in one call, the arithmetic of the stages in their order.

    :class:`omnikick.kick.stages.ankle.AnkleZmpControl` (the offsets), :class:`~omnikick.kick.stages.ankle.GyroDamping`
    (``sent``, within the limits from ``last_sent``), then ``sent`` plus the sag offsets, the kick foot's
    pitch and the hip yaw's lead, within the limits from ``last_command`` (``command``).
    """
    q, zmp, zmp_measured, single_support, gyro, psi, shares, sag, pitch, lead = inputs
    ankle, last_sent, last_command, sent, command = state
    c = consts[0]
    m = model[0]
    # 6. the ankle ZMP control
    a_pitch, a_roll = ankle[0], ankle[1]
    if not (c.ankle_gain <= 0.0 and a_pitch == 0.0 and a_roll == 0.0):
        r_pitch, r_roll = -a_pitch / c.ankle_leak_s, -a_roll / c.ankle_leak_s
        if c.ankle_gain > 0.0 and single_support and zmp_measured:
            measured, desired = zmp
            r_pitch -= c.ankle_gain * (measured[0] - desired[0])
            r_roll += c.ankle_gain * (measured[1] - desired[1])
        ankle[0] = np_clip(a_pitch + c.dt * r_pitch, -c.ankle_bound, c.ankle_bound)
        ankle[1] = np_clip(a_roll + c.dt * r_roll, -c.ankle_bound, c.ankle_bound)
    # ... and the gyro damping
    for i in range(q.shape[0]):
        sent[i] = q[i]
    d_pitch, d_roll = ankle[0], ankle[1]
    roll_gain = c.roll_s + shares[0] * (c.roll_after_s - c.roll_s)
    kick_gain = shares[1] * c.roll_kick_nms / c.kick_roll_kp
    if c.pitch_s > 0.0 or roll_gain > 0.0 or kick_gain > 0.0 or c.hip_pitch_s != 0.0:
        gx, gy = gyro[0], gyro[1]
        if math.isfinite(gx) and math.isfinite(gy):
            cos_psi, sin_psi = math.cos(psi), math.sin(psi)
            roll_rate = cos_psi * gx - sin_psi * gy
            d_pitch += c.pitch_s * (sin_psi * gx + cos_psi * gy)
            d_roll += roll_gain * roll_rate
            sent[c.sup_hip_pitch] += c.hip_pitch_s * gy
            if kick_gain > 0.0:
                sent[c.kick_roll] += kick_gain * roll_rate
    sent[c.sup_pitch] += d_pitch
    sent[c.sup_roll] += d_roll
    tick.limit(sent, last_sent, m.max_step, m.lower, m.upper, m.hyp_left, m.hyp_right)
    # 7. the sag offsets, the kick foot's pitch and the hip yaw's lead
    for i in range(sent.shape[0]):
        command[i] = sent[i] + sag[i]
    if pitch != 0.0:
        command[c.kick_pitch] += pitch
    if lead != 0.0:
        command[m.hyp_left] += lead
        command[m.hyp_right] += lead
    tick.limit(command, last_command, m.max_step, m.lower, m.upper, m.hyp_left, m.hyp_right)


class FinishInputs(NamedTuple):
    """What :func:`tick_and_command` needs for steps 6–7 besides :class:`TickInputs` (see :class:`CommandInputs`)."""

    single_support: bool
    gyro: np.ndarray  # (3,) [rad/s]
    shares: tuple[float, float]
    sag: np.ndarray  # (26,) [rad]
    pitch: float  # [rad]
    lead_gain: float  # the hip-yaw tracking's gain this tick (0 outside the kick foot's flight)
    consts: np.ndarray  # command_record of the plan


@jit
def tick_and_command(inputs: TickInputs, posture: Warmstart, state: TickState, out: TickOutputs, plan: np.ndarray,
                     model: np.ndarray, finish: FinishInputs, command_state: CommandState) -> int:
    """:func:`control_tick`, then :func:`command_tick` on the posture it leaves, in one call; its status bits.

    The hip yaw's lead is the hip-yaw tracking's (:meth:`omnikick.kick.stages.tracking.FootTracking.hip_yaw`:
    ``lead_gain`` × (planned − measured HipYawPitch) where the encoder is finite); the yaw lead
    (:mod:`omnikick.kick.stages.yaw_lead`) must be off.
    """
    status = control_tick(inputs, posture, state, out, plan, model)
    q_meas, _, _, _, _, _, zmp_desired, psi, _, _ = inputs
    measured, _, _, q_new, _, _, _, _ = out
    single_support, gyro, shares, sag, pitch, lead_gain, consts = finish
    m = model[0]
    q = q_new if status & (COMMANDED | POSTURE_CHANGED) else posture[0]  # the posture after the tick
    lead = 0.0
    if lead_gain > 0.0:
        encoder = q_meas[m.hyp_left]
        lead += lead_gain * (q[m.hyp_left] - encoder) if math.isfinite(encoder) else 0.0
    command_tick((q, (measured[2:4], zmp_desired), (status & ZMP_MEASURED) != 0, single_support, gyro, psi, shares,
                  sag, pitch, lead), command_state, consts, model)
    return status


class CommandTick:
    """Steps 6–7 of the tick in one call of :func:`command_tick`, on the ankle ZMP control's own state.

    Args:
        ankle: the ankle ZMP control it stands in for (its ``offsets`` are updated).
        gyro: the gyro damping it stands in for (its gains and the ankle roll stiffnesses).
        model: the legs' tables.

    """

    def __init__(self, ankle: AnkleZmpControl, gyro: GyroDamping, model: LegModel) -> None:
        self.ankle = ankle
        self.gyro = gyro
        self.model = model
        self.consts = np.zeros(0)  # command_record of the plan

    def configure(self, plan: KickPlan) -> None:
        """Gather the constants of :func:`command_tick` for ``plan``."""
        a, b = self.ankle.balance, self.gyro.balance
        support, kick = plan.support_side, plan.kick_side
        self.consts = command_record({
            "sup_pitch": ANKLES[support][0], "sup_roll": ANKLES[support][1], "sup_hip_pitch": HIP_PITCH[support],
            "kick_roll": ANKLES[kick][1], "kick_pitch": ANKLES[kick][0],
            "ankle_gain": a.ankle_zmp_gain, "ankle_leak_s": a.ankle_leak_s, "ankle_bound": a.ankle_max_offset_rad,
            "pitch_s": b.gyro_damping_pitch_s, "roll_s": b.gyro_damping_roll_s,
            "roll_after_s": b.gyro_damping_roll_after_s, "roll_kick_nms": b.gyro_damping_roll_kick_nms,
            "hip_pitch_s": b.gyro_damping_hip_pitch_s, "kick_roll_kp": float(self.gyro.roll_stiffness[kick]),
            "dt": float(self.ankle.dt)})

    def step(self, inputs: CommandInputs | tuple[Any, ...], last_sent: np.ndarray,
             last_command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The command meant (posture, ankle offsets, gyro damping) and the command sent, (26,) each [rad].

        ``inputs``: :class:`CommandInputs`, or a plain tuple of its fields in their order (its ``shares`` a plain
        tuple too), which numba reads twice as fast.
        """
        state = self.state(last_sent, last_command)
        command_tick(inputs, state, self.consts, self.model.packed)
        return self.keep(state)

    def state(self, last_sent: np.ndarray, last_command: np.ndarray) -> tuple[np.ndarray, ...]:
        """A tick's :class:`CommandState`: the ankle offsets as an array, the last commands, fresh output buffers."""
        return (np.array(self.ankle.offsets), last_sent, last_command, np.empty_like(last_sent),
                np.empty_like(last_sent))

    def keep(self, state: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray]:
        """Keep the ankle offsets a call left in ``state``; the command meant and the command sent it made."""
        ankle, _, _, sent, command = state
        self.ankle.offsets = (float(ankle[0]), float(ankle[1]))
        return sent, command


class BalanceResult(NamedTuple):
    """What steps 2–5 of a tick computed (fused or stage by stage), G [m]."""

    zmp_measured: np.ndarray | None  # (2,)
    zmp_model: np.ndarray  # (2,)
    com_target: np.ndarray  # (2,)
    com_commanded: np.ndarray  # (3,)
    com_measured: np.ndarray | None  # (2,)
    planned_com: np.ndarray  # (2,): the preview's CoM before this tick's advance
    torso: np.ndarray  # (3,)
    reachable: bool


class BalanceStages(NamedTuple):
    """The stages :class:`FusedTick` runs in one call, whose state it updates in place."""

    measurement: Measurement
    observer: ComKalmanFilter
    preview: PreviewController
    feedback: ComZmpFeedback
    placement: ComPlacement


class FusedTick:
    """Steps 2–5 of the tick in one call of :func:`control_tick`, on the stages' own state.

    Args:
        stages: the stages it stands in for.
        model: the legs' tables.
        stand: the stand pose in G.
        balance: the ``balance`` parameters of the plan.
        dt: control period [s].

    """

    def __init__(self, stages: BalanceStages, model: LegModel, stand: StandGeometry, balance: BalanceParams,
                 dt: float) -> None:
        self.stages = stages
        self.model = model
        self.stand = stand
        self.balance = balance
        self.dt = dt
        self.plan = np.zeros(0)  # plan_record of the plan

    def configure(self, plan: KickPlan) -> None:
        """Gather the arguments of :func:`control_tick` that stay fixed during ``plan``."""
        st, b = self.stages, self.balance
        obs_a, obs_b, obs_q, _, _, h_com, r_com, h_zmp, r_zmp = st.observer.kernel_state()
        pre_a, pre_b, pre_k, pre_c = st.preview.kernel_state()[:4]
        fb = st.feedback
        self.plan = plan_record({
            "support": SIDE_CODE[plan.support_side], "kick": SIDE_CODE[plan.kick_side],
            "support_sole": self.stand.sole_xyz[plan.support_side], "z": float(self.stand.torso_xyz[2]),
            "iterations": st.placement.com_iterations, "contact_n": float(st.measurement.contact_n),
            "obs_a": obs_a, "obs_b": obs_b, "obs_q": obs_q, "h_com": h_com, "r_com": r_com, "h_zmp": h_zmp,
            "r_zmp": r_zmp, "pre_a": pre_a, "pre_b": pre_b, "pre_k": pre_k, "pre_c": pre_c,
            "feedback_gain": b.zmp_feedback_gain, "com_gain": fb.com_gain, "zmp_gain": fb.zmp_gain,
            "com_x_fraction": b.com_feedback_x_fraction, "zmp_x_fraction": b.zmp_feedback_x_fraction,
            "leak_s": b.feedback_leak_s, "dt": self.dt, "max_offset": b.feedback_max_offset_m})

    def step(self, k: int, refs: ZmpReferences, target: tuple[np.ndarray, float, float], sensors: SensorReadings,
             posture: Posture) -> BalanceResult | None:
        """One tick at reference row ``k`` for ``target``: kick sole (3,) [m], its yaw and the torso's [rad].

        Updates ``posture``. ``sensors`` are the sensor guard's (:mod:`omnikick.kick.sensor_guard`): float64 arrays of
        the right shapes, NaN where a reading was implausible.

        None (nothing done) where the stages would do something else than the kernel: a jerk
        that is not finite (the observer raises) or an empty reference slice (the preview raises).
        """
        return self._run(k, refs, target, sensors, posture, None)

    def step_and_command(self, k: int, refs: ZmpReferences, target: tuple[np.ndarray, float, float],
                         sensors: SensorReadings, posture: Posture,
                         finish: tuple[CommandTick, tuple[Any, ...], np.ndarray, np.ndarray],
                         ) -> tuple[BalanceResult, np.ndarray, np.ndarray] | None:
        """:meth:`step` and steps 6–7 in one call (:func:`tick_and_command`): its result, the command meant and sent.

        The commands are :meth:`CommandTick.step`'s. ``finish``: the command stage, its :class:`FinishInputs`
        but ``consts`` (a plain tuple, ``shares`` too), the command meant and the command sent last tick.
        """
        command_tick_, extra, last_sent, last_command = finish
        state = command_tick_.state(last_sent, last_command)
        result = self._run(k, refs, target, sensors, posture, ((*extra, command_tick_.consts), state))
        if result is None:
            return None
        return (result, *command_tick_.keep(state))

    def _run(self, k: int, refs: ZmpReferences, target: tuple[np.ndarray, float, float], sensors: SensorReadings,
             posture: Posture, finish: tuple[tuple[Any, ...], tuple[np.ndarray, ...]] | None) -> BalanceResult | None:
        """:meth:`step`, or with ``finish`` (:class:`FinishInputs` and :class:`CommandState`) steps 6–7 too."""
        st = self.stages
        pre_x, pre_u = st.preview.kernel_state()[4:]
        if not (math.isfinite(pre_u[0]) and math.isfinite(pre_u[1])):
            return None
        feedforward = refs.feedforward(k)
        if feedforward is None:
            return None
        obs_x, obs_p = st.observer.kernel_state()[3:5]
        kick_sole, kick_yaw, psi = target
        delta, com_target, q = np.empty(2), np.empty(2), np.empty_like(posture.q)
        torso, com_in_torso, com_cmd, zmp_model = np.empty(3), np.empty(3), np.empty(3), np.empty(2)
        measured = np.empty(4)
        planned_com = st.preview.com_xy
        # plain tuples in the order of the named ones (numba reads those a few times faster)
        args = ((sensors.joint_positions_rad, True, sensors.torso_roll_pitch_rad, (sensors.fsr_left_n, sensors.fsr_right_n),
                 st.measurement.forces, feedforward, refs.desired[k], psi, float(kick_yaw),
                 np.asarray(kick_sole, dtype=float)),
                (posture.q, posture.com_in_torso, posture.upper_moment),
                (obs_x, obs_p, pre_x, pre_u, st.feedback.offset),
                (measured, delta, com_target, q, torso, com_in_torso, com_cmd, zmp_model),
                self.plan, self.model.packed)
        status = control_tick(*args) if finish is None else tick_and_command(*args, *finish)
        st.feedback.offset = delta
        if status & COMMANDED:
            posture.q = q
            posture.com_in_torso = com_in_torso  # the arms held their posture: the upper moment stays
        else:
            if status & POSTURE_CHANGED:
                posture.set(q)
            com_cmd = tick.com_in_ground(torso, psi, posture.com_in_torso)
        return BalanceResult(measured[2:].copy() if status & ZMP_MEASURED else None, zmp_model, com_target, com_cmd,
                             measured[:2] if status & COM_MEASURED else None, planned_com, torso,
                             bool(status & REACHABLE))
