"""Analytic inverse kinematics of one NAO leg (foot pose in the torso frame → 6 angles).

The chain from the torso is
``R_foot = H(q0) · Rx(q1) · Ry(q2) · Ry(q3) · Ry(q4) · Rx(q5)`` with the hip at
``h`` (HipOffsetY, HipOffsetZ), thigh ``l1`` and tibia ``l2`` along −z at q = 0.
``H(q0)`` is the rotation about the 45°-tilted HipYawPitch axis,
``a_left = (0, 1, −1)/√2 = Rx(π/4)·(−z)`` and ``a_right = (0, 1, 1)/√2 = Rx(−π/4)·z``, so

    H_left(q0)  = Rx(π/4) · Rz(−q0) · Rx(−π/4),
    H_right(q0) = Rx(−π/4) · Rz(q0) · Rx(π/4).

Steps: (1) the hip seen from the ankle, ``v = R_footᵀ (h − p_ankle)``, gives the
knee from |v| (law of cosines), the ankle roll ``q5 = atan2(v_y, v_z)`` and the
ankle pitch; (2) the remaining hip rotation ``M = R_foot · Rx(−q5) · Ry(−q3 − q4)``
is, after removing the fixed 45° tilt, a Z-X-Y Euler product ``Rz(∓q0) · Rx(q1 ± π/4) · Ry(q2)``.

Both legs share HipYawPitch (one motor). ``solve_leg(..., hip_yaw_pitch_rad=θ)``
solves a leg with q0 fixed at θ (the support leg while the kick leg sets it); the
orientation left over is then matched as closely as the 5 free joints allow.

A target out of reach is clamped (leg length to the reachable shell, angles to
the joint limits) and reported in the result; the angles are never NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnikick.kinematics.forward import Kinematics
from omnikick.kinematics.transforms import rot_x as _rx
from omnikick.kinematics.transforms import rot_y as _ry
from omnikick.kinematics.transforms import rot_z as _rz
from omnikick.robot.nao import Side

_QUARTER_PI = math.pi / 4.0


@dataclass(frozen=True)
class LegIKResult:
    """Angles (6,) [rad] in leg order HipYawPitch … AnkleRoll, and whether the target was met.

    ``clamped_m`` is how far the ankle target lay outside the leg's reach [m] (0 if
    inside); ``limited_joints`` lists joints clamped to their limits.
    """

    angles_rad: np.ndarray
    reachable: bool
    clamped_m: float
    limited_joints: tuple[str, ...]


class LegIK:
    """Analytic leg IK for one robot table."""

    def __init__(self, kinematics: Kinematics) -> None:
        self.kin = kinematics
        robot = kinematics.robot
        self.l1 = kinematics.thigh_m
        self.l2 = kinematics.tibia_m
        self._limits: dict[str, tuple[np.ndarray, np.ndarray, tuple[str, ...]]] = {}
        for side in ("left", "right"):
            idx = kinematics.leg_indices(side)  # type: ignore[arg-type]
            joints = [robot.joints[i] for i in idx]
            self._limits[side] = (np.array([j.lower_rad for j in joints]),
                                  np.array([j.upper_rad for j in joints]),
                                  tuple(j.name for j in joints))
        # shortest hip–ankle distance the knee limit allows, longest with a straight knee
        knee_max = max(robot.joint("LKneePitch").upper_rad, robot.joint("RKneePitch").upper_rad)
        self.min_reach_m = math.sqrt(self.l1**2 + self.l2**2 + 2 * self.l1 * self.l2 * math.cos(knee_max))
        self.max_reach_m = self.l1 + self.l2

    def solve_sole(self, side: Side, sole_rotation: np.ndarray, sole_position: np.ndarray,
                   hip_yaw_pitch_rad: float | None = None) -> LegIKResult:
        """IK for a sole pose (sole frame = ankle orientation, on the sole plane) in the torso frame."""
        ankle = sole_position + sole_rotation[:, 2] * self.kin.foot_height_m
        return self.solve(side, sole_rotation, ankle, hip_yaw_pitch_rad)

    def solve(self, side: Side, foot_rotation: np.ndarray, ankle_position: np.ndarray,
              hip_yaw_pitch_rad: float | None = None) -> LegIKResult:
        """IK for the AnkleRoll frame pose (R (3,3), p (3,)) in the torso frame."""
        hip = self.kin.hip_in_torso(side)
        to_hip = hip - ankle_position
        dist = float(np.linalg.norm(to_hip))
        clamped = 0.0
        if dist > self.max_reach_m or dist < self.min_reach_m or not math.isfinite(dist):
            target = min(max(dist, self.min_reach_m), self.max_reach_m) if math.isfinite(dist) else self.max_reach_m
            clamped = abs(dist - target) if math.isfinite(dist) else math.inf
            direction = to_hip / dist if dist > 1e-9 and math.isfinite(dist) else np.array([0.0, 0.0, 1.0])
            to_hip = direction * target
            dist = target
        r = foot_rotation
        v = r.T @ to_hip
        l1, l2 = self.l1, self.l2
        cos_knee = (dist * dist - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
        q3 = math.acos(min(1.0, max(-1.0, cos_knee)))
        lower, upper, names = self._limits[side]
        # preferred branch: knee bent forward, hip above the ankle in the foot's y-z plane; the
        # others (a hyperextended knee within its limit, a folded ankle) only if it breaks a limit
        angles = self._branch(side, r, v, q3, 1.0, hip_yaw_pitch_rad)
        if _violation(angles, lower, upper) > 0.0:
            for knee, fold in ((-q3, 1.0), (q3, -1.0), (-q3, -1.0)):
                other = self._branch(side, r, v, knee, fold, hip_yaw_pitch_rad)
                if _violation(other, lower, upper) < _violation(angles, lower, upper):
                    angles = other
        limited = tuple(name for name, x, lo, hi in zip(names, angles, lower, upper, strict=True)
                        if x < lo - 1e-12 or x > hi + 1e-12)
        angles = np.clip(angles, lower, upper)
        return LegIKResult(angles, clamped == 0.0 and not limited, clamped, limited)

    def _branch(self, side: Side, r: np.ndarray, v: np.ndarray, q3: float, sign: float,
                hip_yaw_pitch_rad: float | None) -> np.ndarray:
        """Angles for one ankle-roll branch (``sign`` of w_z, the hip height over the ankle)."""
        l1, l2 = self.l1, self.l2
        q5 = math.atan2(sign * v[1], sign * v[2])
        wz = sign * math.hypot(v[1], v[2])
        q4 = math.atan2(-l1 * math.sin(q3), l1 * math.cos(q3) + l2) - math.atan2(v[0], wz)
        q4 = math.remainder(q4, 2.0 * math.pi)
        m = r @ _rx(-q5) @ _ry(-q3 - q4)
        n = _rx(-_QUARTER_PI) @ m if side == "left" else _rx(_QUARTER_PI) @ m  # Rz(∓q0) Rx(q1 ∓ π/4) Ry(q2)
        if hip_yaw_pitch_rad is None:
            b = math.asin(min(1.0, max(-1.0, n[2, 1])))
            c = math.atan2(-n[2, 0], n[2, 2])
            a = math.atan2(-n[0, 1], n[1, 1])
            q0 = -a if side == "left" else a
        else:
            q0 = hip_yaw_pitch_rad
            a = -q0 if side == "left" else q0
            rest = _rz(-a) @ n  # ≈ Rx(b) Ry(c)
            b = math.atan2(rest[2, 1], rest[1, 1])
            c = math.atan2(rest[0, 2], rest[0, 0])
        q1 = b + _QUARTER_PI if side == "left" else b - _QUARTER_PI
        return np.array([q0, q1, c, q3, q4, q5])



def _violation(angles: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Total amount by which ``angles`` exceed their limits [rad]."""
    return float(np.sum(np.maximum(lower - angles, 0.0) + np.maximum(angles - upper, 0.0)))
