"""The strike's envelope check: its inverse dynamics against MuJoCo's, its margin against its definition."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.kick import KickEngine, KickRequest
from omnikick.kick.envelope import LegRatings, StrikeMotion, envelope, inverse_dynamics, least_stretch, margins
from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.kinematics.forward import Kinematics
from omnikick.robot.nao import LEG_JOINTS, nao_h25
from omnikick.robot.servos import servo_profile


@pytest.mark.parametrize("side", ["left", "right"])
def test_leg_inverse_dynamics_equals_mujocos(side: str) -> None:
    """A leg fixed at the torso, random q, q̇, q̈: the torques of ``mj_inverse`` on the simulated robot.

    The robot floats high above the floor with its base at rest (base velocity and acceleration 0:
    a fixed base), no joint damping or friction, no contacts, the hip yaw-pitch coupling off; MuJoCo's
    generalized forces on the leg's joints are then exactly its fixed-base inverse dynamics,
    rotor armature included.
    """
    import mujoco

    from omnikick.sim.simulation import Simulation

    sim = Simulation()
    m, d = sim.model, sim.data
    m.dof_damping[:] = 0.0
    m.dof_frictionloss[:] = 0.0
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT  # random poses cross the legs
    d.eq_active[:] = 0
    rng = np.random.default_rng(3)
    robot = nao_h25()
    names = LEG_JOINTS[side]
    lower = np.array([robot.joint(n).lower_rad for n in names])
    upper = np.array([robot.joint(n).upper_rad for n in names])
    q = rng.uniform(lower, upper, size=(4, 6))
    qd = rng.uniform(-5.0, 5.0, size=(4, 6))
    qdd = rng.uniform(-200.0, 200.0, size=(4, 6))
    dofs = [int(m.joint(n).dofadr[0]) for n in names]
    armature = m.dof_armature[dofs].copy()
    ours, _ = inverse_dynamics(Kinematics(robot), side, q, qd, qdd, armature, float(-m.opt.gravity[2]))
    for k in range(len(q)):
        d.qpos[:] = m.qpos0
        d.qpos[m.joint("root").qposadr[0]:][:3] = [0.0, 0.0, 3.0]  # in the air, upright: torso frame = world
        d.qpos[m.joint("root").qposadr[0] + 3:][:4] = [1.0, 0.0, 0.0, 0.0]
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        for i, name in enumerate(names):
            d.qpos[m.joint(name).qposadr[0]] = q[k, i]
        d.qvel[dofs] = qd[k]
        d.qacc[dofs] = qdd[k]
        mujoco.mj_inverse(m, d)
        np.testing.assert_allclose(ours[k], d.qfrc_inverse[dofs], rtol=1e-6, atol=1e-6)


def _motion(qd: float, tau: float, gravity: float = 0.0) -> StrikeMotion:
    n = 3
    return StrikeMotion(0.01, np.zeros((n, 6)), np.full((n, 6), qd), np.zeros((n, 6)), np.full((n, 6), tau),
                        np.full((n, 6), gravity))


def test_the_margin_is_the_distance_to_the_torque_speed_line() -> None:
    ratings = LegRatings(np.full(6, 2.0), np.full(6, 10.0), np.zeros(6), torque_speed_line=True)
    # driving (τ ω > 0) at half the stall torque and a quarter of the no-load speed: 1 − 0.5 − 0.25
    assert margins(_motion(2.5, 1.0), ratings, 1.0) == pytest.approx(np.full((3, 6), 0.25))
    # braking (τ ω < 0): the current limit, the speed limit
    assert margins(_motion(2.5, -1.0), ratings, 1.0) == pytest.approx(np.full((3, 6), 0.5))
    # on the line: 0; beyond it: negative
    assert margins(_motion(5.0, 1.0), ratings, 1.0) == pytest.approx(np.zeros((3, 6)))
    assert margins(_motion(10.0, 1.0), ratings, 1.0) == pytest.approx(np.full((3, 6), -0.5))
    # twice slower: speeds halve, inertial torques fall to a quarter, gravity stays
    assert margins(_motion(10.0, 2.0, gravity=1.0), ratings, 2.0) == pytest.approx(
        np.full((3, 6), 1.0 - (1.0 + 0.25) / 2.0 - 0.5))
    flat = LegRatings(np.full(6, 2.0), np.full(6, 10.0), np.zeros(6), torque_speed_line=False)
    assert margins(_motion(5.0, 1.0), flat, 1.0) == pytest.approx(np.full((3, 6), 0.5))


def test_the_least_stretch_meets_the_margin_and_no_less_would() -> None:
    ratings = LegRatings(np.full(6, 2.0), np.full(6, 10.0), np.zeros(6), torque_speed_line=True)
    motion = _motion(12.0, 1.0)  # 1.2 × no-load speed, half the stall torque (all inertial)
    s = least_stretch(motion, ratings, 0.1, 3.0)
    assert float(margins(motion, ratings, s).min()) >= 0.1
    assert float(margins(motion, ratings, s - 0.002).min()) < 0.1
    # exactly: 1 − 0.5/s² − 1.2/s = 0.1
    root = max(np.roots([0.9, -1.2, -0.5]).real)
    assert s == pytest.approx(root, abs=2e-3)
    assert least_stretch(_motion(1.0, 0.1), ratings, 0.1, 3.0) == 1.0
    assert least_stretch(motion, ratings, 0.1, 1.2) == 1.2  # capped: the margin is not met by 1.2


def test_the_planner_reports_the_envelope_and_stretches_a_strike_below_its_margin() -> None:
    """The cubics' timing (the paper's): a strike below the margin is stretched in time, its path unchanged."""
    cubic = with_overrides(default_parameters(), {"kick.timing": "cubic", "kick.foot_pitch": 0.0,
                                                  "limits.envelope_margin": -1.0})
    engine = KickEngine(params=cubic)
    plan = engine.planner.plan(KickRequest(0.0))
    report = plan.envelope
    assert report is not None and report.servo == "datasheet" and report.stretch == 1.0
    assert report.joint in LEG_JOINTS[plan.kick_side]
    assert -1.0 <= report.margin < 0.0, "the cubics' strike asks more than the drives give, within the bound"
    strict = KickEngine(params=with_overrides(cubic, {"limits.envelope_margin": 0.1}))
    slow = strict.planner.plan(KickRequest(0.0))
    assert slow.envelope is not None and slow.envelope.margin >= 0.1 and slow.envelope.stretch > 1.0
    assert slow.duration_s == pytest.approx(plan.duration_s * slow.envelope.stretch)
    assert slow.envelope.peak_speed_ratio == pytest.approx(report.peak_speed_ratio / slow.envelope.stretch)
    # the check is the profile's: a position servo of the webots settings has its own speed limits
    webots = KickEngine(params=cubic, servo=servo_profile("webots")).planner.plan(KickRequest(0.0)).envelope
    assert webots is not None and webots.servo == "webots" and webots.margin != report.margin


def test_an_envelope_report_names_the_worst_joint() -> None:
    ratings = LegRatings(np.full(6, 2.0), np.full(6, 10.0), np.zeros(6), torque_speed_line=True)
    qd = np.zeros((2, 6))
    qd[1, 3] = 8.0
    motion = StrikeMotion(0.01, np.zeros((2, 6)), qd, np.zeros((2, 6)), np.zeros((2, 6)), np.zeros((2, 6)))
    report = envelope(motion, ratings, 1.0, LEG_JOINTS["left"], "test")
    assert report.joint == "LKneePitch" and report.margin == pytest.approx(0.2)
    assert report.peak_speed_ratio == pytest.approx(0.8) and report.peak_torque_ratio == 0.0
