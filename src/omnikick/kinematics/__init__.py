"""Kinematics from the robot table: forward kinematics, CoM, analytic leg IK, CoM placement."""

from omnikick.kinematics.forward import Kinematics, LinkPoses, leg_angles
from omnikick.kinematics.leg_ik import LegIK, LegIKResult

__all__ = ["Kinematics", "LegIK", "LegIKResult", "LinkPoses", "leg_angles"]
