"""The controller's model of the robot as the per-tick kernels take it: tables stacked per leg.

:class:`LegModel` gathers, once per engine, what the kernels of :mod:`omnikick.kinematics.tick`
need from the robot table: both legs' kinematic chains and masses (index 0 the left leg, 1 the
right one), their IK geometry and joint limits, the whole robot's joint and speed limits, the
FSR positions, and two work buffers for the legs' link frames.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from omnikick.kinematics.forward import Kinematics
from omnikick.kinematics.leg_ik import LegIK
from omnikick.robot.nao import JOINT_INDEX, RobotModel

HYP_LEFT = JOINT_INDEX["LHipYawPitch"]
HYP_RIGHT = JOINT_INDEX["RHipYawPitch"]


def pack(fields: dict[str, object]) -> np.ndarray:
    """One structured record (an array of shape (1,)) holding ``fields``: arrays of their shapes, floats, ints.

    The kernels take their constant tables so (one argument, whatever the number of fields;
    numba reads a record's field as an array of its shape).
    """
    layout = []
    for name, value in fields.items():
        array = np.asarray(value)
        layout.append((name, array.dtype.str, array.shape))
    record = np.zeros(1, dtype=_record_dtype(tuple(layout)))
    for name, value in fields.items():
        record[0][name] = value
    return record


@functools.lru_cache(maxsize=64)
def _record_dtype(layout: tuple[tuple[str, str, tuple[int, ...]], ...]) -> np.dtype:
    """One dtype object per record layout, so that a new plan's records reuse the last plan's.

    numba types a record array by its dtype object, slowly the first time it meets one.
    """
    return np.dtype(list(layout), align=True)


class LegModel(NamedTuple):
    """Both legs' tables (rows: left, right), the joint limits and the FSR positions; SI units."""

    joints: np.ndarray  # (2, 6) int: the legs' joint indices in JOINT_NAMES order
    offsets: np.ndarray  # (2, 6, 3) [m]: each joint's origin in its parent's frame
    k: np.ndarray  # (2, 6, 3, 3): the joint axes' cross-product matrices K
    k2: np.ndarray  # (2, 6, 3, 3): K²
    mass: np.ndarray  # (2, 6) [kg]: link masses
    com: np.ndarray  # (2, 6, 3) [m]: link CoMs in the link frames
    total_mass_kg: float
    foot_height_m: float  # ankle above the sole
    hips: np.ndarray  # (2, 3) [m]: hip centres in the torso frame
    l1: float  # thigh [m]
    l2: float  # tibia [m]
    min_reach_m: float  # shortest hip–ankle distance the knee allows
    max_reach_m: float  # longest (straight knee)
    leg_lower: np.ndarray  # (2, 6) [rad]: the legs' joint limits
    leg_upper: np.ndarray  # (2, 6) [rad]
    max_step: np.ndarray  # (26,) [rad]: the speed limits over one control period
    lower: np.ndarray  # (26,) [rad]: all joint limits
    upper: np.ndarray  # (26,) [rad]
    upper_joints: np.ndarray  # (14,) int: the arms' and head's joints
    hyp_left: int  # LHipYawPitch's index (RHipYawPitch follows it: one motor)
    hyp_right: int
    fsr: np.ndarray  # (2, 4, 3) [m]: FSR positions in the ankle frames (FL, FR, RL, RR)
    pos: np.ndarray  # (2, 6, 3): work buffer, the legs' link positions in the torso frame
    rot: np.ndarray  # (2, 6, 3, 3): work buffer, their rotations
    packed: np.ndarray  # all of the above as one record (:func:`pack`), for the kernels (its own work buffers)

    @classmethod
    def of(cls, robot: RobotModel, kin: Kinematics, ik: LegIK, dt: float) -> LegModel:
        """The tables of ``robot`` for a control period ``dt`` [s]."""
        joints, offsets, k, k2, mass, com, hips = kin.stacked_leg_tables()
        leg_lower, leg_upper = ik.stacked_limits()
        fsr = robot.fsr_in_ankle_m
        tables = cls(joints, offsets, k, k2, mass, com, kin.total_mass_kg, kin.foot_height_m, hips, ik.l1, ik.l2,
                     ik.min_reach_m, ik.max_reach_m, leg_lower, leg_upper, robot.max_speeds_radps * dt,
                     robot.lower_limits_rad, robot.upper_limits_rad,
                     np.setdiff1d(np.arange(len(robot.joints)), joints.ravel()), HYP_LEFT, HYP_RIGHT,
                     np.ascontiguousarray([fsr["left"], fsr["right"]]), np.zeros((2, 6, 3)), np.zeros((2, 6, 3, 3)),
                     np.zeros(1))
        return tables._replace(packed=pack({name: getattr(tables, name) for name in cls._fields[:-1]}))
