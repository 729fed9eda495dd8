"""Plausibility check of one tick's sensor readings, before the engine uses them.

Pure (numpy only, no simulator): :func:`guard_sensors` returns readings of the
shapes of :class:`~omnikick.interface.SensorReadings` in which every value a
working sensor cannot produce is replaced by NaN. The engine already treats NaN
as "no measurement" (the observer then runs on the model alone, and
:func:`~omnikick.balance.zmp.fsr_zmp` drops the sensor), so the guard turns
*implausible* readings into *missing* ones:

* an FSR at or above its range (the NAO's FSRs read 0–25 N, ``fsr_max_n``) means "at
  least the range": it is kept, at the range, and counted in
  :attr:`SensorGuard.saturated` (the engine's telemetry reports it); a slightly
  negative one (down to −:data:`FSR_NOISE_N`, an offset's noise) reads 0; one more
  negative than that, or not finite → that sensor NaN; an FSR array of the wrong
  shape → 4 NaNs;
* joint angles of the wrong shape, not finite, or more than
  :data:`JOINT_SLACK_RAD` outside a joint's limits → all 26 NaN (one bad encoder
  makes the leg's forward kinematics, and so the CoM measurement, meaningless);
* a gyrometer, accelerometer or tilt component beyond its sensor's range (the NAO
  V6's IMU: about ±500 °/s and ±2 g, :data:`GYRO_RANGE_RADPS`, :data:`ACCEL_RANGE_MPS2`,
  with :data:`RANGE_SLACK` for calibration; an angle beyond ±π), or not finite, or of the
  wrong shape → NaN. A reading at the rail is kept: a saturated sensor still says "at least".
"""

from __future__ import annotations

import math

import numpy as np

from omnikick._jit import jit
from omnikick.interface import SensorReadings
from omnikick.robot.nao import RobotModel

#: Slack beyond a joint's limits that an encoder reading may show (servo overshoot, calibration) [rad].
JOINT_SLACK_RAD = 0.1
#: The NAO V6 IMU's ranges (reference/nao/nao_parameters.md: "~500 °/s", "~2 g") [rad/s], [m/s²], and the
#: factor beyond them that a reading may show (per-robot scale calibration differs by a few per cent).
GYRO_RANGE_RADPS = math.radians(500.0)
ACCEL_RANGE_MPS2 = 2.0 * 9.81
RANGE_SLACK = 1.5
#: The torso angles' range [rad].
TILT_RANGE_RAD = math.pi
#: How far below 0 an FSR may read from its offset's noise and still mean "unloaded" [N].
FSR_NOISE_N = 1.0


def _vector(value: object, size: int) -> np.ndarray:
    """``value`` as a float array of shape (size,), or NaNs if it has another shape or is not numeric."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return np.full(size, np.nan)
    if array.shape != (size,):
        return np.full(size, np.nan)
    return array.copy()


class SensorGuard:
    """:func:`guard_sensors` with the robot's limits read once (the engine calls it every tick)."""

    def __init__(self, robot: RobotModel) -> None:
        self.lower = robot.lower_limits_rad - JOINT_SLACK_RAD
        self.upper = robot.upper_limits_rad + JOINT_SLACK_RAD
        self.fsr_max_n = robot.fsr_max_n
        self.joint_range = np.ascontiguousarray([self.lower, self.upper])  # (2, 26): lower, upper [rad]
        #: (4,): the largest plausible FSR [N], |gyro| [rad/s], |accel| [m/s²], |tilt| [rad]
        self.ranges = np.array([robot.fsr_max_n, RANGE_SLACK * GYRO_RANGE_RADPS, RANGE_SLACK * ACCEL_RANGE_MPS2,
                                TILT_RANGE_RAD])
        #: How many of the 8 FSRs read at or above their range at the last call (kept, at the range).
        self.saturated = 0
        self._shapes = (self.lower.shape, (4,), (4,), (3,), (3,), (2,))

    def __call__(self, sensors: SensorReadings) -> SensorReadings:
        # the usual case, checked cheaply (one compiled call, which also counts the saturated FSRs): the readings
        # pass through
        saturated = self._plausible(sensors)
        if saturated < 0:
            out = _guard(sensors, self.lower, self.upper, self.ranges)
            # float64 (4,) FSR arrays, the guard's own
            saturated = _at_or_above(out.fsr_left_n, out.fsr_right_n, self.fsr_max_n)
        else:
            out = sensors
        self.saturated = saturated
        return out

    def _plausible(self, s: SensorReadings) -> int:
        """How many FSRs read at or above their range if the readings are plausible, else -1."""
        arrays = (s.joint_positions_rad, s.fsr_left_n, s.fsr_right_n, s.gyro_radps, s.accel_mps2,
                  s.torso_roll_pitch_rad)
        for a, shape in zip(arrays, self._shapes, strict=True):
            # the native float64 dtype object itself: any other (a byte-swapped one too) takes the slow path
            if type(a) is not np.ndarray or a.shape != shape or a.dtype is not _FLOAT64:
                return -1
        if not (isinstance(s.time_s, int | float) and math.isfinite(s.time_s)):
            return -1
        return int(_plausible_saturated(s.joint_positions_rad, self.joint_range, (s.fsr_left_n, s.fsr_right_n),
                                        self.ranges, s.gyro_radps, s.accel_mps2, s.torso_roll_pitch_rad))


