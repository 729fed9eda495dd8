"""Feedback on the kick foot from the encoders: the shared hip yaw, and the strike's line.

The engine's joint targets are positions; each servo follows its own with its own lag, and a
soft servo lags far. Two of those lags decide where the foot meets the ball in an angled kick
(``docs/measurements.md``):

* the shared HipYawPitch turns the kick foot to the kick's yaw and keeps it there while the hip
  swings (22° within the strike of a −45° kick). On the soft ``hulks`` servos it trailed by up
  to 15°, and the foot met the ball turned wrong and with the corner of its sole;
* the hip and ankle rolls put the foot across the strike's line; where they trail, the sole
  meets the ball off its middle, and a ball a little off its spot then meets the sole's corner.

:class:`FootTracking` closes both loops on the encoders, the same on every servo, with no model
of it: while the kick foot is off the floor (lift to put-down), the HipYawPitch command gets
``foot.hip_yaw_feedback`` × (planned − measured) added; during the strike, the kick-sole target
moves across the strike's line by ``foot.strike_tracking`` × the measured sole's distance from
it across the line: the kick leg's encoders' forward kinematics, from the support leg as
planned (its own servos' sag under the body's weight is the balance's business, not the kick
foot's: fed back too, the kick foot followed the support foot's roll sway and rocked the soft
``hulks`` robot until it fell after the kick, measured). Along the
line nothing is fed back: how far the foot trails along its path is part of how fast it meets
the ball. Only the front kicks get either feedback (:data:`FED_SURFACES`). The return fades the
strike's last move out within ``foot.return_blend_s``, so that the target does not jump at the
strike's end. A reading the sensor guard dropped (NaN) feeds nothing back.

Both gains are in units of the servo's own lag: the loop gain is ``gain × (k_d + b)/k_p ÷ the
control period`` of the profile the engine plans for. A sampled loop fed a reading a period old
stays stable only up to a gain of the order of the servo's lag over that delay, so a stiff servo
(which barely trails) gets little feedback and a soft one much (``hulks`` 0.64 at 12 ms,
``simrobot`` 0.18 at 10 ms, for 0.15).
"""

from __future__ import annotations

import math

import numpy as np

from omnikick.kick.model import LegModel
from omnikick.kick.parameters import FootParams
from omnikick.kick.phases import Phase, PhaseTimeline
from omnikick.kick.planner import KickPlan, StandGeometry
from omnikick.kick.stages.yaw_lead import IN_THE_AIR, hip_yaw_lag_s, servo_lag_s
from omnikick.kinematics import tick
from omnikick.robot.nao import JOINT_INDEX, RobotModel
from omnikick.robot.servos import ServoProfile

HIP_YAW_PITCH = JOINT_INDEX["LHipYawPitch"]  # the one motor of both legs' HipYawPitch
#: The striking surfaces whose kicks get the feedback: the sole's front face, whose angled strikes turn the
#: hip yaw. Measured with it on every surface (``omnikick sweep --step 15``, ``datasheet``): the heel kicks went
#: 2.11–2.88 m and up to 5.1° off instead of 2.46–4.11 m and 3.9°, and a side kick's distance changed more with
#: the ball's spot (2 mm apart: 5.6 cm instead of 3.3 cm at −90°); side and heel kicks run as before it.
FED_SURFACES = frozenset({"front"})


def tracking_lags_s(robot: RobotModel, profile: ServoProfile) -> tuple[float, float]:
    """The damping lags ``(k_d + b) / k_p`` [s] of the HipYawPitch and the HipRoll servos under ``profile``."""
    return hip_yaw_lag_s(robot, profile), servo_lag_s(robot, profile, "LHipRoll")


