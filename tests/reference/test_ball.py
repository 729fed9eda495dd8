"""The ball's free-rolling deceleration is the calibrated SPL-carpet figure."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.sim.ball import (
    BALL_RADIUS_M,
    TARGET_ROLLING_DECELERATION_MPS2,
    measure_rolling_deceleration,
    roll_ball,
)
from omnikick.sim.simulation import Simulation


def test_rolling_deceleration_is_the_calibrated_value():
    a = measure_rolling_deceleration(1.0)
    print(f"\nball free-rolling deceleration: {a:.4f} m/s²")
    assert TARGET_ROLLING_DECELERATION_MPS2 == 0.35
    assert a == pytest.approx(TARGET_ROLLING_DECELERATION_MPS2, rel=0.15)


def test_rolling_deceleration_is_constant_over_speed():
    """Coulomb rolling resistance: the speed falls linearly, the same at slow and fast launches."""
    slow, fast = roll_ball(0.5), roll_ball(3.0)
    assert slow.deceleration_mps2 == pytest.approx(fast.deceleration_mps2, rel=0.05)
    line = np.polyval(np.polyfit(fast.times_s, fast.speeds_mps, 1), fast.times_s)
    assert np.max(np.abs(fast.speeds_mps - line)) < 0.02


def test_ball_rests_on_the_floor_at_the_requested_place():
    sim = Simulation(ball_xy=(0.2, -0.1))
    for _ in range(50):
        sim.step()
    truth = sim.truth()
    assert truth.ball_pos_m is not None
    np.testing.assert_allclose(truth.ball_pos_m[:2], (0.2, -0.1), atol=1e-3)
    assert truth.ball_pos_m[2] == pytest.approx(BALL_RADIUS_M, abs=1e-3)
    assert not truth.ball_foot_contact


def test_ball_rolled_at_the_foot_is_reported_as_foot_contact():
    sim = Simulation(ball_xy=(0.30, 0.055))  # in front of the left foot
    dof = int(sim.model.jnt_dofadr[sim.model.joint("ball").id])
    speed = 1.0
    sim.data.qvel[dof] = -speed                     # rolling towards the robot (−x) ...
    sim.data.qvel[dof + 4] = -speed / BALL_RADIUS_M  # ... without slipping
    touched = False
    for _ in range(50):
        sim.step()
        touched = touched or sim.truth().ball_foot_contact
    truth = sim.truth()
    assert touched
    assert truth.ball_pos_m is not None and truth.ball_pos_m[0] > sim.robot.sole.front_m  # it bounced off
