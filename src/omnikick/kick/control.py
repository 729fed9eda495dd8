"""Steps 2–5 of the engine's tick, from the measurement on, fused into one compiled kernel.

:meth:`omnikick.kick.engine.KickEngine.step` runs, per tick, the measurement, the observer's predict and
update, the preview controller's advance, the balance feedback, the CoM placement with
both legs' IK, the joint and speed limits and the command's CoM, each a stage of
:mod:`omnikick.kick.stages`. Each is a small kernel or a few scalar operations;
:func:`control_tick` runs them all in one call with the same arithmetic in the same order
(the same kernels where there are), so only the per-call overhead goes. The stages are its
readable version and its test oracle (``tests/behaviour/test_engine_safety.py``).

The engine takes this path (:class:`FusedTick`) in the usual case (exact CoM method, no
capture-point feedback, a finite reference and jerk); anything else goes stage by stage.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from omnikick._jit import jit
from omnikick.balance.observer import ComKalmanFilter, predict_state, scalar_update
from omnikick.balance.preview import PreviewController, advance_state
from omnikick.interface import SensorReadings
from omnikick.kick.model import HYP_LEFT, HYP_RIGHT, LegModel
from omnikick.kick.parameters import BalanceParams
from omnikick.kick.planner import KickPlan, StandGeometry
from omnikick.kick.references import ZmpReferences
from omnikick.kick.stages.feedback import MAX_OFFSET_M, ComZmpFeedback
from omnikick.kick.stages.measurement import SIDE_CODE, Measurement
from omnikick.kick.stages.placement import ComPlacement, Posture
from omnikick.kinematics import tick
from omnikick.kinematics.kernels import np_clip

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


@jit
def control_tick(q_meas: np.ndarray, measurable: bool, tilt: np.ndarray, forces: np.ndarray, measured: np.ndarray,
                 obs_x: np.ndarray, obs_p: np.ndarray, pre_x: np.ndarray, pre_u: np.ndarray, feedforward: np.ndarray, delta: np.ndarray,
                 zmp_desired: np.ndarray, psi: float, kick_yaw: float, kick_sole: np.ndarray, q_prev: np.ndarray,
                 com_prev_in_torso: np.ndarray, upper_moment: np.ndarray, new_delta: np.ndarray,
                 com_target: np.ndarray, q: np.ndarray, torso: np.ndarray, com_in_torso: np.ndarray,
                 com_cmd: np.ndarray, zmp_model: np.ndarray,
                 # the constants of a plan (KickEngine._control_constants)
                 support: int, fsr: np.ndarray, obs_a: np.ndarray, obs_b: np.ndarray, obs_q: np.ndarray, h_com: np.ndarray, r_com: float,
                 h_zmp: np.ndarray, r_zmp: float, pre_a: np.ndarray, pre_b: np.ndarray, pre_k: np.ndarray,
                 pre_c: np.ndarray, feedback_gain: float, com_gain: float, zmp_gain: float, com_x_fraction: float,
                 zmp_x_fraction: float,
                 leak_s: float, dt: float, max_offset: float, sup_sole: np.ndarray, z: float, iterations: int,
                 kick: int, upper_joints: np.ndarray, leg_idx: np.ndarray, hip: np.ndarray, l1: float, l2: float,
                 min_reach: float, max_reach: float, leg_lower: np.ndarray, leg_upper: np.ndarray,
                 foot_height: float, offsets: np.ndarray, k: np.ndarray, k2: np.ndarray, leg_mass: np.ndarray,
                 leg_com: np.ndarray, total_mass: float, max_step: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                 hyp_left: int, hyp_right: int, pos: np.ndarray, rot: np.ndarray) -> int:
    """One tick from the sensor readings to the new command; returns the status bits.

    In order: the measured CoM and FSR ZMP (:func:`omnikick.kinematics.tick.measure`, if
    ``measurable``: the encoders have the right shape) into ``measured`` (4,); observer predict with the preview's last jerk ``pre_u`` and update with the
    usable measurements; the preview advance with
    ``feedforward``; the feedback offset ``new_delta`` from ``delta`` (with the ZMP term
    when there is a measured ZMP); the CoM target; CoM
    placement and IK from ``q_prev`` (the command, its CoM ``com_prev_in_torso`` and its
    arms' moment ``upper_moment``) into ``q`` and ``torso``; the limits; then, if ``q`` is
    finite and the arms held their posture, its CoM into ``com_in_torso`` and ``com_cmd``
    (in G). ``zmp_model`` gets the preview's model ZMP.
    """
    found = 0
    if measurable:
        found = tick.measure(q_meas, support, tilt, leg_idx, offsets, k, k2, leg_mass, leg_com, total_mass,
                             upper_moment, foot_height, sup_sole, fsr, forces, pos, rot, measured)
    com_ok, zmp_ok = found >= 1, found == 2
    com_meas, zmp_meas = measured[0:2], measured[2:4]
    measured_bits = (COM_MEASURED if com_ok else 0) | (ZMP_MEASURED if zmp_ok else 0)
    # 2. observer
    predict_state(obs_a, obs_b, obs_q, pre_u, obs_x, obs_p)
    if com_ok and math.isfinite(com_meas[0]) and math.isfinite(com_meas[1]):
        scalar_update(obs_x, obs_p, h_com, com_meas, r_com)
    if zmp_ok and math.isfinite(zmp_meas[0]) and math.isfinite(zmp_meas[1]):
        scalar_update(obs_x, obs_p, h_zmp, zmp_meas, r_zmp)
    # 3. preview (feedforward), then the balance feedback on its CoM target
    planned_x, planned_y = pre_x[0, 0], pre_x[0, 1]
    advance_state(pre_a, pre_b, pre_k, feedforward, pre_x, pre_u)
    if feedback_gain <= 0.0:
        new_delta[0] = delta[0]
        new_delta[1] = delta[1]
    else:
        rx = com_gain * (planned_x - obs_x[0, 0]) * com_x_fraction
        ry = com_gain * (planned_y - obs_x[0, 1])
        rx = rx - delta[0] / leak_s
        ry = ry - delta[1] / leak_s
        if zmp_ok:
            rx = rx + zmp_gain * (zmp_meas[0] - zmp_desired[0]) * zmp_x_fraction
            ry = ry + zmp_gain * (zmp_meas[1] - zmp_desired[1])
        new_delta[0] = np_clip(delta[0] + dt * rx, -max_offset, max_offset)
        new_delta[1] = np_clip(delta[1] + dt * ry, -max_offset, max_offset)
    com_target[0] = pre_x[0, 0] + new_delta[0]
    com_target[1] = pre_x[0, 1] + new_delta[1]
    zm = pre_c @ pre_x
    zmp_model[0] = zm[0]
    zmp_model[1] = zm[1]
    # 4.–5. CoM placement, leg IK, limits
    torso[0] = 0.0
    torso[1] = 0.0
    torso[2] = z
    reachable = tick.whole_body(psi, kick_yaw, com_target, kick_sole, sup_sole, torso, True, iterations, kick,
                                q_prev, com_prev_in_torso, leg_idx, hip, l1, l2, min_reach, max_reach, leg_lower,
                                leg_upper, foot_height, offsets, k, k2, leg_mass, leg_com, total_mass,
                                upper_moment, pos, rot, q)
    status = (REACHABLE if reachable else 0) | measured_bits
    if not tick.limit(q, q_prev, max_step, lower, upper, hyp_left, hyp_right):
        return status
    for i in range(upper_joints.shape[0]):
        j = upper_joints[i]
        if not _same_float(q[j], q_prev[j]):
            return status | POSTURE_CHANGED
    tick.command_com(q, leg_idx, offsets, k, k2, leg_mass, leg_com, total_mass, upper_moment, pos, rot,
                     com_in_torso)
    g = tick.com_in_ground(torso, psi, com_in_torso)
    for a in range(3):
        com_cmd[a] = g[a]
    return status | COMMANDED


class FusedResult(NamedTuple):
    """What a fused tick computed for the telemetry: G [m]."""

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
        self.constants: tuple[object, ...] = ()

    def configure(self, plan: KickPlan) -> None:
        """Gather the arguments of :func:`control_tick` that stay fixed during ``plan``."""
        st, m, b = self.stages, self.model, self.balance
        obs_a, obs_b, obs_q, _, _, h_com, r_com, h_zmp, r_zmp = st.observer.kernel_state()
        pre_a, pre_b, pre_k, pre_c = st.preview.kernel_state()[:4]
        fb = st.feedback
        self.constants = (SIDE_CODE[plan.support_side], m.fsr, obs_a, obs_b, obs_q, h_com, r_com, h_zmp, r_zmp,
                          pre_a, pre_b, pre_k, pre_c, b.zmp_feedback_gain, fb.com_gain, fb.zmp_gain,
                          b.com_feedback_x_fraction, b.zmp_feedback_x_fraction, b.feedback_leak_s, self.dt,
                          MAX_OFFSET_M, self.stand.sole_xyz[plan.support_side], float(self.stand.torso_xyz[2]),
                          st.placement.com_iterations, SIDE_CODE[plan.kick_side], m.upper_joints, m.joints, m.hips,
                          m.l1, m.l2, m.min_reach_m, m.max_reach_m, m.leg_lower, m.leg_upper, m.foot_height_m,
                          m.offsets, m.k, m.k2, m.mass, m.com, m.total_mass_kg, m.max_step, m.lower, m.upper,
                          HYP_LEFT, HYP_RIGHT, m.pos, m.rot)

    def step(self, k: int, refs: ZmpReferences, target: tuple[np.ndarray, float], sensors: SensorReadings,
             posture: Posture) -> FusedResult | None:
        """One tick at reference row ``k`` for the kick-sole ``target`` (position (3,), yaw); updates ``posture``.

        None (nothing done) where the stages would do something else than the kernel: a jerk
        that is not finite (the observer raises) or an empty reference slice (the preview raises).
        """
        st = self.stages
        pre_x, pre_u = st.preview.kernel_state()[4:]
        if not (math.isfinite(pre_u[0]) and math.isfinite(pre_u[1])):
            return None
        feedforward = refs.feedforward(st.preview, k)
        if feedforward is None:
            return None
        obs_x, obs_p = st.observer.kernel_state()[3:5]
        psi = refs.yaw_at(k)
        kick_sole, kick_yaw = target
        delta, com_target, q = np.empty(2), np.empty(2), np.empty_like(posture.q)
        torso, com_in_torso, com_cmd, zmp_model = np.empty(3), np.empty(3), np.empty(3), np.empty(2)
        q_meas, tilt = st.measurement.readings(sensors)
        measured = np.empty(4)
        planned_com = st.preview.com_xy
        status = control_tick(
            posture.q if q_meas is None else q_meas, q_meas is not None, tilt, st.measurement.forces, measured,
            obs_x, obs_p, pre_x, pre_u, feedforward,
            st.feedback.offset, refs.desired[k], psi, float(kick_yaw), np.asarray(kick_sole, dtype=float), posture.q,
            posture.com_in_torso, posture.upper_moment, delta, com_target, q, torso, com_in_torso, com_cmd, zmp_model,
            *self.constants)
        st.feedback.offset = delta
        if status & COMMANDED:
            posture.q = q
            posture.com_in_torso = com_in_torso  # the arms held their posture: the upper moment stays
        else:
            if status & POSTURE_CHANGED:
                posture.set(q)
            com_cmd = tick.com_in_ground(torso, psi, posture.com_in_torso)
        return FusedResult(measured[2:].copy() if status & ZMP_MEASURED else None, zmp_model, com_target, com_cmd,
                           measured[:2] if status & COM_MEASURED else None, planned_com, torso,
                           bool(status & REACHABLE))