class FootTracking:
    """The two feedbacks of the module docstring for one plan.

    Args:
        foot: the ``foot`` parameters (``hip_yaw_feedback``, ``strike_tracking``; 0 = off).
        model: the legs' tables (:class:`omnikick.kick.model.LegModel`), for their forward kinematics.
        stand: the stand pose in G (the support sole stays where it stood).

    """

    def __init__(self, foot: FootParams, model: LegModel, stand: StandGeometry, lags_s: tuple[float, float],
                 dt: float) -> None:
        self.gains = (foot.hip_yaw_feedback * lags_s[0] / dt, foot.strike_tracking * lags_s[1] / dt)
        self.yaw_gain, self.line_gain = self.gains  # of the plan configured (0 unless FED_SURFACES)
        self.model = model
        self.stand = stand
        self.blend_s = foot.return_blend_s
        self.across = np.zeros(2)  # unit vector across the strike's line in G
        self.moved = np.zeros(2)  # the strike's last move of the target [m]
        self.return_s = math.inf  # when the return begins [s]
        self.plan: KickPlan | None = None

    def configure(self, plan: KickPlan, timeline: PhaseTimeline) -> None:
        """Take the strike's line of ``plan`` (from its retraction point towards its end point) and its timeline."""
        along = np.asarray(plan.end_m[:2] - plan.retraction_m[:2], dtype=float)
        length = float(np.hypot(along[0], along[1]))
        self.across = np.zeros(2) if length == 0.0 else np.array([-along[1], along[0]]) / length
        self.moved = np.zeros(2)
        self.return_s = timeline.start_of(Phase.RETURN)
        self.yaw_gain, self.line_gain = self.gains if plan.surface in FED_SURFACES else (0.0, 0.0)
        self.plan = plan

    def lead_gain(self, phase: Phase) -> float:
        """The gain :meth:`hip_yaw` applies in ``phase`` (0: no offset) [-]."""
        return self.yaw_gain if self.yaw_gain > 0.0 and phase in IN_THE_AIR else 0.0

    def hip_yaw(self, phase: Phase, planned_rad: float, q_measured: np.ndarray) -> float:
        """The offset [rad] of the HipYawPitch command for its planned value ``planned_rad`` in ``phase``."""
        if self.yaw_gain <= 0.0 or phase not in IN_THE_AIR:
            return 0.0
        measured = float(q_measured[HIP_YAW_PITCH])
        return self.yaw_gain * (planned_rad - measured) if math.isfinite(measured) else 0.0

    def sole(self, phase: Phase, t_s: float, target: np.ndarray, q_measured: np.ndarray,
             q_planned: np.ndarray) -> np.ndarray:
        """The kick-sole target (3,) in G at kick time ``t_s`` (else ``target``).

        Moved across the strike's line in the strike, that move fading out in the return (the module docstring).
        """
        plan = self.plan
        if self.line_gain <= 0.0 or plan is None:
            return target
        if phase is Phase.RETURN:
            share = 1.0 - (t_s - self.return_s) / self.blend_s if self.blend_s > 0.0 else 0.0
            if share <= 0.0 or not self.moved.any():
                return target
            faded = np.array(target, dtype=float)
            faded[:2] += min(1.0, share) * self.moved
            return faded
        if phase is not Phase.KICK:
            return target
        measured = self.measured_sole(plan, q_measured, q_planned)
        off_line = float(self.across @ (target[:2] - measured[:2]))
        if not math.isfinite(off_line):
            return target
        self.moved = self.line_gain * off_line * self.across
        moved = np.array(target, dtype=float)
        moved[:2] += self.moved
        return moved

    def measured_sole(self, plan: KickPlan, q: np.ndarray, q_support: np.ndarray | None = None) -> np.ndarray:
        """The kick sole's position (3,) in G, the support sole at its stand spot.

        From the kick leg's joints in ``q`` (26,) and the support leg's in ``q_support`` (default ``q``):
        one compiled call (:func:`omnikick.kinematics.tick.kick_sole_in_ground`).
        """
        return measured_kick_sole(self.model, self.stand, plan, q, q_support)


def measured_kick_sole(model: LegModel, stand: StandGeometry, plan: KickPlan, q: np.ndarray,
                       q_support: np.ndarray | None = None) -> np.ndarray:
    """:meth:`FootTracking.measured_sole` for the legs' tables ``model`` and the stand ``stand`` (the landing's too)."""
    q = np.ascontiguousarray(q, dtype=float)
    out = np.empty(3)
    tick.kick_sole_in_ground(q, q if q_support is None else np.ascontiguousarray(q_support, dtype=float),
                             tick.LEFT if plan.kick_side == "left" else tick.RIGHT,
                             stand.sole_xyz[plan.support_side], model.packed, out)
    return out
