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
from omnikick.kinematics.kernels import leg_ik, leg_ik_many
from omnikick.robot.nao import Side


def _beyond(angles: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Where ``angles`` lie beyond their limits by more than rounding (1e-12 rad): the joints to clamp."""
    return (angles < lower - 1e-12) | (angles > upper + 1e-12)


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

    def stacked_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper joint limits of both legs (2, 6) [rad], rows left, right (leg order)."""
        return (np.ascontiguousarray([self._limits[s][0] for s in ("left", "right")]),
                np.ascontiguousarray([self._limits[s][1] for s in ("left", "right")]))

    def solve_sole(self, side: Side, sole_rotation: np.ndarray, sole_position: np.ndarray,
                   hip_yaw_pitch_rad: float | None = None) -> LegIKResult:
        """IK for a sole pose (sole frame = ankle orientation, on the sole plane) in the torso frame."""
        ankle = sole_position + sole_rotation[:, 2] * self.kin.foot_height_m
        return self.solve(side, sole_rotation, ankle, hip_yaw_pitch_rad)

    def solve_soles(self, side: Side, sole_rotation: np.ndarray, sole_positions: np.ndarray) -> np.ndarray:
        """The angles (n, 6) [rad] of :meth:`solve_sole` for sole positions (n, 3) at one orientation, in one call.

        Clamped as :meth:`solve_sole` clamps them; its flags (reachable, limited joints) are not kept.
        """
        lower, upper, _ = self._limits[side]
        r = np.ascontiguousarray(sole_rotation, dtype=float)
        ankles = np.ascontiguousarray(sole_positions + r[:, 2] * self.kin.foot_height_m, dtype=float)
        angles = np.empty((len(ankles), 6))
        leg_ik_many(side == "left", r, ankles, self.kin.hip_in_torso(side),
                    (self.l1, self.l2, self.min_reach_m, self.max_reach_m), (lower, upper), angles)
        outside = np.any(_beyond(angles, lower, upper), axis=1)
        angles[outside] = np.clip(angles[outside], lower, upper)
        return angles

    def solve(self, side: Side, foot_rotation: np.ndarray, ankle_position: np.ndarray,
              hip_yaw_pitch_rad: float | None = None) -> LegIKResult:
        """IK for the AnkleRoll frame pose (R (3,3), p (3,)) in the torso frame."""
        lower, upper, names = self._limits[side]
        angles = np.empty(6)
        fixed = math.nan if hip_yaw_pitch_rad is None else float(hip_yaw_pitch_rad)
        clamped = leg_ik(side == "left", np.ascontiguousarray(foot_rotation, dtype=float),
                         np.ascontiguousarray(ankle_position, dtype=float), self.kin.hip_in_torso(side),
                         (self.l1, self.l2, self.min_reach_m, self.max_reach_m), fixed, (lower, upper), angles)
        beyond = _beyond(angles, lower, upper)
        if np.any(beyond):
            limited = tuple(name for name, out in zip(names, beyond, strict=True) if out)
            angles = np.clip(angles, lower, upper)
        else:
            limited = ()
        return LegIKResult(angles, clamped == 0.0 and not limited, clamped, limited)

