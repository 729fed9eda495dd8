"""The engine's per-tick kinematics fused into a few compiled kernels (:func:`omnikick._jit.jit`).

:class:`omnikick.kick.engine.KickEngine` runs, every tick, the forward kinematics of the
measured legs with the CoM and the FSR ZMP in the ground frame, two analytic leg IK
solves, the joint and speed limits and the CoM of the command. Written with NumPy on
3-vectors, the per-call overhead dominates; here each of those steps is one kernel
call on preallocated buffers.

The kernels repeat the arithmetic of the NumPy code they replace (:class:`omnikick.kinematics.forward.Kinematics`,
:class:`omnikick.kinematics.leg_ik.LegIK`, their test oracles) operation by operation, element-wise
operations as scalar loops in the same order; the small matrix products are plain loops too
(:func:`omnikick._jit.mm`), where NumPy's BLAS may fuse multiplies and adds, so the two agree to
rounding (about 1e-16 relative), not to the bit. A BLAS call cost more than the 3×3 product it made:
the per-tick kernels took 24.6 → 17.2 µs (median of 2000 calls, this machine), 36 → 28 µs with the
simulator's five steps between calls. Without numba the kernels run as plain Python on the same
arrays (same results, slower).

Leg data is stacked per side: index 0 is the left leg, 1 the right one. The robot's tables come
as one structured array ``model`` of one record (:meth:`omnikick.kick.model.LegModel.packed`:
joint indices, chain offsets and axes, link masses and CoMs, IK geometry, joint limits, FSR
positions, work buffers for the link frames); the per-call data as a few named tuples
(:class:`SoleTargets`, :class:`Warmstart`, :class:`Stance`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from omnikick._jit import jit, mm, mv
from omnikick.balance.zmp import weighted_mean_zmp
from omnikick.kinematics import transforms
from omnikick.kinematics.kernels import chain_fk, leg_ik, links_moment, np_clip

LEFT, RIGHT = 0, 1
#: ``leg_ik``'s tolerance beyond a joint limit before a joint counts as clamped [rad]
#: (as :meth:`omnikick.kinematics.leg_ik.LegIK.solve`).
LIMIT_TOLERANCE_RAD = 1e-12
#: The FSR ZMP is undefined below this total force [N] (:func:`omnikick.balance.zmp.fsr_zmp`'s default).
MIN_FSR_TOTAL_N = 1.0

#: :func:`omnikick.kinematics.transforms.rot_z`, compiled for the kernels (one implementation).
rot_z = jit(transforms.rot_z)


class SoleTargets(NamedTuple):
    """What :func:`whole_body` places: torso yaw ``psi`` [rad] and kick-foot yaw [rad], CoM (2,) and kick sole (3,) in G [m]."""

    psi: float
    kick_yaw: float
    com_target: np.ndarray
    kick_sole: np.ndarray


class Warmstart(NamedTuple):
    """The previous joints (26,) [rad], their CoM in the torso frame (3,) [m] and their arms' moment (3,) [kg m]."""

    q_prev: np.ndarray
    com_prev_in_torso: np.ndarray
    upper_moment: np.ndarray


class Stance(NamedTuple):
    """The support sole in G (3,) [m], the CoM method (``exact``; its ``iterations``) and the kick leg (0 left, 1 right)."""

    support_sole: np.ndarray
    exact: bool
    iterations: int
    kick: int


@jit
def legs_fk(q: np.ndarray, leg_idx: np.ndarray, offsets: np.ndarray, k: np.ndarray, k2: np.ndarray,
            pos: np.ndarray, rot: np.ndarray) -> None:
    """Both legs' link frames of the joint vector ``q`` (26,) into ``pos`` (2, 6, 3) and ``rot`` (2, 6, 3, 3)."""
    angles = np.empty(6)
    for side in range(2):
        for j in range(6):
            angles[j] = q[leg_idx[side, j]]
        chain_fk(angles, offsets[side], k[side], k2[side], pos[side], rot[side])


@jit
def legs_com(upper_moment: np.ndarray, pos: np.ndarray, rot: np.ndarray, leg_mass: np.ndarray,
             leg_com: np.ndarray, total_mass: float, out: np.ndarray) -> None:
    """Whole-body CoM in the torso frame (3,) into ``out``: (upper + left + right moments) / total mass."""
    left = links_moment(pos[LEFT], rot[LEFT], leg_mass[LEFT], leg_com[LEFT])
    right = links_moment(pos[RIGHT], rot[RIGHT], leg_mass[RIGHT], leg_com[RIGHT])
    for a in range(3):
        out[a] = ((upper_moment[a] + left[a]) + right[a]) / total_mass


