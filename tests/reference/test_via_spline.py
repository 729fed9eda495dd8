"""The via-point trajectory against its defining constraints (DESIGN §3.4) and independent references."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.errors import ParameterError
from omnikick.trajectory import ViaPointTrajectory, lowest_point

RNG_SEED = 20240611
FD_STEP_S = 1e-5  # central-difference step [s]


def _cubic(coefficients: np.ndarray, s: float) -> np.ndarray:
    """Evaluate (3, 4) coefficient rows directly, as an independent reference for the class's Horner code."""
    c0, c1, c2, c3 = coefficients.T
    return c0 + c1 * s + c2 * s**2 + c3 * s**3


def _cubic_velocity(coefficients: np.ndarray, s: float) -> np.ndarray:
    return (_cubic(coefficients, s + FD_STEP_S) - _cubic(coefficients, s - FD_STEP_S)) / (2 * FD_STEP_S)


def _cubic_acceleration(coefficients: np.ndarray, s: float) -> np.ndarray:
    h = 1e-4
    return (_cubic(coefficients, s + h) - 2 * _cubic(coefficients, s) + _cubic(coefficients, s - h)) / h**2


def _random_trajectories(count: int = 20) -> list[ViaPointTrajectory]:
    rng = np.random.default_rng(RNG_SEED)
    trajectories = []
    for _ in range(count):
        duration_s = rng.uniform(0.1, 2.0)
        trajectories.append(
            ViaPointTrajectory.from_via(
                rng.uniform(-0.2, 0.2, 3),
                rng.uniform(-0.2, 0.2, 3),
                rng.uniform(-0.2, 0.2, 3),
                duration_s,
                rng.uniform(0.1, 0.9) * duration_s,
            )
        )
    return trajectories


@pytest.mark.parametrize("trajectory", _random_trajectories())
def test_eight_constraints_per_axis(trajectory: ViaPointTrajectory) -> None:
    tv, t2 = trajectory.via_time_s, trajectory.duration_s - trajectory.via_time_s
    seg1, seg2 = trajectory.seg1, trajectory.seg2
    tol = 1e-9
    # Positions: α1(0) = p0, α1(t_v) = p_v = α2(0), α2(t_2) = p_f.
    np.testing.assert_allclose(_cubic(seg1, 0.0), trajectory.p0, atol=tol)
    np.testing.assert_allclose(_cubic(seg1, tv), trajectory.pv, atol=tol)
    np.testing.assert_allclose(_cubic(seg2, 0.0), trajectory.pv, atol=tol)
    np.testing.assert_allclose(_cubic(seg2, t2), trajectory.pf, atol=tol)
    # Velocity zero at both ends: central differences of the polynomials (defined beyond their interval).
    speed_scale = max(np.abs(trajectory.pv - trajectory.p0).max() / tv, np.abs(trajectory.pf - trajectory.pv).max() / t2)
    np.testing.assert_allclose(_cubic_velocity(seg1, 0.0), 0.0, atol=1e-6 * speed_scale)
    np.testing.assert_allclose(_cubic_velocity(seg2, t2), 0.0, atol=1e-6 * speed_scale)
    # C¹ and C² at the via-point.
    v1, v2 = _cubic_velocity(seg1, tv), _cubic_velocity(seg2, 0.0)
    np.testing.assert_allclose(v1, v2, atol=1e-6 * max(1.0, np.abs(v1).max()))
    a1, a2 = _cubic_acceleration(seg1, tv), _cubic_acceleration(seg2, 0.0)
    np.testing.assert_allclose(a1, a2, rtol=1e-4, atol=1e-4 * max(1.0, np.abs(a1).max()))


@pytest.mark.parametrize("trajectory", _random_trajectories(5))
def test_public_evaluation_matches_the_constraints_and_finite_differences(trajectory: ViaPointTrajectory) -> None:
    T, tv = trajectory.duration_s, trajectory.via_time_s
    np.testing.assert_allclose(trajectory.position(0.0), trajectory.p0, atol=1e-12)
    np.testing.assert_allclose(trajectory.position(tv), trajectory.pv, atol=1e-12)
    np.testing.assert_allclose(trajectory.position(T), trajectory.pf, atol=1e-12)
    np.testing.assert_allclose(trajectory.velocity(0.0), 0.0, atol=1e-12)
    np.testing.assert_allclose(trajectory.velocity(T), 0.0, atol=1e-9)
    # The via-point approached from both sides: positions, velocities and accelerations agree.
    eps = 1e-9
    for method in (trajectory.position, trajectory.velocity, trajectory.acceleration):
        np.testing.assert_allclose(method(tv - eps), method(tv + eps), atol=1e-5)
    # Analytic derivatives against central differences of the public position, away from the ends.
    for t in np.linspace(0.05 * T, 0.95 * T, 9):
        fd_velocity = (trajectory.position(t + FD_STEP_S) - trajectory.position(t - FD_STEP_S)) / (2 * FD_STEP_S)
        np.testing.assert_allclose(trajectory.velocity(t), fd_velocity, rtol=1e-6, atol=1e-7)
        fd_acceleration = (trajectory.velocity(t + FD_STEP_S) - trajectory.velocity(t - FD_STEP_S)) / (2 * FD_STEP_S)
        np.testing.assert_allclose(trajectory.acceleration(t), fd_acceleration, rtol=1e-5, atol=1e-5)


