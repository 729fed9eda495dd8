"""The strike's time-optimal law against closed-form bang-bang motions, and its envelope on the robot's strike."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from omnikick.kick import KickEngine, KickRequest
from omnikick.kick.envelope import LegRatings, envelope_margins
from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.kick.timing import (
    PathDynamics,
    StrikeTiming,
    arrival_times,
    foot_pitch,
    path_accelerations,
    time_optimal,
)

INERTIA = 0.02  # [kg m²] of the test joint
STALL = 4.0  # [N m]
NO_LOAD = 6.0  # [rad/s]


def _one_joint(distance_rad: float, n: int = 2000) -> PathDynamics:
    """Joint 0 turns by ``distance_rad`` along s at constant inertia, no gravity; the other five stand still."""
    s = np.linspace(0.0, 1.0, n + 1)
    q = np.zeros((n + 1, 6))
    q[:, 0] = distance_rad * s
    q1 = np.zeros_like(q)
    q1[:, 0] = distance_rad
    a = INERTIA * q1
    zero = np.zeros_like(q)
    return PathDynamics(s, q, q1, a, zero, zero)


def _ratings(line: bool) -> LegRatings:
    return LegRatings(np.full(6, STALL), np.full(6, NO_LOAD), np.zeros(6), torque_speed_line=line)


def _duration(dyn: PathDynamics, ratings: LegRatings, margin: float) -> float:
    sdot = time_optimal(dyn, ratings, margin)
    assert sdot is not None
    return float(arrival_times(dyn.s, sdot)[-1])


@pytest.mark.parametrize("distance", [0.3, 3.0])
def test_a_flat_ceiling_gives_the_trapezoid_of_textbooks(distance: float) -> None:
    """A position servo: |τ| ≤ τ_s(1−m), |ω| ≤ ω₀(1−m). Rest to rest over D: a triangle 2√(D/A) if D < V²/A, else D/V + V/A."""
    margin = 0.1
    accel, speed = STALL * (1 - margin) / INERTIA, NO_LOAD * (1 - margin)
    expected = 2 * math.sqrt(distance / accel) if distance < speed**2 / accel else distance / speed + speed / accel
    assert _duration(_one_joint(distance), _ratings(line=False), margin) == pytest.approx(expected, rel=2e-3)


def test_a_dc_motor_accelerates_on_its_torque_speed_line_and_brakes_at_its_current_limit() -> None:
    """τ ≤ τ_s(k − ω/ω₀) driving (k = 1 − m), |τ| ≤ τ_s k braking: the closed form of an exponential run-up.

    Driving at full voltage, ω̇ = α (k − ω/ω₀) with α = τ_s/I: ω = k ω₀ (1 − e^{−t/t_m}), t_m = ω₀/α, and
    the angle run is θ(ω) = t_m (−ω − k ω₀ ln(1 − ω/(k ω₀))). Braking at α k stops in ω²/(2 α k). The
    switch speed ω* solves θ(ω*) + ω*²/(2αk) = D (brentq); the time is t(ω*) + ω*/(α k).
    """
    margin, distance = 0.1, 2.0
    k, alpha = 1 - margin, STALL / INERTIA
    t_m = NO_LOAD / alpha

    def run_up(w: float) -> float:
        return t_m * (-w - k * NO_LOAD * math.log(1 - w / (k * NO_LOAD)))

    w_star = brentq(lambda w: run_up(w) + w * w / (2 * alpha * k) - distance, 1e-9, k * NO_LOAD * (1 - 1e-12))
    expected = -t_m * math.log(1 - w_star / (k * NO_LOAD)) + w_star / (alpha * k)
    assert _duration(_one_joint(distance, n=4000), _ratings(line=True), margin) == pytest.approx(expected, rel=2e-3)


def test_the_run_up_integrates_like_an_ode_solver() -> None:
    """The forward profile's speed along the angle is the ODE ω dω/dθ = α(k − ω/ω₀) solved by scipy (a long path).

    The profile integrates ṡ² explicitly, s̈ taken at each interval's start: first order in the step, 1 % here.
    """
    margin, distance = 0.0, 20.0
    dyn = _one_joint(distance, n=4000)
    sdot = time_optimal(dyn, _ratings(line=True), margin)
    assert sdot is not None
    alpha = STALL / INERTIA
    theta = np.linspace(0.1, 5.0, 50)
    ode = solve_ivp(lambda th, w: [alpha * (1 - w[0] / NO_LOAD) / w[0]], (1e-6, 5.0), [math.sqrt(2 * alpha * 1e-6)],
                    t_eval=theta, rtol=1e-9, atol=1e-12)
    ours = np.interp(theta, dyn.s * distance, sdot * distance)
    np.testing.assert_allclose(ours, ode.y[0], rtol=1.5e-2)


@pytest.fixture(scope="module")
def strike() -> tuple[KickEngine, object]:
    params = with_overrides(default_parameters(), {"kick.timing": "envelope", "kick.foot_pitch": 0.5,
                                                   "limits.envelope_margin": 0.05})
    engine = KickEngine(params=params)
    return engine, engine.planner.plan(KickRequest(0.0))


def test_the_robots_strike_keeps_its_margin_and_is_tight(strike: tuple[KickEngine, object]) -> None:
    """On the forward kick's path: every joint within the margin; 2 % faster anywhere leaves it."""
    engine, plan = strike
    assert plan.timing is not None and not plan.timing.uniform
    assert plan.envelope.margin == pytest.approx(0.05, abs=2e-3)
    planner = engine.planner
    path = planner.strike_dynamics(plan)
    dyn, ratings = path.dynamics, path.ratings
    grid = np.linspace(0.0, 1.0, len(dyn.s))
    sdot = time_optimal(dyn, ratings, 0.05)
    assert sdot is not None
    tight = envelope_margins(dyn.speeds(sdot), dyn.torques(sdot, path_accelerations(grid, sdot)), ratings)
    assert tight.min() >= 0.05 - 2e-3
    faster = 1.02 * sdot
    assert envelope_margins(dyn.speeds(faster), dyn.torques(faster, path_accelerations(grid, faster)),
                            ratings).min() < 0.05


