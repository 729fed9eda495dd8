"""The simulated sensors report what the real NAO's would, consistent with ground truth."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.sim.simulation import Simulation, bilinear_fsr_weights


@pytest.fixture(scope="module")
def standing():
    sim = Simulation(ball_xy=None)
    for _ in range(100):  # 1 s of standing still
        sim.step()
    return sim


def fsr_positions_in_ground(sim, truth):
    """FSR positions (8, 3) [m] from the table through the ground-truth sole poses."""
    out = []
    below_ankle = np.array([0.0, 0.0, -sim.robot.sole.foot_height_m])  # the sole frame's origin
    for side in ("left", "right"):
        for p in sim.robot.fsr_in_ankle_m[side]:
            out.append(truth.sole_pos_m[side] + truth.sole_rot[side] @ (p - below_ankle))
    return np.array(out)


def test_fsr_forces_add_up_to_the_weight(standing):
    s = standing.read_sensors()
    weight = standing.robot.total_mass_kg * standing.robot.gravity_mps2
    total = s.fsr_left_n.sum() + s.fsr_right_n.sum()
    assert total == pytest.approx(weight, rel=0.02)
    assert np.all(s.fsr_left_n > 0) and np.all(s.fsr_right_n > 0)
    assert np.all(np.r_[s.fsr_left_n, s.fsr_right_n] <= standing.robot.fsr_max_n)


def test_fsr_centre_of_pressure_lies_between_the_feet_and_matches_the_contacts(standing):
    s, truth = standing.read_sensors(), standing.truth()
    forces = np.r_[s.fsr_left_n, s.fsr_right_n]
    cop = forces @ fsr_positions_in_ground(standing, truth) / forces.sum()
    left, right = truth.sole_pos_m["left"], truth.sole_pos_m["right"]
    assert right[1] < cop[1] < left[1]
    length = standing.robot.sole
    assert -length.back_m < cop[0] < length.front_m
    assert truth.cop_m is not None
    assert np.linalg.norm(cop[:2] - truth.cop_m[:2]) < 0.003
    # Standing still, the contact CoP is under the CoM.
    assert np.linalg.norm(truth.cop_m[:2] - truth.com_m[:2]) < 0.003


def test_centre_of_pressure_against_mujocos_contact_forces(standing):
    """The compiled sum of :meth:`Simulation.centre_of_pressure` against mujoco.mj_contactForce, contact by contact."""
    import mujoco

    m, d = standing.model, standing.data
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    fz, moment = 0.0, np.zeros(2)
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if floor not in (c.geom1, c.geom2):
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        world = c.frame.reshape(3, 3).T @ f6[:3] * (1.0 if c.geom1 == floor else -1.0)  # the floor's push
        fz += world[2]
        moment += world[2] * c.pos[:2]
    cop = standing.centre_of_pressure()
    assert cop is not None and fz > 40.0
    np.testing.assert_allclose(cop[:2], moment / fz, atol=1e-9)
    np.testing.assert_allclose(standing.truth().cop_m, cop)


def test_fsr_shift_follows_the_centre_of_pressure(standing):
    """Leaning forward (ankle pitch < 0 tilts the shins forward) loads the front sensors more."""
    from omnikick.interface import JointCommand
    from omnikick.robot.nao import JOINT_INDEX
    from omnikick.robot.posture import bent_knee_stand

    sim = Simulation(ball_xy=None)
    q = bent_knee_stand()
    for name in ("LAnklePitch", "RAnklePitch"):
        q[JOINT_INDEX[name]] -= 0.05
    sim.apply(JointCommand(q, np.ones(len(q)), "lean"))
    for _ in range(100):
        sim.step()
    s = sim.read_sensors()
    front = s.fsr_left_n[:2].sum() + s.fsr_right_n[:2].sum()
    rear = s.fsr_left_n[2:].sum() + s.fsr_right_n[2:].sum()
    still = standing.read_sensors()
    front_still = still.fsr_left_n[:2].sum() + still.fsr_right_n[:2].sum()
    assert not sim.fell()
    assert front > rear
    assert front / (front + rear) > front_still / (still.fsr_left_n.sum() + still.fsr_right_n.sum()) + 0.08


def test_imu_at_rest_reads_gravity_and_no_rotation(standing):
    s = standing.read_sensors()
    g = standing.robot.gravity_mps2
    assert s.accel_mps2[2] == pytest.approx(g, rel=0.01)
    assert np.linalg.norm(s.gyro_radps) < 0.01
    assert np.all(np.abs(s.torso_roll_pitch_rad) < 0.02)
    tilt = np.arcsin(np.clip(-s.accel_mps2[0] / g, -1, 1))  # accelerometer tilt = pitch
    assert tilt == pytest.approx(s.torso_roll_pitch_rad[1], abs=2e-3)


def test_bilinear_weights_reproduce_the_point_inside_and_clip_outside():
    rng = np.random.default_rng(0)
    quad = np.array([[0.07025, 0.0299], [0.07025, -0.0231], [-0.03025, 0.0299], [-0.02965, -0.0191]])
    for _ in range(200):
        u, v = rng.uniform(0, 1, 2)
        point = (1 - u) * (1 - v) * quad[3] + (1 - u) * v * quad[2] + u * (1 - v) * quad[1] + u * v * quad[0]
        w = bilinear_fsr_weights(quad, point)
        assert w.sum() == pytest.approx(1.0)
        assert np.all(w >= 0)
        np.testing.assert_allclose(w @ quad, point, atol=1e-9)
    w = bilinear_fsr_weights(quad, np.array([0.5, 0.0]))  # far in front: all on the front sensors
    assert w[2] == pytest.approx(0.0) and w[3] == pytest.approx(0.0)
