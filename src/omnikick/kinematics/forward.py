"""Forward kinematics and whole-body CoM from the robot table (no simulator).

Every pose here is in the torso frame (origin 85 mm above the hip line, x
forward, y left, z up) unless its name says otherwise. A link frame has its
origin at the link's joint and, at q = 0, the torso's orientation; so

    R_j = R_parent · Rot(axis_j, q_j),   p_j = p_parent + R_parent · offset_j.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from omnikick.kinematics.kernels import chain_fk, links_moment
from omnikick.kinematics.transforms import skew
from omnikick.robot.nao import JOINT_INDEX, LEG_JOINTS, RobotModel, Side


@dataclass(frozen=True)
class LinkPoses:
    """Pose of every link in the torso frame.

    ``positions`` (27, 3) [m] and ``rotations`` (27, 3, 3); index 0 is the torso,
    index i + 1 the link of joint i (JOINT_NAMES order).
    """

    positions: np.ndarray
    rotations: np.ndarray


class Kinematics:
    """Forward kinematics and CoM of one :class:`RobotModel`, with the table's constants precomputed."""

    def __init__(self, robot: RobotModel) -> None:
        self.robot = robot
        n = len(robot.joints)
        index = robot.joint_index
        self._parent = np.array([index[j.parent] + 1 if j.parent else 0 for j in robot.joints])
        self._offset = np.array([j.offset_m for j in robot.joints])
        axes = np.array([j.axis for j in robot.joints], dtype=float)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        self._k = np.array([skew(a) for a in axes])  # (n, 3, 3): R(q) = I + sin q K + (1 − cos q) K²
        self._k2 = self._k @ self._k
        self.mass = np.array([link.mass_kg for link in robot.links])
        self.total_mass_kg = float(self.mass.sum())
        self.com_local = np.array([link.com_m for link in robot.links])
        self._leg_idx = {side: np.array([index[name] for name in LEG_JOINTS[side]]) for side in ("left", "right")}
        self._leg_mass = {side: np.ascontiguousarray(self.mass[idx + 1]) for side, idx in self._leg_idx.items()}
        self._leg_com = {side: np.ascontiguousarray(self.com_local[idx + 1]) for side, idx in self._leg_idx.items()}
        self._leg_offsets = {side: np.ascontiguousarray(self._offset[idx]) for side, idx in self._leg_idx.items()}
        self._leg_k = {side: np.ascontiguousarray(self._k[idx]) for side, idx in self._leg_idx.items()}
        self._leg_k2 = {side: np.ascontiguousarray(self._k2[idx]) for side, idx in self._leg_idx.items()}
        leg_joints = set(self._leg_idx["left"]) | set(self._leg_idx["right"])
        self._upper_joints = np.array([i for i in range(n) if i not in leg_joints])
        self._upper_links = np.concatenate([[0], self._upper_joints + 1])
        self._upper_cache: dict[bytes, np.ndarray] = {}
        self._hip_offset = {side: self._offset[self._leg_idx[side][0]] for side in ("left", "right")}
        self.thigh_m = robot.thigh_length_m
        self.tibia_m = robot.tibia_length_m
        self.foot_height_m = robot.sole.foot_height_m

    def link_poses(self, q: np.ndarray) -> LinkPoses:
        """All 27 link frames in the torso frame for joint angles ``q`` (26,) [rad]."""
        n = len(self._parent)
        pos = np.zeros((n + 1, 3))
        rot = np.zeros((n + 1, 3, 3))
        rot[0] = np.eye(3)
        s = np.sin(q)
        c = 1.0 - np.cos(q)
        local = np.eye(3) + s[:, None, None] * self._k + c[:, None, None] * self._k2
        for i in range(n):  # parents precede children in the table
            p = self._parent[i]
            pos[i + 1] = pos[p] + rot[p] @ self._offset[i]
            rot[i + 1] = rot[p] @ local[i]
        return LinkPoses(pos, rot)

    def com_in_torso(self, q: np.ndarray, poses: LinkPoses | None = None) -> np.ndarray:
        """Whole-body CoM in the torso frame (3,) [m]: Σ m_i (p_i + R_i c_i) / Σ m_i."""
        poses = poses or self.link_poses(q)
        world = poses.positions + np.einsum("nij,nj->ni", poses.rotations, self.com_local)
        return np.asarray(self.mass @ world / self.total_mass_kg)

    def upper_body_moment(self, q: np.ndarray) -> np.ndarray:
        """Σ m_i · com_i over the torso, head and arms (3,) [kg m], torso frame; cached per posture."""
        key = q[self._upper_joints].tobytes()
        cached = self._upper_cache.get(key)
        if cached is None:
            poses = self.link_poses(q)
            world = poses.positions + np.einsum("nij,nj->ni", poses.rotations, self.com_local)
            cached = self.mass[self._upper_links] @ world[self._upper_links]
            if len(self._upper_cache) > 64:
                self._upper_cache.clear()
            self._upper_cache[key] = cached
        return cached

    def com_in_torso_with_legs(self, q: np.ndarray, legs: dict[str, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """Whole-body CoM in the torso frame (3,) [m] from the legs' link poses (see ``leg_link_poses``).

        The torso, head and arms come from ``q`` through :meth:`upper_body_moment`.
        """
        moment = self.upper_body_moment(q).copy()
        for side, (pos, rot) in legs.items():
            moment += links_moment(pos, rot, self._leg_mass[side], self._leg_com[side])
        return moment / self.total_mass_kg

    def leg_link_poses(self, side: Side, q_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The 6 link frames of one leg in the torso frame: positions (6, 3), rotations (6, 3, 3)."""
        pos = np.empty((6, 3))
        rot = np.empty((6, 3, 3))
        chain_fk(np.asarray(q_leg, dtype=float), self._leg_offsets[side], self._leg_k[side], self._leg_k2[side],
                 pos, rot)
        return pos, rot

    def legs_link_poses(self, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Both legs' link frames from a (26,) joint vector, side → (positions (6, 3), rotations (6, 3, 3))."""
        q = np.asarray(q, dtype=float)
        return {side: self.leg_link_poses(side, q[self._leg_idx[side]]) for side in ("left", "right")}  # type: ignore[arg-type]

    def ankle_in_torso(self, side: Side, q_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """AnkleRoll frame (R (3,3), p (3,)) in the torso frame for the leg's 6 angles."""
        pos, rot = self.leg_link_poses(side, q_leg)
        return rot[5], pos[5]

    def sole_in_torso(self, side: Side, q_leg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sole frame (below the ankle, on the sole plane; ankle orientation) in the torso frame."""
        r, p = self.ankle_in_torso(side, q_leg)
        return r, p - r[:, 2] * self.foot_height_m

    def stacked_leg_tables(self) -> tuple[np.ndarray, ...]:
        """The legs' constants stacked per side (0 left, 1 right) for :mod:`omnikick.kinematics.tick`.

        Returns joint indices (2, 6), offsets (2, 6, 3), K and K² (2, 6, 3, 3), link masses (2, 6),
        link CoMs (2, 6, 3) and hip centres (2, 3), all C-contiguous copies.
        """
        sides = ("left", "right")
        return (np.ascontiguousarray([self._leg_idx[s] for s in sides], dtype=np.int64),
                np.ascontiguousarray([self._leg_offsets[s] for s in sides]),
                np.ascontiguousarray([self._leg_k[s] for s in sides]),
                np.ascontiguousarray([self._leg_k2[s] for s in sides]),
                np.ascontiguousarray([self._leg_mass[s] for s in sides]),
                np.ascontiguousarray([self._leg_com[s] for s in sides]),
                np.ascontiguousarray([self._hip_offset[s] for s in sides]))

    def leg_indices(self, side: Side) -> np.ndarray:
        """Indices of the leg's 6 joints in JOINT_NAMES order."""
        return self._leg_idx[side]

    def hip_in_torso(self, side: Side) -> np.ndarray:
        """Hip joint centre (HipYawPitch, HipRoll and HipPitch axes meet there) (3,) [m]."""
        return self._hip_offset[side]


def leg_angles(q: np.ndarray, side: Side) -> np.ndarray:
    """The 6 angles of one leg out of a (26,) joint vector."""
    return np.array([q[JOINT_INDEX[name]] for name in LEG_JOINTS[side]])