_FLOAT64 = np.dtype(np.float64)


@jit
def _at_or_above(left: np.ndarray, right: np.ndarray, limit: float) -> int:
    """How many of both feet's FSR readings are at or above ``limit`` (NaN is not)."""
    count = 0
    for i in range(left.shape[0]):
        if left[i] >= limit:
            count += 1
    for i in range(right.shape[0]):
        if right[i] >= limit:
            count += 1
    return count


@jit
def _within(v: np.ndarray, lower: float, upper: float) -> bool:
    for i in range(v.shape[0]):
        if not (v[i] >= lower and v[i] <= upper):
            return False
    return True


@jit
def _plausible_values(q: np.ndarray, joint_range: np.ndarray, fsr_left: np.ndarray, fsr_right: np.ndarray,
                      ranges: np.ndarray, gyro: np.ndarray, accel: np.ndarray, tilt: np.ndarray) -> bool:
    """Whether the readings are plausible (NaN fails every test).

    Joints within ``joint_range`` (2, n) (lower, upper), both feet's FSRs within ``[0, ranges[0]]``,
    each gyrometer, accelerometer and tilt component within ``±ranges[1]``, ``±ranges[2]``, ``±ranges[3]``.
    """
    lower, upper = joint_range[0], joint_range[1]
    for i in range(q.shape[0]):
        if not (q[i] >= lower[i] and q[i] <= upper[i]):
            return False
    return (_within(fsr_left, 0.0, ranges[0]) and _within(fsr_right, 0.0, ranges[0])
            and _within(gyro, -ranges[1], ranges[1]) and _within(accel, -ranges[2], ranges[2])
            and _within(tilt, -ranges[3], ranges[3]))


@jit
def _plausible_saturated(q: np.ndarray, joint_range: np.ndarray, fsr: tuple[np.ndarray, np.ndarray],
                         ranges: np.ndarray, gyro: np.ndarray, accel: np.ndarray, tilt: np.ndarray) -> int:
    """:func:`_at_or_above` of both feet's FSRs (``fsr``) if :func:`_plausible_values`, else -1."""
    if not _plausible_values(q, joint_range, fsr[0], fsr[1], ranges, gyro, accel, tilt):
        return -1
    return _at_or_above(fsr[0], fsr[1], ranges[0])


def guard_sensors(sensors: SensorReadings, robot: RobotModel) -> SensorReadings:
    """``sensors`` with implausible values replaced by NaN (see the module docstring); the input is not changed."""
    return SensorGuard(robot)(sensors)


def _guard(sensors: SensorReadings, lower: np.ndarray, upper: np.ndarray, ranges: np.ndarray) -> SensorReadings:
    q = _vector(sensors.joint_positions_rad, len(lower))
    if not (np.all(np.isfinite(q)) and np.all(q >= lower) and np.all(q <= upper)):
        q[:] = np.nan
    fsr = []
    for reading in (sensors.fsr_left_n, sensors.fsr_right_n):
        f = _vector(reading, 4)
        with np.errstate(invalid="ignore"):
            f[~(np.isfinite(f) & (f >= -FSR_NOISE_N))] = np.nan
            f[f < 0.0] = 0.0  # an offset's noise: unloaded
            f[f > ranges[0]] = ranges[0]  # saturated: at least the range
        fsr.append(f)
    time_s = float(sensors.time_s) if isinstance(sensors.time_s, int | float) else math.nan
    return SensorReadings(
        time_s=time_s,
        joint_positions_rad=q,
        fsr_left_n=fsr[0],
        fsr_right_n=fsr[1],
        gyro_radps=_within_or_nan(_vector(sensors.gyro_radps, 3), ranges[1]),
        accel_mps2=_within_or_nan(_vector(sensors.accel_mps2, 3), ranges[2]),
        torso_roll_pitch_rad=_within_or_nan(_vector(sensors.torso_roll_pitch_rad, 2), ranges[3]),
    )


def _within_or_nan(v: np.ndarray, limit: float) -> np.ndarray:
    """``v`` with every component that is not finite or beyond ``±limit`` replaced by NaN."""
    with np.errstate(invalid="ignore"):
        v[~(np.abs(v) <= limit)] = np.nan
    return v
