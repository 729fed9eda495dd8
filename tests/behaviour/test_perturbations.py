"""Perturbations of the simulator: noise, latency, model error, ball placement, pushes (issue 5, item 1)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping

import mujoco
import numpy as np
import pytest

from omnikick.errors import ParameterError
from omnikick.interface import JointCommand, SensorReadings
from omnikick.kick.planner import KickRequest
from omnikick.robot.nao import JOINT_NAMES, nao_h25
from omnikick.robot.posture import bent_knee_stand
from omnikick.runs.episode import run_kick
from omnikick.sim.perturbations import (
    NAO_ENCODER_RESOLUTION_RAD,
    Perturbations,
    PerturbedSimulation,
    Push,
    sim_factory,
)
from omnikick.sim.simulation import Simulation

SENSOR_ONLY = dataclasses.replace(Perturbations.none(), fsr_noise_std_n=0.3, fsr_bias_std_n=0.3,
                                  encoder_resolution_rad=NAO_ENCODER_RESOLUTION_RAD, gyro_noise_std_radps=0.01,
                                  gyro_bias_std_radps=0.005, accel_noise_std_mps2=0.05, accel_bias_std_mps2=0.05,
                                  tilt_noise_std_rad=0.002)
READING_FIELDS = tuple(f.name for f in dataclasses.fields(SensorReadings))


def stand_command(phase: str = "stand") -> JointCommand:
    q = bent_knee_stand()
    return JointCommand(q, np.ones(len(JOINT_NAMES)), phase)


def swaying_commands(steps: int) -> list[JointCommand]:
    """Stand pose with the hip roll swinging a little, so the sensors change from tick to tick."""
    q0 = bent_knee_stand()
    out = []
    for k in range(steps):
        q = q0.copy()
        for name in ("LHipRoll", "RHipRoll", "LAnkleRoll", "RAnkleRoll"):
            sign = -1.0 if name.endswith("AnkleRoll") else 1.0
            q[JOINT_NAMES.index(name)] += sign * 0.05 * math.sin(2.0 * math.pi * k / 40.0)
        out.append(JointCommand(q, np.ones(len(JOINT_NAMES)), "shift"))
    return out


def test_defaults_are_documented_levels_and_scale() -> None:
    p = Perturbations()
    assert p.encoder_resolution_rad == pytest.approx(2.0 * math.pi / 4096)
    assert (p.link_mass_error, p.com_offset_error_m, p.servo_gain_error) == (0.05, 0.005, 0.10)
    assert p.latency_cycles == 1 and p.push is None
    twice = p.scaled(2.0)
    assert twice.fsr_noise_std_n == 2.0 * p.fsr_noise_std_n and twice.latency_cycles == 2
    assert twice.link_mass_error == pytest.approx(0.10)
    none = Perturbations.none()
    assert all(getattr(none, f.name) in (0, 0.0, None) for f in dataclasses.fields(none))


@pytest.mark.parametrize(("changes", "name"), [({"fsr_noise_std_n": -1.0}, "fsr_noise_std_n"),
                                               ({"link_mass_error": 1.5}, "link_mass_error"),
                                               ({"latency_cycles": 1.5}, "latency_cycles"),
                                               ({"ball_placement_std_m": math.nan}, "ball_placement_std_m")])
def test_invalid_levels_are_parameter_errors_naming_the_field(changes: dict[str, float], name: str) -> None:
    with pytest.raises(ParameterError, match=name) as info:
        Perturbations(**changes)  # type: ignore[arg-type]
    assert info.value.field == name


def test_invalid_push_is_a_parameter_error() -> None:
    with pytest.raises(ParameterError, match="phase"):
        Push(1.0, 0.0, phase="flying")
    with pytest.raises(ParameterError, match="duration_s"):
        Push(1.0, 0.0, duration_s=0.0)


def test_sensor_noise_changes_the_readings_but_not_the_truth() -> None:
    clean = Simulation(ball_xy=None, seed=3)
    noisy = PerturbedSimulation(ball_xy=None, seed=3, perturbations=SENSOR_ONLY)
    for sim in (clean, noisy):
        sim.reset(bent_knee_stand())
    fsr_diff, gyro_diff = [], []
    for command in swaying_commands(30):
        for sim in (clean, noisy):
            sim.apply(command)
            sim.step()
        t_clean, t_noisy = clean.truth(), noisy.truth()
        np.testing.assert_array_equal(t_noisy.joint_positions_rad, t_clean.joint_positions_rad)
        np.testing.assert_array_equal(t_noisy.com_m, t_clean.com_m)
        r_clean, r_noisy = clean.read_sensors(), noisy.read_sensors()
        q_steps = r_noisy.joint_positions_rad / NAO_ENCODER_RESOLUTION_RAD
        np.testing.assert_allclose(q_steps, np.round(q_steps), atol=1e-9)  # quantized to the encoder's steps
        assert np.all(np.abs(r_noisy.joint_positions_rad - t_clean.joint_positions_rad)
                      <= NAO_ENCODER_RESOLUTION_RAD / 2 + 1e-12)
        assert np.all((r_noisy.fsr_left_n >= 0.0) & (r_noisy.fsr_left_n <= noisy.robot.fsr_max_n))
        fsr_diff.append(np.abs(np.concatenate([r_noisy.fsr_left_n - r_clean.fsr_left_n,
                                               r_noisy.fsr_right_n - r_clean.fsr_right_n])))
        gyro_diff.append(np.abs(r_noisy.gyro_radps - r_clean.gyro_radps))
    assert 0.1 < float(np.mean(fsr_diff)) < 1.0  # std 0.3 N noise plus 0.3 N bias
    assert 0.002 < float(np.mean(gyro_diff)) < 0.05


def test_latency_delays_the_readings_by_exactly_k_cycles() -> None:
    k = 3
    clean = Simulation(ball_xy=None, seed=0)
    late = PerturbedSimulation(ball_xy=None, seed=0, perturbations=dataclasses.replace(Perturbations.none(),
                                                                                        latency_cycles=k))
    for sim in (clean, late):
        sim.reset(bent_knee_stand())
    history = [clean.read_sensors()]
    for n, command in enumerate(swaying_commands(25), start=1):
        for sim in (clean, late):
            sim.apply(command)
            sim.step()
        history.append(clean.read_sensors())
        expected = history[max(0, n - k)]
        got = late.read_sensors()
        for name in READING_FIELDS:
            np.testing.assert_array_equal(getattr(got, name), getattr(expected, name), err_msg=f"cycle {n}: {name}")
    assert not np.array_equal(history[-1].joint_positions_rad, history[-1 - k].joint_positions_rad)


def test_model_error_changes_the_simulated_model_only() -> None:
    robot = nao_h25()
    masses_before = [link.mass_kg for link in robot.links]
    clean = Simulation(robot, seed=5)
    sim = PerturbedSimulation(robot, seed=5, perturbations=Perturbations())
    bodies = np.nonzero(clean.model.body_rootid == clean.model.body("Torso").id)[0]
    ratio = sim.model.body_mass[bodies] / clean.model.body_mass[bodies]
    assert np.all(np.abs(ratio - 1.0) <= 0.05 + 1e-12) and np.std(ratio) > 0.01
    offset = sim.model.body_ipos[bodies] - clean.model.body_ipos[bodies]
    assert np.all(np.abs(offset) <= 0.005 + 1e-12) and np.abs(offset).max() > 0.002
    # the default servos are DC motors: their position loops' kp and kd (gainprm 4 and 6) are scaled alike
    gains = sim.model.actuator_gainprm[:, 4] / clean.model.actuator_gainprm[:, 4]
    assert np.all(np.abs(gains - 1.0) <= 0.10 + 1e-12) and np.std(gains) > 0.02
    np.testing.assert_allclose(sim.model.actuator_gainprm[:, 6] / clean.model.actuator_gainprm[:, 6], gains)
    np.testing.assert_array_equal(sim.model.actuator_gainprm[:, :4], clean.model.actuator_gainprm[:, :4])  # motor
    position = PerturbedSimulation(robot, seed=5, perturbations=Perturbations(), servo="legacy")
    np.testing.assert_allclose(position.model.actuator_gainprm[:, 0] / Simulation(robot, seed=5, servo="legacy")
                               .model.actuator_gainprm[:, 0], gains)  # a position servo's kp, the same draws
    np.testing.assert_allclose(position.model.actuator_biasprm[:, 1], -position.model.actuator_gainprm[:, 0])
    ball = clean.model.body("ball").id
    assert sim.model.body_mass[ball] == clean.model.body_mass[ball]
    torso = sim.model.body("Torso").id
    assert sim.model.body_subtreemass[torso] == pytest.approx(sim.model.body_mass[bodies].sum())  # mj_setConst ran
    assert [link.mass_kg for link in robot.links] == masses_before  # the controller's table is untouched
    assert sim.robot is robot
    same = PerturbedSimulation(robot, seed=5, perturbations=Perturbations())
    np.testing.assert_array_equal(same.model.body_mass, sim.model.body_mass)


def test_ball_placement_noise_moves_only_the_simulated_ball() -> None:
    p = dataclasses.replace(Perturbations.none(), ball_placement_std_m=0.01)
    sims = [PerturbedSimulation(ball_xy=(0.2, 0.05), seed=s, perturbations=p) for s in range(8)]
    offsets = np.array([s.truth().ball_pos_m[:2] - (0.2, 0.05) for s in sims])  # type: ignore[index]
    np.testing.assert_allclose(offsets, [s.ball_offset_m for s in sims], atol=1e-12)
    assert 0.002 < float(np.std(offsets)) < 0.03


def test_push_changes_the_momentum_by_the_impulse() -> None:
    """Without gravity or contact, Δ(M v_com) = J exactly; the pushed torso moves at about J / M."""
    impulse, heading = 2.0, 90.0
    p = Perturbations.none().with_push(Push(impulse, heading, phase=None, delay_s=0.1, duration_s=0.05))
    sim = PerturbedSimulation(ball_xy=None, perturbations=p)
    m, d = sim.model, sim.data
    m.opt.gravity[:] = 0.0
    root = m.joint("root")
    d.qpos[m.jnt_qposadr[root.id] + 2] += 1.0  # lift the robot off the floor
    mujoco.mj_forward(m, d)
    torso = m.body("Torso").id
    mass = float(m.body_subtreemass[torso])
    command = stand_command()
    for _ in range(25):
        sim.apply(command)
        sim.step()
    mujoco.mj_subtreeVel(m, d)
    assert sim.push_started_s == pytest.approx(0.1)
    expected = impulse / mass * np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(d.subtree_linvel[torso], expected, atol=0.002 * impulse / mass)
    torso_vel = d.qvel[m.jnt_dofadr[root.id]:m.jnt_dofadr[root.id] + 3]
    assert 0.8 < torso_vel[1] / (impulse / mass) < 1.4 and abs(torso_vel[0]) < 0.05 * impulse / mass
    assert np.all(d.xfrc_applied == 0.0)  # the force is off after its window


def test_push_starts_with_the_first_command_of_its_phase() -> None:
    p = Perturbations.none().with_push(Push(1.0, 0.0, phase="kick", delay_s=0.02, duration_s=0.03))
    sim = PerturbedSimulation(ball_xy=None, perturbations=p)
    sim.reset(bent_knee_stand())
    started_at = None
    for k in range(20):
        sim.apply(stand_command("lift" if k < 10 else "kick"))
        if k == 10:
            started_at = sim.time_s
        sim.step()
    assert started_at is not None
    assert sim.push_started_s == pytest.approx(started_at + 0.02)


def test_same_seed_gives_the_same_episode_and_another_seed_another() -> None:
    factory = sim_factory(Perturbations())
    runs = [run_kick(KickRequest(0.0), seed=seed, sim_factory=factory).metrics for seed in (11, 11, 12)]

    def text(metrics: Mapping[str, object]) -> str:
        return json.dumps(dict(metrics), sort_keys=True)  # NaN compares equal as text

    assert text(runs[0]) == text(runs[1])
    assert runs[0]["ball_distance_m"] != runs[2]["ball_distance_m"]


def test_no_perturbation_is_the_plain_simulator() -> None:
    plain = Simulation(seed=4)
    none = PerturbedSimulation(seed=4, perturbations=Perturbations.none())
    for sim in (plain, none):
        sim.reset(bent_knee_stand())
    for command in swaying_commands(10):
        for sim in (plain, none):
            sim.apply(command)
            sim.step()
    a, b = plain.read_sensors(), none.read_sensors()
    for name in READING_FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_negative_seed_is_a_parameter_error() -> None:
    with pytest.raises(ParameterError, match="seed"):
        PerturbedSimulation(seed=-1)


def test_a_ball_placement_error_into_the_robot_is_halved_until_the_ball_is_clear() -> None:
    """A ball drawn into the standing robot would be shot out by the contact solver: it is moved back out."""
    from omnikick.sim.perturbations import _STREAM_BALL, _rng

    planned = (0.16, 0.05)  # just ahead of the left toe, clear of it
    p = dataclasses.replace(Perturbations.none(), ball_placement_std_m=0.04)
    raw = {seed: 0.04 * _rng(seed, _STREAM_BALL).standard_normal(2) for seed in range(40)}
    into = [s for s, off in raw.items() if off[0] < -0.03 and abs(off[1]) < 0.03]  # well into the toe
    clear = [s for s, off in raw.items() if off[0] > 0.01]  # further ahead: nothing to touch
    assert into and clear
    for seed in into[:2] + clear[:2]:
        sim = PerturbedSimulation(ball_xy=planned, seed=seed, perturbations=p)
        sim.reset(bent_knee_stand())
        assert not sim._ball_in_robot()
        ratio = sim.ball_offset_m / raw[seed]
        assert ratio[0] == pytest.approx(ratio[1])  # the same direction, shortened by halving
        halvings = -math.log2(ratio[0])
        assert halvings == pytest.approx(round(halvings)) and (halvings >= 1 if seed in into else halvings == 0)
        assert sim.ball_xy == pytest.approx((planned[0] + sim.ball_offset_m[0], planned[1] + sim.ball_offset_m[1]))
        assert np.linalg.norm(sim.truth().ball_pos_m[:2] - np.array(sim.ball_xy)) < 1e-9