@jit
def _measure_in(r_t: np.ndarray, support: int, sole_g: np.ndarray, com_t: np.ndarray, forces: np.ndarray,
                model: np.ndarray, out: np.ndarray) -> bool:
    """:func:`measure` once the torso orientation ``r_t`` in G is known (C or F layout, as NumPy had it)."""
    m = model[0]
    pos, rot = m.pos, m.rot
    sole_t = np.empty(3)
    for a in range(3):
        sole_t[a] = pos[support, 5, a] - rot[support, 5, a, 2] * m.foot_height_m
    p_t = sole_g - mv(r_t, sole_t)
    com = p_t + mv(r_t, com_t)
    out[0] = com[0]
    out[1] = com[1]
    # FSR ZMP (paper eq. 5): the force-weighted mean of both feet's sensor points in G
    points = np.empty((8, 2))
    for side in range(2):
        in_torso = pos[side, 5] + mm(m.fsr[side], rot[side, 5].T)
        in_g = p_t + mm(in_torso, r_t.T)
        for i in range(4):
            points[4 * side + i, 0] = in_g[i, 0]
            points[4 * side + i, 1] = in_g[i, 1]
    return weighted_mean_zmp(points, forces.ravel(), MIN_FSR_TOTAL_N, out[2:])


@jit
def drop_light_feet(forces: np.ndarray, contact_n: float) -> None:
    """Zero each row (a foot's FSRs) of ``forces`` (2, 4) whose finite positive readings sum to less than ``contact_n``."""
    for row in range(forces.shape[0]):
        total = 0.0
        for i in range(forces.shape[1]):
            v = forces[row, i]
            if math.isfinite(v) and v > 0.0:
                total += v
        if total < contact_n:
            forces[row, :] = 0.0


@jit
def measure(q: np.ndarray, support: int, tilt: np.ndarray, upper_moment: np.ndarray, sole_g: np.ndarray,
            forces: np.ndarray, model: np.ndarray, out: np.ndarray) -> int:
    """CoM (x, y) and FSR ZMP (x, y) in G from encoders ``q``, tilt and FSR ``forces`` (2, 4) into ``out`` (4,).

    The support sole is taken to stand at ``sole_g`` with the torso orientation of the
    measured leg, or of the inertial unit's ``tilt`` (roll, pitch) and the leg's yaw when
    both are finite; the arms and head contribute ``upper_moment`` (that of the command).
    Returns 0 if ``q`` is not finite (nothing measured), 1 for the CoM only, 2 for both.
    """
    for i in range(q.shape[0]):
        if not math.isfinite(q[i]):
            return 0
    m = model[0]
    pos, rot = m.pos, m.rot
    legs_fk(q, m.joints, m.offsets, m.k, m.k2, pos, rot)
    com_t = np.empty(3)
    legs_com(upper_moment, pos, rot, m.mass, m.com, m.total_mass_kg, com_t)
    if math.isfinite(tilt[0]) and math.isfinite(tilt[1]):
        # omnikick.kinematics.transforms.rpy(roll, pitch, yaw_of(r_t)) with r_t = rot[5]ᵀ
        roll, pitch = tilt[0], tilt[1]
        yaw = math.atan2(rot[support, 5, 0, 1], rot[support, 5, 0, 0])
        cr, sr = math.cos(roll), math.sin(roll)
        cp, sp = math.cos(pitch), math.sin(pitch)
        cy, sy = math.cos(yaw), math.sin(yaw)
        r_t = np.empty((3, 3))
        r_t[0, 0] = cy * cp
        r_t[0, 1] = cy * sp * sr - sy * cr
        r_t[0, 2] = cy * sp * cr + sy * sr
        r_t[1, 0] = sy * cp
        r_t[1, 1] = sy * sp * sr + cy * cr
        r_t[1, 2] = sy * sp * cr - cy * sr
        r_t[2, 0] = -sp
        r_t[2, 1] = cp * sr
        r_t[2, 2] = cp * cr
        zmp = _measure_in(r_t, support, sole_g, com_t, forces, model, out)
    else:
        zmp = _measure_in(rot[support, 5].T, support, sole_g, com_t, forces, model, out)
    return 2 if zmp else 1


