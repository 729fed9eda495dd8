"""The engine's per-tick kinematics fused into a few compiled kernels (:func:`omnikick._jit.jit`).

:class:`omnikick.kick.engine.KickEngine` runs, every tick, the forward kinematics of the
measured legs with the CoM and the FSR ZMP in the ground frame, two analytic leg IK
solves, the joint and speed limits and the CoM of the command. Written with NumPy on
3-vectors, the per-call overhead dominates; here each of those steps is one kernel
call on preallocated buffers.

The kernels repeat the arithmetic of the NumPy code they replace operation by
operation, so the results are the same bit for bit: element-wise operations become
scalar loops in the same order, and every matrix product stays a matrix product
(``@``) on operands of the same memory layout, which numba hands to the same BLAS
routine NumPy calls (its fused multiply-adds included). Without numba the kernels
run as plain Python on the same arrays (same results, slower).

Leg data is stacked per side: index 0 is the left leg, 1 the right one.
"""

from __future__ import annotations

import math

import numpy as np

from omnikick._jit import jit
from omnikick.kinematics.kernels import chain_fk, leg_ik, links_moment, np_clip

LEFT, RIGHT = 0, 1
#: ``leg_ik``'s tolerance beyond a joint limit before a joint counts as clamped [rad]
#: (as :meth:`omnikick.kinematics.leg_ik.LegIK.solve`).
LIMIT_TOLERANCE_RAD = 1e-12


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
def _measure_in(r_t: np.ndarray, support: int, pos: np.ndarray, rot: np.ndarray, foot_height: float,
                sole_g: np.ndarray, com_t: np.ndarray, fsr: np.ndarray, forces: np.ndarray,
                out: np.ndarray) -> bool:
    """:func:`measure` once the torso orientation ``r_t`` in G is known (C or F layout, as NumPy had it)."""
    sole_t = np.empty(3)
    for a in range(3):
        sole_t[a] = pos[support, 5, a] - rot[support, 5, a, 2] * foot_height
    p_t = sole_g - r_t @ sole_t
    com = p_t + r_t @ com_t
    out[0] = com[0]
    out[1] = com[1]
    # FSR ZMP: the force-weighted mean of the sensor points in G (omnikick.balance.zmp.fsr_zmp, min 1 N)
    total = 0.0
    x = 0.0
    y = 0.0
    for side in range(2):
        in_torso = pos[side, 5] + fsr[side] @ rot[side, 5].T
        points = p_t + in_torso @ r_t.T
        for i in range(4):
            f, px, py = forces[side, i], points[i, 0], points[i, 1]
            if math.isfinite(f) and math.isfinite(px) and math.isfinite(py) and f > 0.0:
                total += f
                x += f * px
                y += f * py
    if total < 1.0:
        return False
    out[2] = x / total
    out[3] = y / total
    return True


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
def measure(q: np.ndarray, support: int, tilt: np.ndarray, leg_idx: np.ndarray, offsets: np.ndarray,
            k: np.ndarray, k2: np.ndarray, leg_mass: np.ndarray, leg_com: np.ndarray, total_mass: float,
            upper_moment: np.ndarray, foot_height: float, sole_g: np.ndarray, fsr: np.ndarray,
            forces: np.ndarray, pos: np.ndarray, rot: np.ndarray, out: np.ndarray) -> int:
    """CoM (x, y) and FSR ZMP (x, y) in G from encoders ``q``, tilt and FSR ``forces`` (2, 4) into ``out`` (4,).

    The support sole is taken to stand at ``sole_g`` with the torso orientation of the
    measured leg, or of the inertial unit's ``tilt`` (roll, pitch) and the leg's yaw when
    both are finite; the arms and head contribute ``upper_moment`` (that of the command).
    Returns 0 if ``q`` is not finite (nothing measured), 1 for the CoM only, 2 for both.
    """
    for i in range(q.shape[0]):
        if not math.isfinite(q[i]):
            return 0
    legs_fk(q, leg_idx, offsets, k, k2, pos, rot)
    com_t = np.empty(3)
    legs_com(upper_moment, pos, rot, leg_mass, leg_com, total_mass, com_t)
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
        zmp = _measure_in(r_t, support, pos, rot, foot_height, sole_g, com_t, fsr, forces, out)
    else:
        zmp = _measure_in(rot[support, 5].T, support, pos, rot, foot_height, sole_g, com_t, fsr, forces, out)
    return 2 if zmp else 1


