"""Named postures of the robot (joint angles in JOINT_NAMES order)."""

from __future__ import annotations

import numpy as np

from omnikick.robot.nao import JOINT_INDEX, JOINT_NAMES

#: Arms hanging beside the body, as NAO frameworks hold them while kicking [rad].
ARMS_DOWN_RAD: dict[str, float] = {
    "LShoulderPitch": 1.45, "LShoulderRoll": 0.12, "LElbowYaw": -1.2, "LElbowRoll": -0.45, "LWristYaw": 0.0,
    "RShoulderPitch": 1.45, "RShoulderRoll": -0.12, "RElbowYaw": 1.2, "RElbowRoll": 0.45, "RWristYaw": 0.0,
}


def posture(angles: dict[str, float]) -> np.ndarray:
    """A (26,) joint vector from a name → angle dict; unnamed joints are 0, RHipYawPitch follows L."""
    q = np.zeros(len(JOINT_NAMES))
    for name, value in angles.items():
        q[JOINT_INDEX[name]] = value
    q[JOINT_INDEX["RHipYawPitch"]] = q[JOINT_INDEX["LHipYawPitch"]]
    return q


def bent_knee_stand(hip_pitch_rad: float = -0.43) -> np.ndarray:
    """Standing with knees bent and the torso upright: knee = −2·hip, ankle = hip (feet flat)."""
    legs: dict[str, float] = {}
    for p in ("L", "R"):
        legs[f"{p}HipPitch"] = hip_pitch_rad
        legs[f"{p}KneePitch"] = -2.0 * hip_pitch_rad
        legs[f"{p}AnklePitch"] = hip_pitch_rad
    return posture({**ARMS_DOWN_RAD, **legs})