def test_the_time_optimal_strike_beats_the_cubics_stretched_to_the_same_margin(strike: tuple[KickEngine, object]) -> None:
    engine, plan = strike
    cubic = KickEngine(params=with_overrides(engine.params, {"kick.timing": "cubic"})).planner.plan(KickRequest(0.0))
    assert cubic.envelope is not None and cubic.envelope.margin >= 0.05
    assert plan.duration_s < cubic.duration_s


def test_the_foot_is_flat_at_the_ball_and_follows_a_fraction_of_the_shank() -> None:
    ankle = np.array([-1.0, -0.6, -0.2, 0.1, 0.3])
    pitch = foot_pitch(ankle, 2, 0.5)
    np.testing.assert_allclose(pitch, [0.4, 0.2, 0.0, -0.15, -0.25])
    np.testing.assert_allclose(ankle + pitch, -0.2 + 0.5 * (ankle + 0.2))  # the ankle runs half the way
    assert not foot_pitch(ankle, 2, 0.0).any()


def test_a_timing_maps_strike_time_to_the_cubics_time() -> None:
    s = np.linspace(0.0, 1.0, 11)
    cubic = StrikeTiming.of_cubics(0.3, s, np.zeros(11))
    assert cubic.spline_time(0.1234) == 0.1234 and cubic.duration_s == pytest.approx(0.3)
    t = 0.2 * np.sqrt(s)  # s = 25 t²: ds/dt = 50 t
    fast_start = StrikeTiming(s, t, np.linspace(0.1, -0.1, 11), 50.0 * t)
    assert fast_start.duration_s == pytest.approx(0.2)
    for tau in (0.03, 0.1, 0.17):  # the Hermite law is exact for a quadratic s(t) (its slopes given)
        assert fast_start.progress(tau) == pytest.approx(25.0 * tau * tau, abs=1e-12)
    assert fast_start.spline_time(0.2) == pytest.approx(0.2) and fast_start.spline_time(0.0) == 0.0
    assert fast_start.progress(-1.0) == 0.0 and fast_start.progress(1.0) == 1.0
    assert fast_start.start_pitch_rad == pytest.approx(0.1) and fast_start.end_pitch_rad == pytest.approx(-0.1)
    assert fast_start.pitch_at(0.1) == pytest.approx(0.1 - 0.2 * 0.25)  # pitch is linear in s here


def test_the_planned_strike_moves_the_foot_smoothly(strike: tuple[KickEngine, object]) -> None:
    """The strike's path speed ds/dt is continuous across the grid's points (no jump in the foot's velocity)."""
    _, plan = strike
    timing = plan.timing
    h = 1e-6
    inner = timing.t_s[1:-1]
    left = np.array([(timing.progress(t) - timing.progress(t - h)) / h for t in inner])
    right = np.array([(timing.progress(t + h) - timing.progress(t)) / h for t in inner])
    np.testing.assert_allclose(left, right, rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(left, timing.rate[1:-1], rtol=1e-3, atol=1e-3)