def test_via_fraction_construction() -> None:
    p0, pf = np.array([-0.10, 0.02, 0.04]), np.array([0.15, -0.03, 0.06])
    fractions = np.array([0.3, 0.6, 0.9])
    trajectory = ViaPointTrajectory.from_fractions(p0, pf, duration_s=1.18, percent=0.4, via_fractions=fractions)
    expected_pv = np.array([-0.10 + 0.3 * 0.25, 0.02 + 0.6 * -0.05, 0.04 + 0.9 * 0.02])
    np.testing.assert_allclose(trajectory.pv, expected_pv, atol=1e-15)
    assert trajectory.via_time_s == pytest.approx(0.4 * 1.18)
    np.testing.assert_allclose(trajectory.position(0.4 * 1.18), expected_pv, atol=1e-12)


def test_clamping_outside_the_time_interval() -> None:
    trajectory = _random_trajectories(1)[0]
    np.testing.assert_array_equal(trajectory.position(-1.0), trajectory.position(0.0))
    np.testing.assert_array_equal(trajectory.position(trajectory.duration_s + 5.0), trajectory.position(trajectory.duration_s))
    np.testing.assert_array_equal(trajectory.velocity(-1.0), np.zeros(3))


def test_vectorised_and_scalar_evaluation_agree() -> None:
    trajectory = _random_trajectories(1)[0]
    times = np.concatenate([[-0.5, 0.0, trajectory.via_time_s], np.linspace(0, trajectory.duration_s, 57), [9.0]])
    for method in (trajectory.position, trajectory.velocity, trajectory.acceleration):
        vectorised = method(times)
        assert vectorised.shape == (times.size, 3)
        scalar = np.array([method(float(t)) for t in times])
        np.testing.assert_allclose(vectorised, scalar, rtol=0, atol=1e-15)
        np.testing.assert_array_equal(method(np.float64(times[3])), scalar[3])
    sample_times, positions = trajectory.sample(11)
    np.testing.assert_allclose(sample_times, np.linspace(0, trajectory.duration_s, 11))
    np.testing.assert_allclose(positions, trajectory.position(sample_times))


def test_lowest_point_detects_a_dip_below_the_floor() -> None:
    # Start and end above the floor, the via-point below it: the path must be reported as going through the floor.
    dipping = ViaPointTrajectory.from_via([0.0, 0.0, 0.01], [0.05, 0.0, -0.005], [0.1, 0.0, 0.02], 0.3, 0.15)
    t_low, z_low = lowest_point(dipping)
    assert z_low < -0.005  # the cubics overshoot below the via-point itself
    assert dipping.min_height_m(floor_z_m=0.0) == pytest.approx(z_low)
    # Agrees with a dense sampling and lies at the sampled minimum.
    times, positions = dipping.sample(20001)
    assert z_low <= positions[:, 2].min() + 1e-12
    assert z_low == pytest.approx(positions[:, 2].min(), abs=1e-9)
    assert t_low == pytest.approx(times[np.argmin(positions[:, 2])], abs=1e-4)


def test_lowest_point_of_a_path_above_the_floor() -> None:
    trajectory = ViaPointTrajectory.from_fractions([-0.1, 0.0, 0.045], [0.15, 0.0, 0.045], 0.3, 0.5, [0.5, 0.5, 0.5])
    assert trajectory.min_height_m() == pytest.approx(0.045, abs=1e-12)
    assert trajectory.min_height_m(floor_z_m=0.05) == pytest.approx(-0.005, abs=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"percent": 0.0}, "percent"),
        ({"percent": 1.0}, "percent"),
        ({"duration_s": 0.0}, "duration_s"),
        ({"duration_s": -1.0}, "duration_s"),
        ({"via_fractions": [0.5, 0.5]}, "via_fractions"),
        ({"p0": [0.0, np.nan, 0.0]}, "p0"),
    ],
)
def test_invalid_inputs_are_rejected_with_the_field_named(kwargs: dict[str, object], field: str) -> None:
    arguments: dict[str, object] = {
        "p0": [0.0, 0.0, 0.05], "pf": [0.1, 0.0, 0.05], "duration_s": 0.3, "percent": 0.5, "via_fractions": [0.5] * 3,
    }
    arguments.update(kwargs)
    with pytest.raises(ParameterError, match=field) as error:
        ViaPointTrajectory.from_fractions(**arguments)  # type: ignore[arg-type]
    assert error.value.field == field


def test_via_time_must_lie_inside_the_duration() -> None:
    with pytest.raises(ParameterError, match="via_time_s"):
        ViaPointTrajectory.from_via([0, 0, 0], [0, 0, 0], [0, 0, 0], 0.3, 0.3)