@jit
def rot_z(a: float) -> np.ndarray:
    """Rotation about z (3, 3), as :func:`omnikick.kinematics.transforms.rot_z`."""
    c, s = math.cos(a), math.sin(a)
    out = np.zeros((3, 3))
    out[0, 0] = c
    out[0, 1] = -s
    out[1, 0] = s
    out[1, 1] = c
    out[2, 2] = 1.0
    return out


@jit
def _solve_sole(left: bool, r: np.ndarray, sole: np.ndarray, hip: np.ndarray, l1: float, l2: float,
                min_reach: float, max_reach: float, fixed_q0: float, lower: np.ndarray, upper: np.ndarray,
                foot_height: float, out: np.ndarray) -> bool:
    """:meth:`omnikick.kinematics.leg_ik.LegIK.solve_sole` into ``out`` (6,); returns whether the target was met.

    ``r`` must be C-contiguous (``LegIK.solve`` makes it so before the IK kernel).
    """
    ankle = np.empty(3)
    for a in range(3):
        ankle[a] = sole[a] + r[a, 2] * foot_height
    clamped = leg_ik(left, r, ankle, hip, l1, l2, min_reach, max_reach, fixed_q0, lower, upper, out)
    limited = False
    for j in range(6):
        if out[j] < lower[j] - LIMIT_TOLERANCE_RAD or out[j] > upper[j] + LIMIT_TOLERANCE_RAD:
            limited = True
    if limited:
        for j in range(6):
            out[j] = np_clip(out[j], lower[j], upper[j])
    return clamped == 0.0 and not limited


@jit
def whole_body(psi: float, kick_yaw: float, com_target: np.ndarray, kick_sole: np.ndarray, sup_sole: np.ndarray,
               torso: np.ndarray, exact: bool, iterations: int, kick: int, q_prev: np.ndarray,
               com_prev_in_torso: np.ndarray, leg_idx: np.ndarray, hip: np.ndarray, l1: float, l2: float,
               min_reach: float, max_reach: float, lower: np.ndarray, upper: np.ndarray, foot_height: float,
               offsets: np.ndarray, k: np.ndarray, k2: np.ndarray, leg_mass: np.ndarray, leg_com: np.ndarray,
               total_mass: float, upper_moment: np.ndarray, pos: np.ndarray, rot: np.ndarray,
               q: np.ndarray) -> bool:
    """CoM placement and both legs' IK (:meth:`omnikick.kick.engine.KickEngine._whole_body`) into ``q`` (26,).

    ``torso`` (3,) holds the torso position's height (and, for the two-link method, its
    position) on entry and the torso position in G on return; with ``exact`` it starts at
    the CoM target minus the CoM ``com_prev_in_torso`` of ``q_prev``. ``lower``/``upper``
    are the legs' joint limits (2, 6), ``hip`` the hip centres (2, 3); ``upper_moment``
    is the arms' and head's moment of ``q_prev`` (theirs stay in ``q``). Returns whether
    both legs reached their targets.
    """
    sup = 1 - kick
    r_t = rot_z(psi)
    r_kick = r_t.T @ rot_z(kick_yaw)
    r_sup = np.ascontiguousarray(r_t.T)
    if exact:
        c_g = r_t @ com_prev_in_torso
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
        ok_k = _solve_sole(kick == LEFT, r_kick, r_t.T @ rel, hip[kick], l1, l2, min_reach, max_reach, math.nan,
                           lower[kick], upper[kick], foot_height, angles_k)
        for a in range(3):
            rel[a] = sup_sole[a] - torso[a]
        ok_s = _solve_sole(sup == LEFT, r_sup, r_t.T @ rel, hip[sup], l1, l2, min_reach, max_reach, angles_k[0],
                           lower[sup], upper[sup], foot_height, angles_s)
        reachable = ok_k and ok_s
        for j in range(6):
            q[leg_idx[kick, j]] = angles_k[j]
            q[leg_idx[sup, j]] = angles_s[j]
        if it + 1 < iterations:
            legs_fk(q, leg_idx, offsets, k, k2, pos, rot)
            legs_com(upper_moment, pos, rot, leg_mass, leg_com, total_mass, com_t)
            c_g = r_t @ com_t
            torso[0] = com_target[0] - c_g[0]
            torso[1] = com_target[1] - c_g[1]
    return reachable


