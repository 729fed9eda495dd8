"""The hip yaw's lead against the servo's equation of motion, solved by SciPy's ODE integrator."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.kick.phases import Phase
from omnikick.kick.stages.yaw_lead import YawLead, hip_yaw_lag_s
from omnikick.robot.nao import nao_h25
from omnikick.robot.servos import servo_profile


@pytest.mark.parametrize("profile", ["hulks", "soft", "datasheet"])
def test_the_lead_cancels_a_position_servos_lag_behind_a_turn(profile: str) -> None:
    """J q̈ = k_p (u − q) − (k_d + b) q̇ following a command turning at 2.5 rad/s, with inertia.

    Without the lead the joint trails the command by (k_d + b) r / k_p in the steady state; with
    :class:`YawLead`'s offset added to the command (fed the command tick by tick, 12 ms), by nothing.
    """
    robot = nao_h25()
    servo = servo_profile(profile).joint(robot.joint("LHipYawPitch"))
    kp, damping, inertia = servo.kp, servo.kd + servo.damping, servo.armature + 0.01  # + the leg about the axis
    rate, dt = 2.5, 0.012
    lead = YawLead(with_overrides(default_parameters(), {"foot.yaw_servo_lead": 1.0}).foot,
                   hip_yaw_lag_s(robot, servo_profile(profile)), dt)
    offsets = [lead.step(Phase.KICK, rate * k * dt) for k in range(3)]
    assert offsets[0] == 0.0  # no rate before a second tick
    assert offsets[2] == pytest.approx(damping / kp * rate, rel=1e-9)

    def trail(offset: float) -> float:
        def motion(t: float, x: np.ndarray) -> list[float]:
            u = rate * t + offset
            return [x[1], (kp * (u - x[0]) - damping * x[1]) / inertia]
        end = 40.0 * max(damping / kp, inertia / damping)  # long past the transient
        solution = solve_ivp(motion, (0.0, end), [0.0, rate], rtol=1e-10, atol=1e-12)
        return float(rate * end - solution.y[0, -1])

    assert trail(0.0) == pytest.approx(damping * rate / kp, rel=1e-4)
    assert abs(trail(offsets[2])) < 1e-4 * damping * rate / kp


def test_the_lead_only_while_the_foot_is_in_the_air() -> None:
    """Lift to put-down only; 0 when off (the default), in the stand phases and in a recovery step."""
    assert default_parameters().foot.yaw_servo_lead == 0.0
    foot = with_overrides(default_parameters(), {"foot.yaw_servo_lead": 1.0}).foot
    for phase in Phase:
        lead = YawLead(foot, 0.05, 0.01)
        lead.step(phase, 0.0)
        airborne = phase in (Phase.LIFT, Phase.RETRACT, Phase.KICK, Phase.RETURN, Phase.PUT_DOWN)
        assert lead.step(phase, 0.01) == (pytest.approx(0.05) if airborne else 0.0)
    off = YawLead(with_overrides(default_parameters(), {"foot.yaw_servo_lead": 0.0}).foot, 0.05, 0.01)
    off.step(Phase.KICK, 0.0)
    assert off.step(Phase.KICK, 0.01) == 0.0
