"""LoLA's orders and units ↔ the engine's (:mod:`omnikick.interface`).

* Joints: LoLA's 25 (:data:`~omnikick.lola.protocol.LOLA_JOINTS`) ↔ the engine's 26
  (:data:`omnikick.robot.nao.JOINT_NAMES`, NAOqi's Body order). LoLA has no
  RHipYawPitch: the one HipYawPitch motor is LHipYawPitch, whose reading is copied
  to both legs; on the way out the engine's LHipYawPitch is sent (the engine keeps
  the two equal). The hands come last in LoLA, after each wrist in the engine.
* FSRs: kilograms → newtons (× g), left foot then right, each FL, FR, RL, RR.
* Accelerometer: LoLA reads the negative of the specific force (z ≈ −9.81 upright);
  the engine's ``accel_mps2`` is the specific force (z ≈ +9.81 upright).
* Gyroscope: [roll, pitch, yaw] rates in the torso frame, as the engine's.
* ``Angles``: [torso roll, torso pitch] → ``torso_roll_pitch_rad``.
"""

from __future__ import annotations

import numpy as np

from omnikick.interface import SensorReadings
from omnikick.lola.protocol import LOLA_JOINTS, N_JOINTS, SensorPacket
from omnikick.robot.nao import JOINT_INDEX, JOINT_NAMES

#: For each LoLA joint, its index in the engine's 26.
ENGINE_INDEX_OF_LOLA: np.ndarray = np.array([JOINT_INDEX[name] for name in LOLA_JOINTS])
#: For each engine joint, the LoLA joint that reads it (RHipYawPitch → LHipYawPitch).
LOLA_INDEX_OF_ENGINE: np.ndarray = np.array(
    [LOLA_JOINTS.index("LHipYawPitch" if name == "RHipYawPitch" else name) for name in JOINT_NAMES])


def to_engine_joints(values_lola: np.ndarray) -> np.ndarray:
    """A (25,) LoLA joint array as the engine's (26,); RHipYawPitch gets LHipYawPitch's value."""
    values = np.asarray(values_lola, dtype=float)
    if values.shape != (N_JOINTS,):
        raise ValueError(f"a LoLA joint array has {N_JOINTS} values, got shape {values.shape}")
    return values[LOLA_INDEX_OF_ENGINE]


def to_lola_joints(values_engine: np.ndarray) -> np.ndarray:
    """An engine (26,) joint array as LoLA's (25,); the LHipYawPitch value drives the shared motor."""
    values = np.asarray(values_engine, dtype=float)
    if values.shape != (len(JOINT_NAMES),):
        raise ValueError(f"an engine joint array has {len(JOINT_NAMES)} values, got shape {values.shape}")
    return values[ENGINE_INDEX_OF_LOLA]


def sensor_readings(packet: SensorPacket, time_s: float, gravity_mps2: float = 9.81) -> SensorReadings:
    """The engine's :class:`SensorReadings` of one LoLA packet received at ``time_s`` [s]."""
    fsr_n = np.asarray(packet.fsr_kg, dtype=float) * gravity_mps2
    return SensorReadings(
        time_s=float(time_s),
        joint_positions_rad=to_engine_joints(packet.position_rad),
        fsr_left_n=fsr_n[:4].copy(),
        fsr_right_n=fsr_n[4:].copy(),
        gyro_radps=np.asarray(packet.gyroscope_radps, dtype=float).copy(),
        accel_mps2=-np.asarray(packet.accelerometer_raw_mps2, dtype=float),
        torso_roll_pitch_rad=np.asarray(packet.angles_rad, dtype=float).copy(),
    )


def fsr_kg(fsr_left_n: np.ndarray, fsr_right_n: np.ndarray, gravity_mps2: float = 9.81) -> np.ndarray:
    """The 8 LoLA FSR values [kg] of the engine's two (4,) arrays [N] (what a LoLA test double sends)."""
    return np.concatenate([np.asarray(fsr_left_n, dtype=float), np.asarray(fsr_right_n, dtype=float)]) / gravity_mps2


def lola_accelerometer(accel_mps2: np.ndarray) -> np.ndarray:
    """LoLA's raw accelerometer reading of a specific force (the sign flipped)."""
    return -np.asarray(accel_mps2, dtype=float)
