"""The sag compensation's integral and the stillness watch, against hand-computed sequences."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from omnikick.kick.parameters import default_parameters
from omnikick.kick.stages.sag import SagCompensation, integrate
from omnikick.kick.stages.stillness import Stillness
from omnikick.robot.nao import JOINT_INDEX, LEG_JOINTS


def test_sag_integrates_the_support_legs_error_only() -> None:
    """offset_k = Σ dt/τ · error, clipped at the maximum; the kick leg and the arms get nothing."""
    sag = SagCompensation(dt=0.01, time_constant_s=0.2, max_offset_rad=0.06, plausible_factor=2.0)
    meant = np.zeros(26)
    measured = np.zeros(26)
    knee, hip_roll = JOINT_INDEX["RKneePitch"], JOINT_INDEX["RHipRoll"]
    measured[knee] = -0.1  # sagged by 0.1 rad
    measured[JOINT_INDEX["LKneePitch"]] = -0.1  # the kick leg's lag: left alone
    measured[JOINT_INDEX["LShoulderPitch"]] = 0.5
    for k in range(1, 16):  # 0.005 rad a tick up to the 0.06 rad cap
        offsets = sag.step(meant, measured, "right")
        assert offsets[knee] == pytest.approx(min(k * 0.05 * 0.1, 0.06))
    assert offsets[hip_roll] == 0.0 and offsets[JOINT_INDEX["LKneePitch"]] == 0.0
    assert offsets[JOINT_INDEX["LShoulderPitch"]] == 0.0
    nan = measured.copy()
    nan[:] = np.nan  # the sensor guard's unusable angles: the offsets stay
    assert sag.step(meant, nan, "right")[knee] == pytest.approx(0.06)


def test_sag_drives_the_hip_yaw_pitch_motor_whichever_leg_supports() -> None:
    """One motor: its error and offset are LHipYawPitch's, also on the right foot."""
    sag = SagCompensation(dt=0.01, time_constant_s=0.1, max_offset_rad=0.2, plausible_factor=2.0)
    measured = np.zeros(26)
    measured[JOINT_INDEX["LHipYawPitch"]] = 0.02
    offsets = sag.step(np.zeros(26), measured, "right")
    assert offsets[JOINT_INDEX["LHipYawPitch"]] == pytest.approx(-0.002)
    assert offsets[JOINT_INDEX["RHipYawPitch"]] == 0.0
    assert "RHipYawPitch" in LEG_JOINTS["right"]


def test_a_joint_that_does_not_follow_is_not_integrated() -> None:
    """An error beyond twice the largest offset is no sag (a blocked or unpowered joint): no wind-up."""
    sag = SagCompensation(dt=0.01, time_constant_s=0.1, max_offset_rad=0.1, plausible_factor=2.0)
    measured = np.zeros(26)
    measured[JOINT_INDEX["RKneePitch"]] = 0.5
    measured[JOINT_INDEX["RHipRoll"]] = 0.15
    offsets = sag.step(np.zeros(26), measured, "right")
    assert offsets[JOINT_INDEX["RKneePitch"]] == 0.0
    assert offsets[JOINT_INDEX["RHipRoll"]] == pytest.approx(-0.015)


def test_the_compiled_integral_is_the_numpy_expression() -> None:
    """``integrate`` against the module doc's law in NumPy, on random errors (some implausible, some not finite)."""
    rng = np.random.default_rng(7)
    joints = np.array([JOINT_INDEX[n] for n in LEG_JOINTS["right"]])
    gain, max_offset, plausible = 0.02, 0.1, 0.2
    for trial in range(200):
        offsets = rng.uniform(-0.1, 0.1, 26)
        meant, measured = rng.normal(0.0, 0.15, 26), rng.normal(0.0, 0.15, 26)
        if trial % 10 == 0:
            measured[joints[trial % 6]] = np.nan
        error = meant[joints] - measured[joints]
        expected = offsets.copy()
        if np.all(np.isfinite(error)):
            error[np.abs(error) > plausible] = 0.0
            expected[joints] = np.clip(offsets[joints] + gain * error, -max_offset, max_offset)
        integrate(offsets, meant, measured, joints, (gain, max_offset, plausible))
        np.testing.assert_array_equal(offsets, expected)


def test_sag_off_is_zero() -> None:
    sag = SagCompensation(dt=0.01, time_constant_s=0.0, max_offset_rad=0.2, plausible_factor=2.0)
    assert not sag.step(np.zeros(26), np.full(26, 0.3), "left").any()


def _stillness(**balance: float) -> Stillness:
    b = dataclasses.replace(default_parameters().balance, **balance)
    return Stillness(b, dt=0.01)


def test_stillness_needs_both_conditions_in_a_row() -> None:
    """Done after still_for_s of CoM speed and ZMP error under their thresholds; a bad tick restarts the count."""
    watch = _stillness(still_com_speed_mps=0.02, still_zmp_error_m=0.01, still_for_s=0.05, still_wait_max_s=3.0)
    ref = np.zeros(2)
    slow, near, far = np.array([0.01, 0.0]), np.array([0.005, 0.0]), np.array([0.02, 0.0])
    results = [watch.step(slow, near, ref) for _ in range(4)]
    assert results == [False] * 4
    assert not watch.step(slow, far, ref)  # the ZMP is off: the count restarts
    assert not watch.step(np.array([0.03, 0.0]), near, ref)  # moving
    assert not watch.step(slow, None, ref)  # no measurement
    assert [watch.step(slow, near, ref) for _ in range(5)] == [False] * 4 + [True]
    assert watch.settled and not watch.waited_out
    assert watch.step(np.array([1.0, 1.0]), far, ref)  # once settled, settled


def test_stillness_gives_up_waiting_and_says_so() -> None:
    watch = _stillness(still_com_speed_mps=0.02, still_zmp_error_m=0.01, still_for_s=0.05, still_wait_max_s=0.1)
    rocking = [watch.step(np.array([0.1, 0.0]), np.zeros(2), np.zeros(2)) for _ in range(10)]
    assert rocking == [False] * 9 + [True] and watch.waited_out
