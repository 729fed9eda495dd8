"""The generated MuJoCo model matches the robot table; the adapter stands and is deterministic."""

from __future__ import annotations

import time

import mujoco
import numpy as np
import pytest

from omnikick.interface import JointCommand
from omnikick.robot.nao import JOINT_INDEX, JOINT_NAMES, nao_h25
from omnikick.robot.posture import bent_knee_stand
from omnikick.sim.mjcf import build_model
from omnikick.sim.simulation import Simulation, run_stand


@pytest.fixture(scope="module")
def robot():
    return nao_h25()


def test_total_mass_matches_table(robot):
    model = build_model(robot, ball_xy=None)
    assert abs(float(model.body_mass.sum()) - robot.total_mass_kg) < 1e-3


def test_link_masses_and_coms_come_from_the_table(robot):
    model = build_model(robot, ball_xy=None)
    for link in robot.links:
        body = model.body(link.name)
        assert body.mass[0] == pytest.approx(link.mass_kg, rel=1e-9)
        np.testing.assert_allclose(body.ipos, link.com_m, atol=1e-12)


def test_hinges_and_actuators_are_named_after_the_joints(robot):
    model = build_model(robot, ball_xy=None)
    hinges = [model.joint(i).name for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert tuple(hinges) == JOINT_NAMES
    actuators = [model.actuator(i).name for i in range(model.nu)]
    assert model.nu == 25
    assert actuators == [n for n in JOINT_NAMES if n != "RHipYawPitch"]
    for name in hinges:  # body "LHipPitch" is moved by joint "LHipPitch"
        assert model.body(model.jnt_bodyid[model.joint(name).id]).name == name
    np.testing.assert_allclose(model.jnt_range[[model.joint(n).id for n in JOINT_NAMES]],
                               np.c_[robot.lower_limits_rad, robot.upper_limits_rad])


def test_robot_geoms_collide_only_through_the_explicit_pairs(robot):
    model = build_model(robot, ball_xy=(0.15, 0.05))
    robot_geoms = [g for g in range(model.ngeom) if model.body_rootid[model.geom_bodyid[g]] == model.body("Torso").id]
    for a in robot_geoms:
        for b in robot_geoms:
            automatic = (model.geom_contype[a] & model.geom_conaffinity[b]) or (
                model.geom_contype[b] & model.geom_conaffinity[a])
            assert not automatic
        floor = model.geom("floor").id
        assert (model.geom_contype[a] & model.geom_conaffinity[floor]) or (
            model.geom_contype[floor] & model.geom_conaffinity[a])
        ball = model.geom("ball").id  # the ball meets the robot only through the bouncy pairs
        assert not ((model.geom_contype[a] & model.geom_conaffinity[ball]) or (
            model.geom_contype[ball] & model.geom_conaffinity[a]))
    pairs = {frozenset((model.geom(int(model.pair_geom1[i])).name, model.geom(int(model.pair_geom2[i])).name))
             for i in range(model.npair)}
    assert frozenset(("LSoleBox", "RSoleBox")) in pairs
    assert frozenset(("RFootBox", "LShin")) in pairs
    assert frozenset(("LFootBox", "RShin")) in pairs
    for hitter in ("LSoleBox", "LFootBox", "RSoleBox", "RFootBox", "LShin", "RShin"):
        assert frozenset(("ball", hitter)) in pairs


def test_reset_puts_both_soles_flat_on_the_floor_around_the_origin():
    sim = Simulation(ball_xy=None)
    truth = sim.truth()
    for side in ("left", "right"):
        assert abs(truth.sole_pos_m[side][2]) < 1e-9
        assert truth.sole_rot[side][2, 2] == pytest.approx(1.0, abs=1e-9)
    midway = 0.5 * (truth.sole_pos_m["left"] + truth.sole_pos_m["right"])
    np.testing.assert_allclose(midway[:2], 0.0, atol=1e-9)
    assert truth.sole_pos_m["left"][1] > 0.0 > truth.sole_pos_m["right"][1]


def test_right_hip_yaw_pitch_follows_the_left_motor():
    sim = Simulation(ball_xy=None)
    q = bent_knee_stand()
    q[JOINT_INDEX["LHipYawPitch"]] = -0.3
    q[JOINT_INDEX["RHipYawPitch"]] = 0.2  # ignored: one motor
    sim.apply(JointCommand(q, np.ones(len(JOINT_NAMES)), "test"))
    for _ in range(100):
        sim.step()
    angles = sim.truth().joint_positions_rad
    assert angles[JOINT_INDEX["LHipYawPitch"]] == pytest.approx(-0.3, abs=0.02)
    assert abs(angles[JOINT_INDEX["RHipYawPitch"]] - angles[JOINT_INDEX["LHipYawPitch"]]) < 1e-3


def test_setpoints_respect_the_servo_speed_limit():
    sim = Simulation(ball_xy=None)
    q = bent_knee_stand()
    j = JOINT_INDEX["LShoulderPitch"]
    start = q[j]
    q[j] = start - 1.5
    sim.apply(JointCommand(q, np.ones(len(JOINT_NAMES)), "test"))
    sim.step()
    moved = start - sim.truth().joint_positions_rad[j]
    max_move = sim.robot.joint("LShoulderPitch").max_speed_radps * sim.control_dt_s
    assert 0.0 < moved <= max_move + 1e-3


def test_stand_ten_seconds_does_not_fall():
    start = time.perf_counter()
    result = run_stand(10.0)
    wall = time.perf_counter() - start
    print(f"\nstand: {10.0 / wall:.1f} simulated s per wall s (incl. model build), "
          f"{result.sim_seconds_per_wall_second:.1f} stepping only")
    assert not result.fell
    assert result.torso_height_m > 0.28
    assert np.all(np.abs(result.com_xy_m) < 0.05)


def test_same_seed_same_state():
    def episode() -> np.ndarray:
        sim = Simulation(seed=3, ball_xy=(0.15, 0.05))
        q = bent_knee_stand()
        for k in range(150):
            q[JOINT_INDEX["LHipRoll"]] = 0.1 * np.sin(0.05 * k)
            sim.apply(JointCommand(q, np.ones(len(JOINT_NAMES)), "test"))
            sim.step()
        return np.concatenate([sim.data.qpos, sim.data.qvel, sim.read_sensors().fsr_left_n])

    a, b = episode(), episode()
    assert np.array_equal(a, b)