@jit
def kick_sole_in_ground(q_kick: np.ndarray, q_support: np.ndarray, kick: int, support_sole: np.ndarray,
                        model: np.ndarray, out: np.ndarray) -> None:
    """The kick leg's sole (3,) in G into ``out``, the support sole flat at ``support_sole`` (3,) in G.

    The kick leg's joints from ``q_kick``, the support leg's from ``q_support`` (26,) each (one may be the
    encoders, the other the command); ``kick`` 0 left, 1 right. The ground frame has the support sole's
    orientation: ``out = support_sole + R_sᵀ (p_k − p_s)``, soles in the torso frame.
    """
    m = model[0]
    sup = 1 - kick
    pos, rot = m.pos, m.rot
    angles = np.empty(6)
    for side, q in ((sup, q_support), (kick, q_kick)):
        for j in range(6):
            angles[j] = q[m.joints[side, j]]
        chain_fk(angles, m.offsets[side], m.k[side], m.k2[side], pos[side], rot[side])
    h = m.foot_height_m
    d = np.empty(3)
    for a in range(3):
        d[a] = (pos[kick, 5, a] - rot[kick, 5, a, 2] * h) - (pos[sup, 5, a] - rot[sup, 5, a, 2] * h)
    for a in range(3):
        acc = rot[sup, 5, 0, a] * d[0]
        acc += rot[sup, 5, 1, a] * d[1]
        acc += rot[sup, 5, 2, a] * d[2]
        out[a] = support_sole[a] + acc


@jit
def _solve_sole(r: np.ndarray, sole: np.ndarray, side: int, model: np.ndarray, fixed_q0: float,
                out: np.ndarray) -> bool:
    """:meth:`omnikick.kinematics.leg_ik.LegIK.solve_sole` of leg ``side`` into ``out`` (6,); whether the target was met.

    ``r`` must be C-contiguous (``LegIK.solve`` makes it so before the IK kernel).
    """
    m = model[0]
    lower, upper = m.leg_lower[side], m.leg_upper[side]
    ankle = np.empty(3)
    for a in range(3):
        ankle[a] = sole[a] + r[a, 2] * m.foot_height_m
    clamped = leg_ik(side == LEFT, r, ankle, m.hips[side], (m.l1, m.l2, m.min_reach_m, m.max_reach_m), fixed_q0,
                     (lower, upper), out)
    limited = False
    for j in range(6):
        if out[j] < lower[j] - LIMIT_TOLERANCE_RAD or out[j] > upper[j] + LIMIT_TOLERANCE_RAD:
            limited = True
    if limited:
        for j in range(6):
            out[j] = np_clip(out[j], lower[j], upper[j])
    return clamped == 0.0 and not limited


@jit
def whole_body(target: SoleTargets, previous: Warmstart, stance: Stance, model: np.ndarray, torso: np.ndarray,
               q: np.ndarray) -> bool:
    """CoM placement and both legs' IK (:class:`omnikick.kick.stages.placement.ComPlacement`) into ``q`` (26,).

    ``torso`` (3,) holds the torso position's height (and, for the two-link method, its
    position) on entry and the torso position in G on return; with ``stance.exact`` it starts at
    the CoM target minus the CoM ``previous.com_prev_in_torso`` of ``previous.q_prev``, and
    ``stance.iterations`` corrections follow. ``previous.upper_moment`` is the arms' and head's
    moment of ``q_prev`` (theirs stay in ``q``). Returns whether both legs reached their targets.
    """
    psi, kick_yaw, com_target, kick_sole = target
    q_prev, com_prev_in_torso, upper_moment = previous
    sup_sole, exact, iterations, kick = stance
    m = model[0]
    sup = 1 - kick
    r_t = rot_z(psi)
    r_kick = mm(r_t.T, rot_z(kick_yaw))
    r_sup = np.ascontiguousarray(r_t.T)
    if exact:
        c_g = mv(r_t, com_prev_in_torso)
        torso[0] = com_target[0] - c_g[0]
        torso[1] = com_target[1] - c_g[1]
    for i in range(q.shape[0]):
        q[i] = q_prev[i]
    angles_k = np.empty(6)
    angles_s = np.empty(6)
    rel = np.empty(3)
    com_t = np.empty(3)
    reachable = True
    for it in range(iterations):
        for a in range(3):
            rel[a] = kick_sole[a] - torso[a]
        ok_k = _solve_sole(r_kick, mv(r_t.T, rel), kick, model, math.nan, angles_k)
        for a in range(3):
            rel[a] = sup_sole[a] - torso[a]
        ok_s = _solve_sole(r_sup, mv(r_t.T, rel), sup, model, angles_k[0], angles_s)
        reachable = ok_k and ok_s
        for j in range(6):
            q[m.joints[kick, j]] = angles_k[j]
            q[m.joints[sup, j]] = angles_s[j]
        if it + 1 < iterations:
            legs_fk(q, m.joints, m.offsets, m.k, m.k2, m.pos, m.rot)
            legs_com(upper_moment, m.pos, m.rot, m.mass, m.com, m.total_mass_kg, com_t)
            c_g = mv(r_t, com_t)
            torso[0] = com_target[0] - c_g[0]
            torso[1] = com_target[1] - c_g[1]
    return reachable


