"""Robot parameter tables (the single source of the robot's numbers)."""

from omnikick.robot.nao import JOINT_INDEX, JOINT_NAMES, LEG_JOINTS, RobotModel, nao_h25

__all__ = ["JOINT_INDEX", "JOINT_NAMES", "LEG_JOINTS", "RobotModel", "nao_h25"]
