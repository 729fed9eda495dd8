"""The shared HipYawPitch's lead: its command runs ahead of the planned turn by its servo's lag.

A position servo's torque is ``k_p (q_cmd − q) − (k_d + b) q̇`` (:mod:`omnikick.robot.servos`), so a
joint that follows a command turning at a steady rate ``q̇`` trails it by ``(k_d + b) q̇ / k_p``,
the servo's damping lag. The NAO's two legs share one HipYawPitch motor, and it turns the
kick foot to the kick's yaw and keeps it there while the hip swings: in a −45° kick it turns
22° within the strike. On the soft ``hulks`` servos (k_p 21 N·m/rad, ``(k_d + b)/k_p`` = 0.051 s) it
trailed by up to 15° then, and the foot met the ball late and with the corner of its sole (16.5°
off, measured; ``docs/measurements.md``). While the kick foot is off the floor (lift to put-down)
its command is led by ``foot.yaw_servo_lead`` × that lag × the rate of the planned joint,
the posture's own from one tick to the next.

It is off by default (``foot.yaw_servo_lead`` = 0); the engine closes that loop on the encoder
instead (:mod:`omnikick.kick.stages.tracking`). At 1, measured with ``omnikick transfer`` before
that feedback (it off): the
``hulks`` and ``soft`` angled kicks go closer to where asked (mean direction error 5.3 → 4.0° and
2.2 → 1.5°), the robust run 3's kick above 9.6° off; but on ``datasheet`` the ±30–45° kicks, whose
aim had been right with the joint trailing, go 1.3–1.5° off instead of 0.0–0.3°, one perturbed
``legacy`` kick goes 10.1° off (7.8° before), and over 700 more perturbed kicks of the robust run 3
one ``hulks`` heel kick fell (none without). The other joints get no lead: the lag of the hip,
knee and ankle pitch is part of how fast the foot meets the ball (a lead on them cut the
``datasheet`` forward kick from 2.93 to 2.55 m, measured).
"""

from __future__ import annotations

import math

from omnikick.kick.parameters import FootParams
from omnikick.kick.phases import Phase
from omnikick.robot.nao import RobotModel
from omnikick.robot.servos import ServoProfile

#: The phases in which the kick foot is off the floor (planned ones: a recovery step gets no lead).
IN_THE_AIR = frozenset({Phase.LIFT, Phase.RETRACT, Phase.KICK, Phase.RETURN, Phase.PUT_DOWN})


def servo_lag_s(robot: RobotModel, profile: ServoProfile, joint: str) -> float:
    """The damping lag ``(k_d + b) / k_p`` [s] of ``joint``'s servo under ``profile``."""
    servo = profile.joint(robot.joint(joint))
    return (servo.kd + servo.damping) / servo.kp


def hip_yaw_lag_s(robot: RobotModel, profile: ServoProfile) -> float:
    """The HipYawPitch servo's damping lag ``(k_d + b) / k_p`` [s] under ``profile``."""
    return servo_lag_s(robot, profile, "LHipYawPitch")


class YawLead:
    """The HipYawPitch command's lead [rad] per tick (module docstring); its state is the joint's last planned value.

    Args:
        foot: the ``foot`` parameters (``yaw_servo_lead``, 0 = off).
        lag_s: the servo's damping lag (:func:`hip_yaw_lag_s`) [s].
        dt: control period [s].

    """

    def __init__(self, foot: FootParams, lag_s: float, dt: float) -> None:
        self.gain_s = foot.yaw_servo_lead * lag_s
        self.dt = dt
        self.previous_rad = math.nan

    def step(self, phase: Phase, planned_rad: float) -> float:
        """The offset [rad] of the command for the joint's planned value ``planned_rad`` this tick, in ``phase``."""
        previous, self.previous_rad = self.previous_rad, planned_rad
        if self.gain_s <= 0.0 or phase not in IN_THE_AIR or not math.isfinite(previous):
            return 0.0
        return self.gain_s * (planned_rad - previous) / self.dt
