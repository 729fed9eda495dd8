"""The kick leg's planned strike against its servos' torque–speed envelope.

The planner knows a servo profile's ratings per joint (:mod:`omnikick.robot.servos`): the
stall torque τ_s and the no-load speed ω₀ of each drive. For a plan it computes the kick leg's
joints along the strike (the via-point path from the retraction point to the end point, T
seconds), solved by the leg IK with the torso where the kick limits assume it (over the
support foot's ZMP, at the stand height, turned by the torso yaw), and from them the torques
the strike needs: inverse dynamics of the leg as a chain fixed at the torso (Newton–Euler,
link masses, CoMs and inertias of the robot table, each drive's reflected rotor inertia), the
derivatives by central differences at the control period.

Available torque at speed ω is the DC motor's line τ_s (1 − |ω|/ω₀) while the motor drives
the motion (τ ω > 0) and τ_s, its current limit, while it brakes. The **envelope margin** is
the smallest, over the strike's ticks and the kick leg's joints, of the margin of (ω, τ) in
that drive's envelope (:func:`margins`): 0 on it, 1 at rest without load, negative beyond
it. The planner stretches a strike whose margin is below ``limits.envelope_margin`` in
time (its path unchanged: speeds scale with 1/s, accelerations with 1/s²) by the least
factor that meets it, at most ``limits.envelope_max_stretch``, and reports the margin of the plan it
keeps.

The torso is taken as fixed during the strike (it moves a few centimetres per second
over the support foot); the support leg is not checked (it holds the robot, slowly).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from omnikick._jit import jit
from omnikick.kinematics.forward import Kinematics
from omnikick.kinematics.kernels import chain_fk
from omnikick.kinematics.leg_ik import LegIK
from omnikick.kinematics.transforms import rot_z
from omnikick.robot.nao import LEG_JOINTS, RobotModel, Side
from omnikick.robot.servos import ServoProfile


@dataclass(frozen=True)
class LegRatings:
    """The kick leg's drive ratings, leg order HipYawPitch … AnkleRoll (6,) each.

    Attributes:
        stall_torque_nm: torque at rest [N·m] (a position servo's ceiling).
        no_load_speed_radps: speed at which the torque reaches 0 [rad/s] (a position servo's speed limit).
        armature_kgm2: reflected rotor inertia [kg·m²].
        torque_speed_line: True for a DC motor's line; False for a position servo's flat ceiling.

    """

    stall_torque_nm: np.ndarray
    no_load_speed_radps: np.ndarray
    armature_kgm2: np.ndarray
    torque_speed_line: bool

    @classmethod
    def of(cls, robot: RobotModel, profile: ServoProfile, side: Side) -> LegRatings:
        servos = [profile.joint(robot.joint(name)) for name in LEG_JOINTS[side]]
        if side == "right" and profile.kind == "dcmotor":  # RHipYawPitch has no motor: the left one's ratings
            servos[0] = profile.joint(robot.joint("LHipYawPitch"))
        return cls(np.array([s.stall_torque_nm for s in servos]), np.array([s.no_load_speed_radps for s in servos]),
                   np.array([s.armature for s in servos]), profile.kind == "dcmotor")


@dataclass(frozen=True)
class StrikeMotion:
    """The kick leg's joints along the planned strike at the control period.

    Attributes:
        dt_s: sample period [s].
        q: joint angles (n, 6) [rad], leg order.
        qd: speeds (n, 6) [rad/s]; qdd: accelerations (n, 6) [rad/s²] (central differences).
        torque_nm: inverse-dynamics torques (n, 6) [N·m] of the strike as planned (stretch 1).
        gravity_nm: their gravity part (n, 6) [N·m] (independent of the stretch).

    """

    dt_s: float
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    torque_nm: np.ndarray
    gravity_nm: np.ndarray

    def torques(self, stretch: float) -> np.ndarray:
        """Torques (n, 6) [N·m] of the same path run ``stretch`` times slower: inertial part / stretch²."""
        return self.gravity_nm + (self.torque_nm - self.gravity_nm) / (stretch * stretch)


@dataclass(frozen=True)
class EnvelopeReport:
    """How a plan's strike sits in the kick leg's torque–speed envelope.

    Attributes:
        margin: the envelope margin of the kept strike [-] (see the module doc).
        joint: the joint that sets it.
        peak_speed_ratio: largest planned |ω| ÷ ω₀ over the kick leg [-].
        peak_torque_ratio: largest planned |τ| ÷ τ_s over the kick leg [-].
        stretch: the factor the strike's duration was multiplied by (1: as planned).
        servo: the profile the ratings are of.
        speed_ratio: the planned speeds ÷ no-load speeds (n, 6), signed, leg order (for plots).
        torque_ratio: the planned torques ÷ stall torques (n, 6), signed.

    """

    margin: float
    joint: str
    peak_speed_ratio: float
    peak_torque_ratio: float
    stretch: float
    servo: str
    speed_ratio: np.ndarray | None = None
    torque_ratio: np.ndarray | None = None


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The cross product over the last axis (3), broadcast: :func:`numpy.cross`'s arithmetic, without its overhead."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


class LegFrames(NamedTuple):
    """A leg's links along joint angles q (n, 6), in the torso frame: what its inverse dynamics needs of q alone."""

    pos: np.ndarray  # (n, 6, 3) joint origins [m]
    axes: np.ndarray  # (n, 6, 3) unit joint axes
    com: np.ndarray  # (n, 6, 3) link CoMs [m]
    inertia: np.ndarray  # (n, 6, 3, 3) link inertias about their CoMs [kg·m²]


@jit
def _chain_fk_each(q: np.ndarray, chain: tuple[np.ndarray, np.ndarray, np.ndarray], pos: np.ndarray,
                   rot: np.ndarray) -> None:
    """:meth:`Kinematics.leg_link_poses` of every row of ``q`` (n, 6) into ``pos`` (n, 6, 3), ``rot`` (n, 6, 3, 3).

    ``chain``: the leg's joint offsets (6, 3) and axis matrices K, K² (6, 3, 3) (:func:`chain_fk`'s).
    """
    offsets, k_axis, k2_axis = chain
    for s in range(q.shape[0]):
        chain_fk(q[s], offsets, k_axis, k2_axis, pos[s], rot[s])


def leg_frames(kin: Kinematics, side: Side, q: np.ndarray) -> LegFrames:
    """:class:`LegFrames` of the ``side`` leg along ``q`` (n, 6), by forward kinematics."""
    robot = kin.robot
    names = LEG_JOINTS[side]
    links = [robot.link(name) for name in names]
    com_local = np.array([link.com_m for link in links])
    inertia_local = []
    for link in links:
        ixx, iyy, izz, ixy, ixz, iyz = link.inertia_kgm2
        inertia_local.append(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    axis_local = np.array([robot.joint(name).axis for name in names], dtype=float)
    axis_local /= np.linalg.norm(axis_local, axis=1, keepdims=True)
    n = len(q)
    pos, rot = np.empty((n, 6, 3)), np.empty((n, 6, 3, 3))
    _, offsets, k_axis, k2_axis = kin.stacked_leg_tables()[:4]
    code = 0 if side == "left" else 1
    _chain_fk_each(np.ascontiguousarray(q, dtype=float), (offsets[code], k_axis[code], k2_axis[code]), pos, rot)
    inertia = np.empty((n, 6, 3, 3))
    for i in range(6):
        inertia[:, i] = rot[:, i] @ inertia_local[i] @ np.swapaxes(rot[:, i], 1, 2)
    return LegFrames(pos, np.einsum("knij,nj->kni", rot, axis_local), pos + np.einsum("knij,nj->kni", rot, com_local),
                     inertia)


def inverse_dynamics(kin: Kinematics, side: Side, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray,
                     armature: np.ndarray, gravity_mps2: float,
                     frames: LegFrames | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Joint torques (n, 6) [N·m] of a leg fixed at the torso moving along q, q̇, q̈ (n, 6), and their gravity part.

    Newton–Euler, outwards for the links' motion and inwards for the wrenches: for joint j,
    ``τ_j = a_j · Σ_{i ≥ j} [(c_i − p_j) × m_i (c̈_i − g) + I_i α_i + ω_i × I_i ω_i] + armature_j q̈_j``
    with the links' CoM accelerations c̈_i and angular accelerations α_i from the chain's
    velocity recursion (exact, no differencing of positions). ``frames``: :func:`leg_frames` of ``q``,
    where the caller has them (several motions along the same q).
    """
    pos, axes, com, inertias = leg_frames(kin, side, q) if frames is None else frames
    mass = np.array([kin.robot.link(name).mass_kg for name in LEG_JOINTS[side]])
    g = np.array([0.0, 0.0, -gravity_mps2])
    n = len(q)
    w, wd, a = np.zeros((n, 3)), np.zeros((n, 3)), np.zeros((n, 3))  # link i's ω, α; joint i's origin's acceleration
    force, moment = np.empty((n, 6, 3)), np.empty((n, 6, 3))
    for i in range(6):
        if i > 0:  # the origin of joint i rides on link i − 1
            r = pos[:, i] - pos[:, i - 1]
            a = a + _cross(wd, r) + _cross(w, _cross(w, r))
        wd = wd + axes[:, i] * qdd[:, i, None] + _cross(w, axes[:, i] * qd[:, i, None])
        w = w + axes[:, i] * qd[:, i, None]
        rc = com[:, i] - pos[:, i]
        acc = a + _cross(wd, rc) + _cross(w, _cross(w, rc))
        inertia = inertias[:, i]
        force[:, i] = mass[i] * (acc - g)
        moment[:, i] = np.einsum("kij,kj->ki", inertia, wd) + _cross(w, np.einsum("kij,kj->ki", inertia, w))
    tau, tau_g = np.empty((n, 6)), np.empty((n, 6))
    for j in range(6):
        lever = com[:, j:] - pos[:, j, None]
        total = (_cross(lever, force[:, j:]) + moment[:, j:]).sum(axis=1)
        total_g = _cross(lever, -mass[j:, None] * g).sum(axis=1)
        tau[:, j] = np.einsum("ki,ki->k", axes[:, j], total) + armature[j] * qdd[:, j]
        tau_g[:, j] = np.einsum("ki,ki->k", axes[:, j], total_g)
    return tau, tau_g


@jit
def _cross3(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> tuple[float, float, float]:
    """The cross product a × b of two 3-vectors given by their components."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@jit
def _newton_euler(frames: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], mass: np.ndarray,
                  gravity: np.ndarray, qd: np.ndarray, qdd: np.ndarray, armature: np.ndarray, tau: np.ndarray,
                  tau_g: np.ndarray) -> None:
    """:func:`inverse_dynamics`'s arithmetic as plain loops, one sample at a time, into ``tau`` and ``tau_g`` (n, 6).

    ``frames``: :class:`LegFrames`' arrays (pos, axes, com, inertia); ``gravity`` (3,) [m/s²].
    """
    pos, axes, com, inertia = frames
    force = np.empty((6, 3))
    moment = np.empty((6, 3))
    for k in range(pos.shape[0]):
        w0 = w1 = w2 = 0.0  # link i's angular velocity, its angular acceleration, joint i's origin's acceleration
        wd0 = wd1 = wd2 = 0.0
        a0 = a1 = a2 = 0.0
        for i in range(6):
            if i > 0:  # the origin of joint i rides on link i − 1
                r0, r1, r2 = pos[k, i, 0] - pos[k, i - 1, 0], pos[k, i, 1] - pos[k, i - 1, 1], pos[k, i, 2] - pos[k, i - 1, 2]
                c0, c1, c2 = _cross3(wd0, wd1, wd2, r0, r1, r2)
                e0, e1, e2 = _cross3(w0, w1, w2, r0, r1, r2)
                f0, f1, f2 = _cross3(w0, w1, w2, e0, e1, e2)
                a0, a1, a2 = a0 + c0 + f0, a1 + c1 + f1, a2 + c2 + f2
            x0, x1, x2 = axes[k, i, 0], axes[k, i, 1], axes[k, i, 2]
            c0, c1, c2 = _cross3(w0, w1, w2, x0 * qd[k, i], x1 * qd[k, i], x2 * qd[k, i])
            wd0, wd1, wd2 = wd0 + x0 * qdd[k, i] + c0, wd1 + x1 * qdd[k, i] + c1, wd2 + x2 * qdd[k, i] + c2
            w0, w1, w2 = w0 + x0 * qd[k, i], w1 + x1 * qd[k, i], w2 + x2 * qd[k, i]
            r0, r1, r2 = com[k, i, 0] - pos[k, i, 0], com[k, i, 1] - pos[k, i, 1], com[k, i, 2] - pos[k, i, 2]
            c0, c1, c2 = _cross3(wd0, wd1, wd2, r0, r1, r2)
            e0, e1, e2 = _cross3(w0, w1, w2, r0, r1, r2)
            f0, f1, f2 = _cross3(w0, w1, w2, e0, e1, e2)
            force[i, 0] = mass[i] * (a0 + c0 + f0 - gravity[0])
            force[i, 1] = mass[i] * (a1 + c1 + f1 - gravity[1])
            force[i, 2] = mass[i] * (a2 + c2 + f2 - gravity[2])
            m = inertia[k, i]
            iw0 = m[0, 0] * w0 + m[0, 1] * w1 + m[0, 2] * w2
            iw1 = m[1, 0] * w0 + m[1, 1] * w1 + m[1, 2] * w2
            iw2 = m[2, 0] * w0 + m[2, 1] * w1 + m[2, 2] * w2
            g0, g1, g2 = _cross3(w0, w1, w2, iw0, iw1, iw2)
            moment[i, 0] = m[0, 0] * wd0 + m[0, 1] * wd1 + m[0, 2] * wd2 + g0
            moment[i, 1] = m[1, 0] * wd0 + m[1, 1] * wd1 + m[1, 2] * wd2 + g1
            moment[i, 2] = m[2, 0] * wd0 + m[2, 1] * wd1 + m[2, 2] * wd2 + g2
        for j in range(6):
            t0 = t1 = t2 = 0.0
            s0 = s1 = s2 = 0.0
            for i in range(j, 6):
                l0, l1, l2 = com[k, i, 0] - pos[k, j, 0], com[k, i, 1] - pos[k, j, 1], com[k, i, 2] - pos[k, j, 2]
                c0, c1, c2 = _cross3(l0, l1, l2, force[i, 0], force[i, 1], force[i, 2])
                t0, t1, t2 = t0 + c0 + moment[i, 0], t1 + c1 + moment[i, 1], t2 + c2 + moment[i, 2]
                e0, e1, e2 = _cross3(l0, l1, l2, -mass[i] * gravity[0], -mass[i] * gravity[1], -mass[i] * gravity[2])
                s0, s1, s2 = s0 + e0, s1 + e1, s2 + e2
            x0, x1, x2 = axes[k, j, 0], axes[k, j, 1], axes[k, j, 2]
            tau[k, j] = x0 * t0 + x1 * t1 + x2 * t2 + armature[j] * qdd[k, j]
            tau_g[k, j] = x0 * s0 + x1 * s1 + x2 * s2


def inverse_dynamics_compiled(kin: Kinematics, side: Side, frames: LegFrames, qd: np.ndarray, qdd: np.ndarray,
                              armature: np.ndarray, gravity_mps2: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`inverse_dynamics` along ``frames`` (:func:`leg_frames` of q) as one compiled call: the planner's.

    The same equations; the NumPy function is its oracle (``tests/unit/kick/test_oracles.py``, to rounding).
    """
    n = frames.pos.shape[0]
    tau, tau_g = np.empty((n, 6)), np.empty((n, 6))
    mass = np.array([kin.robot.link(name).mass_kg for name in LEG_JOINTS[side]])
    _newton_euler(tuple(np.ascontiguousarray(f, dtype=float) for f in frames), mass,
                  np.array([0.0, 0.0, -gravity_mps2]), np.ascontiguousarray(qd, dtype=float),
                  np.ascontiguousarray(qdd, dtype=float), np.ascontiguousarray(armature, dtype=float), tau, tau_g)
    return tau, tau_g


class StrikePath(NamedTuple):
    """The planned strike: kick-sole positions (n, 3) in G [m] along its path, at yaw ``sole_yaw_rad`` [rad]."""

    sole_positions: np.ndarray
    sole_yaw_rad: float


class TorsoPose(NamedTuple):
    """The torso held still: its origin (3,) in G [m] and its yaw [rad]."""

    position: np.ndarray
    yaw_rad: float


def strike_joints(ik: LegIK, side: Side, path: StrikePath, torso: TorsoPose) -> np.ndarray:
    """The kick leg's joints (n, 6) [rad] along ``path`` with the sole flat, the torso fixed at ``torso``."""
    r_torso = rot_z(torso.yaw_rad)
    r_sole = r_torso.T @ rot_z(path.sole_yaw_rad)
    return ik.solve_soles(side, r_sole, (np.asarray(path.sole_positions) - torso.position) @ r_torso)  # rows: Rᵀ(p − o)


def joint_motion(kin: Kinematics, side: Side, q: np.ndarray, dt_s: float, armature: np.ndarray,
                 gravity_mps2: float) -> StrikeMotion:
    """The :class:`StrikeMotion` of joints ``q`` (n, 6) sampled every ``dt_s``."""
    qd = np.gradient(q, dt_s, axis=0)
    qdd = np.gradient(qd, dt_s, axis=0)
    tau, tau_g = inverse_dynamics(kin, side, q, qd, qdd, armature, gravity_mps2)
    return StrikeMotion(dt_s, q, qd, qdd, tau, tau_g)


def envelope_margins(omega: np.ndarray, tau: np.ndarray, ratings: LegRatings) -> np.ndarray:
    """Per sample and joint (n, 6): the margin of speeds ω and torques τ (n, 6) in the drives' envelope.

    A DC motor driving the motion (τ ω > 0) has ``1 − |τ|/τ_s − |ω|/ω₀`` (its torque–speed
    line), braking ``1 − max(|τ|/τ_s, |ω|/ω₀)`` (the current limit); a position servo
    ``1 − max(|τ|/τ_s, |ω|/ω₀)`` (its ceiling and speed limit). 0 on the envelope, negative beyond.
    """
    speed = np.abs(omega) / ratings.no_load_speed_radps
    torque = np.abs(tau) / ratings.stall_torque_nm
    outside = np.maximum(torque, speed)
    if ratings.torque_speed_line:
        outside = np.where(tau * omega > 0.0, torque + speed, outside)
    return np.asarray(1.0 - outside)


def margins(motion: StrikeMotion, ratings: LegRatings, stretch: float) -> np.ndarray:
    """Per tick and joint (n, 6): :func:`envelope_margins` of the motion run ``stretch`` times slower."""
    return envelope_margins(motion.qd / stretch, motion.torques(stretch), ratings)


def report(omega: np.ndarray, tau: np.ndarray, ratings: LegRatings, stretch: float, names: tuple[str, ...],
           servo: str) -> EnvelopeReport:
    """The :class:`EnvelopeReport` of a strike with joint speeds ω and torques τ (n, 6)."""
    margin = envelope_margins(omega, tau, ratings)
    joint = int(np.unravel_index(np.argmin(margin), margin.shape)[1])
    speed, torque = omega / ratings.no_load_speed_radps, tau / ratings.stall_torque_nm
    return EnvelopeReport(margin=float(margin.min()), joint=names[joint],
                          peak_speed_ratio=float(np.abs(speed).max()), peak_torque_ratio=float(np.abs(torque).max()),
                          stretch=float(stretch), servo=servo, speed_ratio=speed, torque_ratio=torque)


def envelope(motion: StrikeMotion, ratings: LegRatings, stretch: float, names: tuple[str, ...],
             servo: str) -> EnvelopeReport:
    """The :class:`EnvelopeReport` of ``motion`` run ``stretch`` times slower."""
    return report(motion.qd / stretch, motion.torques(stretch), ratings, stretch, names, servo)


def least_stretch(motion: StrikeMotion, ratings: LegRatings, target: float, max_stretch: float) -> float:
    """The smallest factor in [1, max_stretch] (to 0.001) whose margin is at least ``target`` (max_stretch if none).

    Slower, the speeds fall as 1/s and the inertial torques as 1/s²: the margin grows with s.
    """
    if float(margins(motion, ratings, 1.0).min()) >= target:
        return 1.0
    if float(margins(motion, ratings, max_stretch).min()) < target:
        return max_stretch
    low, high = 1.0, max_stretch
    while high - low > 1e-3:
        mid = 0.5 * (low + high)
        low, high = (low, mid) if float(margins(motion, ratings, mid).min()) >= target else (mid, high)
    return math.ceil(high * 1000.0) / 1000.0
