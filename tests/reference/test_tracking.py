"""The kick foot's encoder feedback (:mod:`omnikick.kick.stages.tracking`) against independent references.

The measured sole against MuJoCo's own kinematics; the hip yaw's sampled loop against the servo's
equation of motion, solved by SciPy's ODE integrator, at the control period with a tick of latency.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from omnikick.kick.engine import KickEngine
from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.kick.phases import Phase
from omnikick.kick.planner import KickRequest
from omnikick.kick.stages.tracking import IN_THE_AIR, tracking_lags_s
from omnikick.robot import JOINT_NAMES, nao_h25
from omnikick.robot.servos import SERVO_PROFILES, servo_profile
from omnikick.sim.mjcf import build_model

ROBOT = nao_h25()
HYP = JOINT_NAMES.index("LHipYawPitch")


def _engine(direction_deg: float = -45.0, **overrides: float) -> KickEngine:
    engine = KickEngine(params=with_overrides(default_parameters(), overrides) if overrides else None,
                        control_dt_s=0.012, servo="hulks")
    engine.start(KickRequest(direction_deg))
    return engine


def test_the_measured_sole_is_mujocos() -> None:
    """The kick sole relative to the support sole from the joints, against MuJoCo's sites, for random legs."""
    engine = _engine()
    plan, tracking = engine.plan, engine.tracking
    assert plan is not None
    model = build_model(ROBOT, ball_xy=None)
    data = mujoco.MjData(model)
    support, kick = (f"{s[0].upper()}Sole" for s in (plan.support_side, plan.kick_side))
    rng = np.random.default_rng(15)
    for _ in range(20):
        q = rng.uniform(ROBOT.lower_limits_rad, ROBOT.upper_limits_rad)
        q[JOINT_NAMES.index("RHipYawPitch")] = q[HYP]
        data.qpos[:] = model.qpos0
        for name, value in zip(JOINT_NAMES, q, strict=True):
            data.qpos[model.jnt_qposadr[model.joint(name).id]] = value
        mujoco.mj_kinematics(model, data)
        r_support = data.site(support).xmat.reshape(3, 3)
        relative = r_support.T @ (data.site(kick).xpos - data.site(support).xpos)
        expected = engine.stand.sole_xyz[plan.support_side] + relative
        assert np.allclose(tracking.measured_sole(plan, q), expected, atol=1e-9)


def test_the_hip_yaw_feedback_only_while_the_foot_is_in_the_air() -> None:
    """Gain × lag / period × (planned − measured) from lift to put-down; 0 elsewhere, for NaN and when off."""
    engine = _engine(**{"foot.hip_yaw_feedback": 0.15})
    lag, _ = tracking_lags_s(ROBOT, servo_profile("hulks"))
    q = np.zeros(len(JOINT_NAMES))
    q[HYP] = -0.1
    for phase in Phase:
        expected = 0.15 * lag / 0.012 * 0.2 if phase in IN_THE_AIR else 0.0
        assert engine.tracking.hip_yaw(phase, 0.1, q) == pytest.approx(expected, rel=1e-12, abs=0.0)
    q[HYP] = math.nan  # a reading the guard dropped
    assert engine.tracking.hip_yaw(Phase.KICK, 0.1, q) == 0.0
    off = _engine(**{"foot.hip_yaw_feedback": 0.0})
    assert off.tracking.hip_yaw(Phase.KICK, 0.1, np.zeros(len(JOINT_NAMES))) == 0.0


