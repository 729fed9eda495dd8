"""The per-tick kinematics kernels, compiled with numba when it is installed.

The engine runs forward kinematics of both legs and two analytic leg IK solves
every control tick; on small 3×3 arrays NumPy's per-call overhead dominates, so
these kernels are plain loops compiled by :func:`omnikick._jit.jit`.

Conventions as in :mod:`omnikick.kinematics.forward` and
:mod:`omnikick.kinematics.leg_ik`.
"""

from __future__ import annotations

import math

import numpy as np

from omnikick._jit import jit, mm

_QUARTER_PI = math.pi / 4.0


@jit
def np_clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of a float: NaN propagates, ties return the bound (NumPy's _NPY_MIN(_NPY_MAX(x, lo), hi))."""
    if not (math.isnan(x) or x > lo):
        x = lo
    if not (math.isnan(x) or x < hi):
        x = hi
    return x


@jit
def chain_fk(angles: np.ndarray, offsets: np.ndarray, k: np.ndarray, k2: np.ndarray,
             pos: np.ndarray, rot: np.ndarray) -> None:
    """Forward kinematics of a serial chain into ``pos`` (n, 3) and ``rot`` (n, 3, 3).

    Joint i: ``R_i = R_{i−1} (I + sin q_i K_i + (1 − cos q_i) K_i²)``,
    ``p_i = p_{i−1} + R_{i−1} offset_i``, with R_{−1} = I and p_{−1} = 0.
    """
    n = angles.shape[0]
    r_prev = np.eye(3)
    p_prev = np.zeros(3)
    local = np.empty((3, 3))
    for i in range(n):
        s = math.sin(angles[i])
        c = 1.0 - math.cos(angles[i])
        for a in range(3):
            for b in range(3):
                local[a, b] = (1.0 if a == b else 0.0) + s * k[i, a, b] + c * k2[i, a, b]
        for a in range(3):
            acc = p_prev[a]
            for b in range(3):
                acc += r_prev[a, b] * offsets[i, b]
            pos[i, a] = acc
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for m in range(3):
                    acc += r_prev[a, m] * local[m, b]
                rot[i, a, b] = acc
        for a in range(3):
            p_prev[a] = pos[i, a]
            for b in range(3):
                r_prev[a, b] = rot[i, a, b]


@jit
def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    out = np.zeros((3, 3))
    out[0, 0] = 1.0
    out[1, 1] = c
    out[1, 2] = -s
    out[2, 1] = s
    out[2, 2] = c
    return out


@jit
def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    out = np.zeros((3, 3))
    out[0, 0] = c
    out[0, 2] = s
    out[1, 1] = 1.0
    out[2, 0] = -s
    out[2, 2] = c
    return out


@jit
def _branch(left: bool, r: np.ndarray, v: np.ndarray, q3: float, sign: float, lengths: tuple[float, float],
            fixed_q0: float, out: np.ndarray) -> None:
    """Angles of one branch (knee ``q3``, ``sign`` of the hip height over the ankle) into ``out`` (6,).

    ``lengths``: thigh and tibia [m].
    """
    l1, l2 = lengths
    q5 = math.atan2(sign * v[1], sign * v[2])
    wz = sign * math.hypot(v[1], v[2])
    q4 = math.atan2(-l1 * math.sin(q3), l1 * math.cos(q3) + l2) - math.atan2(v[0], wz)
    q4 = q4 - 2.0 * math.pi * math.floor((q4 + math.pi) / (2.0 * math.pi))
    m = mm(mm(r, _rx(-q5)), _ry(-q3 - q4))
    n = mm(_rx(-_QUARTER_PI) if left else _rx(_QUARTER_PI), m)  # Rz(∓q0) Rx(q1 ∓ π/4) Ry(q2)
    if math.isnan(fixed_q0):
        b = math.asin(min(1.0, max(-1.0, n[2, 1])))
        c = math.atan2(-n[2, 0], n[2, 2])
        a = math.atan2(-n[0, 1], n[1, 1])
        q0 = -a if left else a
    else:
        q0 = fixed_q0
        a = -q0 if left else q0
        ca, sa = math.cos(a), math.sin(a)
        # rest = Rz(−a) n ≈ Rx(b) Ry(c)
        r00 = ca * n[0, 0] + sa * n[1, 0]
        r02 = ca * n[0, 2] + sa * n[1, 2]
        r11 = -sa * n[0, 1] + ca * n[1, 1]
        r21 = n[2, 1]
        b = math.atan2(r21, r11)
        c = math.atan2(r02, r00)
    out[0] = q0
    out[1] = b + _QUARTER_PI if left else b - _QUARTER_PI
    out[2] = c
    out[3] = q3
    out[4] = q4
    out[5] = q5


@jit
def _violation(angles: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    total = 0.0
    for i in range(angles.shape[0]):
        total += max(lower[i] - angles[i], 0.0) + max(angles[i] - upper[i], 0.0)
    return total


@jit
def leg_ik(left: bool, r: np.ndarray, ankle: np.ndarray, hip: np.ndarray, leg: tuple[float, float, float, float],
           fixed_q0: float, bounds: tuple[np.ndarray, np.ndarray], out: np.ndarray) -> float:
    """Analytic leg IK (see :mod:`omnikick.kinematics.leg_ik`); angles into ``out`` (6,), unclipped.

    ``r`` (3, 3) and ``ankle`` (3,) are the AnkleRoll frame's pose and ``hip`` (3,) the hip in the
    torso frame; ``leg`` = (thigh l1, tibia l2, least and largest reach) [m]; ``bounds`` = the
    joints' (lower, upper) limits (6,) each [rad]. Returns how far the ankle target lay outside
    the reach [m] (inf for a non-finite target). ``fixed_q0`` is NaN for a free HipYawPitch.
    """
    l1, l2, min_reach, max_reach = leg
    lower, upper = bounds
    tx, ty, tz = hip[0] - ankle[0], hip[1] - ankle[1], hip[2] - ankle[2]
    dist = math.sqrt(tx * tx + ty * ty + tz * tz)
    clamped = 0.0
    if not math.isfinite(dist):
        tx, ty, tz, dist, clamped = 0.0, 0.0, max_reach, max_reach, math.inf
    elif dist > max_reach or dist < min_reach:
        target = min(max(dist, min_reach), max_reach)
        clamped = abs(dist - target)
        if dist > 1e-9:
            tx, ty, tz = tx / dist * target, ty / dist * target, tz / dist * target
        else:
            tx, ty, tz = 0.0, 0.0, target
        dist = target
    v = np.empty(3)
    for a in range(3):
        v[a] = r[0, a] * tx + r[1, a] * ty + r[2, a] * tz  # Rᵀ (hip − ankle)
    cos_knee = (dist * dist - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    q3 = math.acos(min(1.0, max(-1.0, cos_knee)))
    # preferred branch: knee bent forward, hip above the ankle in the foot's y-z plane; the
    # others (a hyperextended knee within its limit, a folded ankle) only if it breaks a limit
    _branch(left, r, v, q3, 1.0, (l1, l2), fixed_q0, out)
    best = _violation(out, lower, upper)
    if best > 0.0:
        other = np.empty(6)
        for knee, fold in ((-q3, 1.0), (q3, -1.0), (-q3, -1.0)):
            _branch(left, r, v, knee, fold, (l1, l2), fixed_q0, other)
            vio = _violation(other, lower, upper)
            if vio < best:
                best = vio
                out[:] = other
    return clamped


@jit
def leg_ik_many(left: bool, r: np.ndarray, ankles: np.ndarray, hip: np.ndarray, leg: tuple[float, float, float, float],
                bounds: tuple[np.ndarray, np.ndarray], out: np.ndarray) -> None:
    """:func:`leg_ik` for ``ankles`` (n, 3) at one orientation ``r``, HipYawPitch free; angles into ``out`` (n, 6)."""
    for k in range(ankles.shape[0]):
        leg_ik(left, r, ankles[k], hip, leg, math.nan, bounds, out[k])


@jit
def links_moment(pos: np.ndarray, rot: np.ndarray, mass: np.ndarray, com_local: np.ndarray) -> np.ndarray:
    """Σ m_i (p_i + R_i c_i) over a chain's links (3,) [kg m]; shapes (n, 3), (n, 3, 3), (n,), (n, 3)."""
    out = np.zeros(3)
    for i in range(pos.shape[0]):
        for a in range(3):
            acc = pos[i, a]
            for b in range(3):
                acc += rot[i, a, b] * com_local[i, b]
            out[a] += mass[i] * acc
    return out