@jit
def limit(q: np.ndarray, q_prev: np.ndarray, max_step: np.ndarray, lower: np.ndarray, upper: np.ndarray,
          hyp_left: int, hyp_right: int) -> bool:
    """:class:`omnikick.kick.stages.limits.JointLimits` in place on ``q``; returns whether ``q`` is all finite."""
    finite = True
    for i in range(q.shape[0]):
        v = np_clip(q[i], q_prev[i] - max_step[i], q_prev[i] + max_step[i])
        q[i] = np_clip(v, lower[i], upper[i])
    q[hyp_right] = q[hyp_left]
    for i in range(q.shape[0]):
        if not math.isfinite(q[i]):
            finite = False
    return finite


@jit
def command_com(q: np.ndarray, upper_moment: np.ndarray, model: np.ndarray, out: np.ndarray) -> None:
    """CoM of the joint vector ``q`` in the torso frame (3,) into ``out`` (``Kinematics.com_in_torso_with_legs``)."""
    m = model[0]
    legs_fk(q, m.joints, m.offsets, m.k, m.k2, m.pos, m.rot)
    legs_com(upper_moment, m.pos, m.rot, m.mass, m.com, m.total_mass_kg, out)


@jit
def com_in_ground(torso: np.ndarray, psi: float, com_in_torso: np.ndarray) -> np.ndarray:
    """``torso + rot_z(psi) @ com_in_torso`` (3,)."""
    return torso + mv(rot_z(psi), com_in_torso)


@jit
def hip_yaw_pitch_mismatch(psi: float, kick_yaw: float, kick_sole: np.ndarray, sup_sole: np.ndarray,
                           torso: np.ndarray, kick: int, model: np.ndarray) -> float:
    """HipYawPitch of the kick leg's free IK minus the support leg's at torso yaw ``psi`` [rad].

    The function whose root :meth:`omnikick.kick.stages.placement.ComPlacement.torso_yaw` seeks; soles in G.
    """
    sup = 1 - kick
    r_t = rot_z(psi)
    rel = np.empty(3)
    for a in range(3):
        rel[a] = kick_sole[a] - torso[a]
    angles_k = np.empty(6)
    angles_s = np.empty(6)
    _solve_sole(mm(r_t.T, rot_z(kick_yaw)), mv(r_t.T, rel), kick, model, math.nan, angles_k)
    for a in range(3):
        rel[a] = sup_sole[a] - torso[a]
    _solve_sole(np.ascontiguousarray(r_t.T), mv(r_t.T, rel), sup, model, math.nan, angles_s)
    return angles_k[0] - angles_s[0]


@jit
def dry_run_links(q: np.ndarray, torso: np.ndarray, psi: float, upper: tuple[np.ndarray, float], model: np.ndarray,
                  links: np.ndarray, com_in_torso: np.ndarray) -> None:
    """One tick of the planning dry run (:mod:`omnikick.kick.dry_run`): the point masses' positions in G.

    ``links`` (13, 3) gets the 12 leg links' CoMs (left leg, then right) and the upper body's
    (torso, head and arms as one body; ``upper``: its moment (3,) [kg m] and mass [kg]) for
    joints ``q`` with the torso at ``torso`` (3,), yaw ``psi``; ``com_in_torso`` (3,) the
    whole-body CoM in the torso frame.
    """
    upper_moment, upper_mass = upper
    m = model[0]
    pos, rot, leg_com = m.pos, m.rot, m.com
    legs_fk(q, m.joints, m.offsets, m.k, m.k2, pos, rot)
    local = np.empty((13, 3))
    for side in range(2):
        for n in range(6):
            for i in range(3):
                # np.einsum("nij,nj->ni") sums a contiguous 3-term product as (p0 + p2) + p1
                p0 = rot[side, n, i, 0] * leg_com[side, n, 0]
                p1 = rot[side, n, i, 1] * leg_com[side, n, 1]
                p2 = rot[side, n, i, 2] * leg_com[side, n, 2]
                local[6 * side + n, i] = pos[side, n, i] + ((p0 + p2) + p1)
    for i in range(3):
        local[12, i] = upper_moment[i] / upper_mass
    in_ground = mm(local, rot_z(psi).T)
    for n in range(13):
        for i in range(3):
            links[n, i] = torso[i] + in_ground[n, i]
    legs_com(upper_moment, pos, rot, m.mass, leg_com, m.total_mass_kg, com_in_torso)
