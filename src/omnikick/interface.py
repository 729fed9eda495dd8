"""The engine's tick input and output: one object in, one object out (STYLE §3).

Joint arrays are in :data:`omnikick.robot.nao.JOINT_NAMES` order, shape (26,);
RHipYawPitch always equals LHipYawPitch (one motor).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class SensorReadings:
    """What the robot reports at one control tick, as the real NAO does.

    Attributes:
        time_s: time since the start [s].
        joint_positions_rad: encoder angles, shape (26,) [rad].
        fsr_left_n, fsr_right_n: the 4 FSRs of each foot (FL, FR, RL, RR), shape (4,) [N], 0–25 N.
        gyro_radps: torso angular velocity in the torso frame, shape (3,) [rad/s].
        accel_mps2: torso proper acceleration in the torso frame, shape (3,) [m/s²].
        torso_roll_pitch_rad: torso tilt (roll, pitch) from the inertial unit, shape (2,) [rad].

    """

    time_s: float
    joint_positions_rad: np.ndarray
    fsr_left_n: np.ndarray = field(default_factory=lambda: np.zeros(4))
    fsr_right_n: np.ndarray = field(default_factory=lambda: np.zeros(4))
    gyro_radps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    accel_mps2: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 9.81]))
    torso_roll_pitch_rad: np.ndarray = field(default_factory=lambda: np.zeros(2))


@dataclass
class JointCommand:
    """What the engine asks of the servos at one control tick.

    Attributes:
        positions_rad: joint targets, shape (26,) [rad], always within joint and speed limits.
        stiffness: servo stiffness fraction per joint, shape (26,), 0..1.
        phase: name of the kick phase that produced this command.
        done: True once the kick has finished and the robot stands.

    """

    positions_rad: np.ndarray
    stiffness: np.ndarray
    phase: str
    done: bool = False