@jit
def limit(q: np.ndarray, q_prev: np.ndarray, max_step: np.ndarray, lower: np.ndarray, upper: np.ndarray,
          hyp_left: int, hyp_right: int) -> bool:
    """:meth:`omnikick.kick.engine.KickEngine._limit` in place on ``q``; returns whether ``q`` is all finite."""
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
def command_com(q: np.ndarray, leg_idx: np.ndarray, offsets: np.ndarray, k: np.ndarray, k2: np.ndarray,
                leg_mass: np.ndarray, leg_com: np.ndarray, total_mass: float, upper_moment: np.ndarray,
                pos: np.ndarray, rot: np.ndarray, out: np.ndarray) -> None:
    """CoM of the joint vector ``q`` in the torso frame (3,) into ``out`` (``Kinematics.com_in_torso_with_legs``)."""
    legs_fk(q, leg_idx, offsets, k, k2, pos, rot)
    legs_com(upper_moment, pos, rot, leg_mass, leg_com, total_mass, out)


@jit
def com_in_ground(torso: np.ndarray, psi: float, com_in_torso: np.ndarray) -> np.ndarray:
    """``torso + rot_z(psi) @ com_in_torso`` (3,)."""
    return torso + rot_z(psi) @ com_in_torso


@jit
def hip_yaw_pitch_mismatch(psi: float, kick_yaw: float, kick_sole: np.ndarray, sup_sole: np.ndarray,
                           torso: np.ndarray, kick: int, hip: np.ndarray, l1: float, l2: float, min_reach: float,
                           max_reach: float, lower: np.ndarray, upper: np.ndarray, foot_height: float) -> float:
    """HipYawPitch of the kick leg's free IK minus the support leg's at torso yaw ``psi`` [rad].

    The function whose root :meth:`omnikick.kick.engine.KickEngine._torso_yaw_for` seeks; soles in G.
    """
    sup = 1 - kick
    r_t = rot_z(psi)
    rel = np.empty(3)
    for a in range(3):
        rel[a] = kick_sole[a] - torso[a]
    angles_k = np.empty(6)
    angles_s = np.empty(6)
    _solve_sole(kick == LEFT, r_t.T @ rot_z(kick_yaw), r_t.T @ rel, hip[kick], l1, l2, min_reach, max_reach,
                math.nan, lower[kick], upper[kick], foot_height, angles_k)
    for a in range(3):
        rel[a] = sup_sole[a] - torso[a]
    _solve_sole(sup == LEFT, np.ascontiguousarray(r_t.T), r_t.T @ rel, hip[sup], l1, l2, min_reach, max_reach,
                math.nan, lower[sup], upper[sup], foot_height, angles_s)
    return angles_k[0] - angles_s[0]


@jit
def dry_run_links(q: np.ndarray, torso: np.ndarray, psi: float, leg_idx: np.ndarray, offsets: np.ndarray,
                  k: np.ndarray, k2: np.ndarray, leg_mass: np.ndarray, leg_com: np.ndarray, total_mass: float,
                  upper_moment: np.ndarray, upper_mass: float, pos: np.ndarray, rot: np.ndarray,
                  links: np.ndarray, com_in_torso: np.ndarray) -> None:
    """One tick of :meth:`omnikick.kick.engine.KickEngine._dry_run`: the point masses' positions in G.

    ``links`` (13, 3) gets the 12 leg links' CoMs (left leg, then right) and the upper body's
    (torso, head and arms as one body, moment ``upper_moment`` of mass ``upper_mass``) for
    joints ``q`` with the torso at ``torso`` (3,), yaw ``psi``; ``com_in_torso`` (3,) the
    whole-body CoM in the torso frame.
    """
    legs_fk(q, leg_idx, offsets, k, k2, pos, rot)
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
    in_ground = local @ rot_z(psi).T
    for n in range(13):
        for i in range(3):
            links[n, i] = torso[i] + in_ground[n, i]
    legs_com(upper_moment, pos, rot, leg_mass, leg_com, total_mass, com_in_torso)