def test_the_strike_tracking_moves_the_target_across_the_line_only() -> None:
    """In the strike the target moves across the strike's line by gain × the measured sole's offset across it."""
    engine = _engine(**{"foot.strike_tracking": 0.15})
    plan, tracking = engine.plan, engine.tracking
    assert plan is not None
    along = (plan.end_m[:2] - plan.retraction_m[:2]) / np.linalg.norm(plan.end_m[:2] - plan.retraction_m[:2])
    assert abs(float(tracking.across @ along)) < 1e-12 and np.linalg.norm(tracking.across) == pytest.approx(1.0)
    assert engine.timeline is not None
    t_strike, t_return = engine.timeline.start_of(Phase.KICK), engine.timeline.start_of(Phase.RETURN)
    q = engine.stand_q.copy()
    measured = tracking.measured_sole(plan, q)
    target = measured + np.array([0.03, -0.02, 0.01])
    for phase in set(Phase) - {Phase.KICK, Phase.RETURN}:
        assert tracking.sole(phase, t_strike, target, q, q) is target
    assert tracking.sole(Phase.RETURN, t_return, target, q, q) is target  # no strike move to fade out yet
    moved = tracking.sole(Phase.KICK, t_strike, target, q, q)
    gain = 0.15 * tracking_lags_s(ROBOT, servo_profile("hulks"))[1] / 0.012
    shift = moved - target
    assert shift[2] == 0.0 and abs(float(shift[:2] @ along)) < 1e-12
    assert float(shift[:2] @ tracking.across) == pytest.approx(gain * float(tracking.across @ (target - measured)[:2]))
    assert tracking.sole(Phase.KICK, t_strike, target, np.full(len(JOINT_NAMES), math.nan), q) is target
    # the return fades the strike's last move out within foot.return_blend_s
    blend = default_parameters().foot.return_blend_s
    half = tracking.sole(Phase.RETURN, t_return + 0.5 * blend, target, q, q)
    assert np.allclose(half - target, 0.5 * shift, atol=1e-12)
    assert tracking.sole(Phase.RETURN, t_return + blend, target, q, q) is target
    # the support leg's joints come from the plan: its servos' sag is not the kick foot's error
    bent = q.copy()
    bent[JOINT_NAMES.index(f"{plan.support_side[0].upper()}HipRoll")] += 0.05
    assert np.allclose(tracking.measured_sole(plan, bent, q), measured, atol=1e-12)
    assert not np.allclose(tracking.measured_sole(plan, bent), measured, atol=1e-3)


@pytest.mark.parametrize("profile", SERVO_PROFILES)
@pytest.mark.parametrize("dt", [0.010, 0.012])
def test_the_hip_yaw_loop_is_stable_and_cuts_the_lag_on_every_servo(profile: str, dt: float) -> None:
    """J q̈ = k_p (u − q) − (k_d + b) q̇, the command u held over each period and fed back a reading one period old.

    Following a turn at 2.5 rad/s, at the default gain: the trailing settles (no growing swing) and is
    smaller than without the feedback, on every profile; on the soft ones (lag ≥ 0.04 s) by at least a sixth.
    """
    servo = servo_profile(profile).joint(ROBOT.joint("LHipYawPitch"))
    kp, damping, inertia = servo.kp, servo.kd + servo.damping, servo.armature + 0.01  # + the leg about the axis
    gain = default_parameters().foot.hip_yaw_feedback * tracking_lags_s(ROBOT, servo_profile(profile))[0] / dt
    rate, ticks = 2.5, int(round(1.5 / dt))

    def trailing(feedback: float) -> np.ndarray:
        state, readings, trail = np.array([0.0, 0.0]), [0.0, 0.0], []
        for k in range(ticks):
            planned = rate * k * dt
            u = planned + feedback * (planned - readings[-2])  # the reading of the tick before (latency)
            solution = solve_ivp(lambda _t, x, u=u: [x[1], (kp * (u - x[0]) - damping * x[1]) / inertia],
                                 (0.0, dt), state, rtol=1e-10, atol=1e-12)
            state = solution.y[:, -1]
            readings.append(float(state[0]))
            trail.append(rate * (k + 1) * dt - float(state[0]))
        return np.array(trail)

    without, with_feedback = trailing(0.0), trailing(gain)
    late = slice(ticks // 2, None)
    swing = np.ptp(with_feedback[late])
    assert swing < 0.02 * float(np.mean(without[late])) + 1e-9  # settled: no growing or lasting swing
    assert np.mean(with_feedback[late]) < np.mean(without[late])
    if tracking_lags_s(ROBOT, servo_profile(profile))[0] >= 0.04:
        assert np.mean(with_feedback[late]) < (5.0 / 6.0) * np.mean(without[late])
