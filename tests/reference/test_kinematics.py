"""Kinematics against independent references: MuJoCo's own kinematics, and IK ∘ FK round trips."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from omnikick.kinematics import Kinematics, LegIK, leg_angles
from omnikick.kinematics.com_ik import TwoLinkModel, two_link_angles, two_link_tip
from omnikick.kinematics.transforms import rotation_angle_rad
from omnikick.robot import JOINT_NAMES, nao_h25
from omnikick.sim.mjcf import build_model

ROBOT = nao_h25()
KIN = Kinematics(ROBOT)
IK = LegIK(KIN)


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = build_model(ROBOT, ball_xy=None)
    return model, mujoco.MjData(model)


def _set_q(model: mujoco.MjModel, data: mujoco.MjData, q: np.ndarray) -> None:
    data.qpos[:] = model.qpos0
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[:3] = 0.0
    for name, value in zip(JOINT_NAMES, q, strict=True):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)


def _random_q(rng: np.random.Generator) -> np.ndarray:
    q = rng.uniform(ROBOT.lower_limits_rad, ROBOT.upper_limits_rad)
    q[JOINT_NAMES.index("RHipYawPitch")] = q[JOINT_NAMES.index("LHipYawPitch")]
    return q


def test_total_mass_matches_mujoco(mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    model, _ = mj
    robot_mass = sum(model.body_mass[model.body(name).id] for name in ("Torso", *JOINT_NAMES))
    assert abs(KIN.total_mass_kg - robot_mass) < 1e-3
    assert abs(KIN.total_mass_kg - 5.36) < 5e-3  # NAO V6 (reference table sum 5.35975 kg)


def test_zero_pose_com_matches_mujoco(mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    model, data = mj
    _set_q(model, data, np.zeros(len(JOINT_NAMES)))
    torso = model.body("Torso").id
    com_mj = data.subtree_com[torso] - data.xpos[torso]
    assert np.linalg.norm(KIN.com_in_torso(np.zeros(len(JOINT_NAMES))) - com_mj) < 5e-4
    # and the derived figure of the reference table: V6 (0.02122, 0.00018, −0.03281) m
    assert np.allclose(KIN.com_in_torso(np.zeros(len(JOINT_NAMES))), (0.02122, 0.00018, -0.03281), atol=2e-5)


def test_forward_kinematics_matches_mujoco_on_random_poses(mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    model, data = mj
    rng = np.random.default_rng(7)
    torso = model.body("Torso").id
    worst_p, worst_r = 0.0, 0.0
    for _ in range(200):
        q = _random_q(rng)
        _set_q(model, data, q)
        poses = KIN.link_poses(q)
        for i, name in enumerate(JOINT_NAMES):
            b = model.body(name).id
            p_mj = data.xpos[b] - data.xpos[torso]
            r_mj = data.xmat[b].reshape(3, 3)
            worst_p = max(worst_p, float(np.linalg.norm(poses.positions[i + 1] - p_mj)))
            worst_r = max(worst_r, rotation_angle_rad(poses.rotations[i + 1].T @ r_mj))
        com_mj = data.subtree_com[torso] - data.xpos[torso]
        assert np.linalg.norm(KIN.com_in_torso(q) - com_mj) < 5e-4
    assert worst_p < 1e-4
    assert math.degrees(worst_r) < 0.05


def test_leg_com_shortcut_equals_full_com() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = _random_q(rng)
        legs = {side: KIN.leg_link_poses(side, leg_angles(q, side)) for side in ("left", "right")}
        assert np.allclose(KIN.com_in_torso_with_legs(q, legs), KIN.com_in_torso(q), atol=1e-12)


@pytest.mark.parametrize("side", ["left", "right"])
def test_ik_round_trip_on_random_reachable_poses(side: str) -> None:
    rng = np.random.default_rng(11)
    idx = KIN.leg_indices(side)  # type: ignore[arg-type]
    lo, hi = ROBOT.lower_limits_rad[idx], ROBOT.upper_limits_rad[idx]
    for _ in range(200):
        q = rng.uniform(lo, hi)
        r, p = KIN.sole_in_torso(side, q)  # type: ignore[arg-type]
        res = IK.solve_sole(side, r, p)  # type: ignore[arg-type]
        assert res.reachable
        r2, p2 = KIN.sole_in_torso(side, res.angles_rad)  # type: ignore[arg-type]
        assert np.linalg.norm(p2 - p) < 1e-4
        assert math.degrees(rotation_angle_rad(r2.T @ r)) < 0.1


def test_ik_with_fixed_hip_yaw_pitch_recovers_pose_that_has_it() -> None:
    rng = np.random.default_rng(5)
    idx = KIN.leg_indices("right")
    lo, hi = ROBOT.lower_limits_rad[idx], ROBOT.upper_limits_rad[idx]
    for _ in range(100):
        q = rng.uniform(lo, hi)
        r, p = KIN.sole_in_torso("right", q)
        res = IK.solve_sole("right", r, p, hip_yaw_pitch_rad=float(q[0]))
        assert res.reachable
        assert res.angles_rad[0] == q[0]
        r2, p2 = KIN.sole_in_torso("right", res.angles_rad)  # the same pose (the knee may take its mirror branch)
        assert np.linalg.norm(p2 - p) < 1e-6
        assert rotation_angle_rad(r2.T @ r) < 1e-6


def test_unreachable_target_is_clamped_and_flagged() -> None:
    r, p = KIN.sole_in_torso("left", np.zeros(6))
    far = p + np.array([0.0, 0.0, -0.05])  # 5 cm below a straight leg
    res = IK.solve_sole("left", r, far)
    assert not res.reachable
    assert res.clamped_m == pytest.approx(0.05, abs=1e-6)
    assert np.all(np.isfinite(res.angles_rad))
    r2, p2 = KIN.sole_in_torso("left", res.angles_rad)
    assert np.linalg.norm(p2 - p) < 1e-6  # the nearest reachable pose: the straight leg
    for bad in (np.array([np.nan, 0.0, -0.3]), np.array([np.inf, 0.0, 0.0])):
        res = IK.solve_sole("left", r, bad)
        assert not res.reachable and np.all(np.isfinite(res.angles_rad))


def test_joint_limit_violation_is_clamped_and_named() -> None:
    q = np.array([0.0, 0.0, -0.4, 0.8, -0.4, 0.0])
    r, p = KIN.sole_in_torso("left", q)
    from omnikick.kinematics.transforms import rot_x

    res = IK.solve_sole("left", r @ rot_x(1.2), p)  # foot rolled 69°: beyond AnkleRoll
    assert not res.reachable
    assert "LAnkleRoll" in res.limited_joints
    assert np.all(res.angles_rad >= ROBOT.lower_limits_rad[KIN.leg_indices("left")])
    assert np.all(res.angles_rad <= ROBOT.upper_limits_rad[KIN.leg_indices("left")])


def test_two_link_angles_reach_the_target() -> None:
    rng = np.random.default_rng(2)
    for _ in range(100):
        l1, l2 = rng.uniform(0.1, 0.25), rng.uniform(0.02, 0.1)
        theta = rng.uniform(0.3, 2.8)
        r = rng.uniform(abs(l1 - l2) + 1e-3, l1 + l2 - 1e-3)
        y, z = r * math.cos(theta), r * math.sin(theta)
        for right in (True, False):
            t1, t2 = two_link_angles(y, z, l1, l2, right)
            ty, tz = two_link_tip(t1, t2, l1, l2, right)
            assert math.hypot(ty - y, tz - z) < 1e-9


def test_two_link_model_recovers_its_own_stand_pose() -> None:
    from omnikick.robot.posture import bent_knee_stand

    q = bent_knee_stand()
    _, ankle = KIN.ankle_in_torso("left", leg_angles(q, "left"))
    hip = KIN.hip_in_torso("left")
    com = KIN.com_in_torso(q)
    model = TwoLinkModel.from_pose(ankle, hip, com)
    hip_xy = model.hip_for_com(com - ankle)
    assert np.allclose(hip_xy, (hip - ankle)[:2], atol=1e-9)


def test_rpy_is_the_product_of_the_three_rotations() -> None:
    from omnikick.kinematics.transforms import rot_x, rot_y, rot_z, rpy

    rng = np.random.default_rng(4)
    for roll, pitch, yaw in rng.uniform(-math.pi, math.pi, (50, 3)):
        np.testing.assert_allclose(rpy(roll, pitch, yaw), rot_z(yaw) @ rot_y(pitch) @ rot_x(roll), atol=1e-12)
