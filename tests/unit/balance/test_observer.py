"""CoM Kalman filter on synthetic cart-table motions with seeded noise."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.balance.observer import ComKalmanFilter, ObserverNoise
from omnikick.balance.zmp import GRAVITY_MPS2
from omnikick.errors import ParameterError

DT_S = 0.01
COM_HEIGHT_M = 0.26
COM_NOISE_M = 0.002
ZMP_NOISE_M = 0.005
JERK_NOISE_MPS3 = 20.0


def _model() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cart-table matrices written out independently of the module."""
    a = np.array([[1.0, DT_S, DT_S**2 / 2.0], [0.0, 1.0, DT_S], [0.0, 0.0, 1.0]])
    b = np.array([DT_S**3 / 6.0, DT_S**2 / 2.0, DT_S])
    c = np.array([1.0, 0.0, -COM_HEIGHT_M / GRAVITY_MPS2])
    return a, b, c


def _commanded_jerk(k: int) -> np.ndarray:
    t = k * DT_S
    return np.array([30.0 * np.sin(2.0 * np.pi * 0.8 * t), 20.0 * np.cos(2.0 * np.pi * 0.5 * t)])


def _filter() -> ComKalmanFilter:
    return ComKalmanFilter(
        DT_S,
        COM_HEIGHT_M,
        GRAVITY_MPS2,
        ObserverNoise(com_m=COM_NOISE_M, zmp_m=ZMP_NOISE_M, jerk_mps3=JERK_NOISE_MPS3),
    )


def test_filtered_com_and_zmp_beat_the_raw_measurements() -> None:
    """Truth driven by the commanded jerk plus a disturbance of the filter's assumed size."""
    rng = np.random.default_rng(7)
    a, b, c = _model()
    kf = _filter()
    x = np.zeros((3, 2))
    com_err, zmp_err, raw_com_err, raw_zmp_err = [], [], [], []
    for k in range(1000):
        u = _commanded_jerk(k)
        x = a @ x + np.outer(b, u + rng.normal(0.0, JERK_NOISE_MPS3, 2))
        com_meas = x[0] + rng.normal(0.0, COM_NOISE_M, 2)
        zmp_meas = c @ x + rng.normal(0.0, ZMP_NOISE_M, 2)
        kf.predict(u)
        kf.update(com_meas, zmp_meas)
        if k >= 100:  # after the initial transient
            com_err.append(kf.com_xy - x[0])
            zmp_err.append(kf.zmp_xy - c @ x)
            raw_com_err.append(com_meas - x[0])
            raw_zmp_err.append(zmp_meas - c @ x)
    rms = lambda e: float(np.sqrt(np.mean(np.square(e))))  # noqa: E731
    assert rms(com_err) < 0.5 * rms(raw_com_err)
    assert rms(zmp_err) < 0.95 * rms(raw_zmp_err)
    assert rms(com_err) < 0.5 * COM_NOISE_M
    # The estimated velocity is good to a few cm/s although velocity is never measured.
    assert np.max(np.abs(kf.com_vel_xy - x[1])) < 0.05


def test_nan_measurements_are_skipped_and_the_state_stays_finite() -> None:
    rng = np.random.default_rng(3)
    a, b, c = _model()
    kf = _filter()
    x = np.zeros((3, 2))
    for k in range(400):
        u = _commanded_jerk(k)
        x = a @ x + np.outer(b, u)
        kf.predict(u)
        com_meas: np.ndarray | None = x[0] + rng.normal(0.0, COM_NOISE_M, 2)
        zmp_meas: np.ndarray | None = c @ x + rng.normal(0.0, ZMP_NOISE_M, 2)
        if k % 3 == 0:
            com_meas = np.array([np.nan, 0.0])
        if k % 5 == 0:
            zmp_meas = np.array([np.inf, -np.inf])
        if k % 7 == 0:
            zmp_meas = None
        kf.update(com_meas, zmp_meas)
        assert np.all(np.isfinite(kf.state))
        assert np.all(np.isfinite(kf.covariance))
    assert np.max(np.abs(kf.com_xy - x[0])) < 3.0 * COM_NOISE_M


def test_a_skipped_measurement_is_the_same_as_no_measurement() -> None:
    rng = np.random.default_rng(11)
    with_nan, with_none = _filter(), _filter()
    for kf in (with_nan, with_none):
        kf.reset((0.01, -0.02))
    for k in range(50):
        zmp = rng.normal(0.0, ZMP_NOISE_M, 2)
        for kf in (with_nan, with_none):
            kf.predict(_commanded_jerk(k))
        with_nan.update(np.array([0.0, np.nan]), zmp)
        with_none.update(None, zmp)
        np.testing.assert_array_equal(with_nan.state, with_none.state)
        np.testing.assert_array_equal(with_nan.covariance, with_none.covariance)
    before_state, before_cov = with_nan.state, with_nan.covariance
    with_nan.update(np.full(2, np.nan), np.full(2, np.nan))
    np.testing.assert_array_equal(with_nan.state, before_state)
    np.testing.assert_array_equal(with_nan.covariance, before_cov)


def test_without_measurements_it_follows_the_model() -> None:
    a, b, c = _model()
    kf = _filter()
    kf.reset((0.03, -0.01))
    x = np.array([[0.03, -0.01], [0.0, 0.0], [0.0, 0.0]])
    traces = [np.trace(kf.covariance)]
    for k in range(200):
        u = _commanded_jerk(k)
        x = a @ x + np.outer(b, u)
        kf.predict(u)
        kf.update(None, None)
        traces.append(np.trace(kf.covariance))
    np.testing.assert_allclose(kf.state, x, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(kf.zmp_xy, c @ x, rtol=1e-10, atol=1e-12)
    assert np.all(np.diff(traces) > 0.0)  # uncertainty only grows


def test_measurements_pull_a_wrong_initial_estimate_to_the_truth() -> None:
    kf = _filter()
    kf.reset((0.05, 0.05))  # 5 cm off in both axes
    truth = np.array([0.0, 0.0])
    for _ in range(100):
        kf.predict((0.0, 0.0))
        kf.update(truth, truth)
    np.testing.assert_allclose(kf.com_xy, truth, atol=1e-4)
    np.testing.assert_allclose(kf.zmp_xy, truth, atol=1e-4)


def test_invalid_construction_and_jerk_are_rejected() -> None:
    with pytest.raises(ParameterError) as info:
        ComKalmanFilter(DT_S, COM_HEIGHT_M, noise=ObserverNoise(zmp_m=0.0))
    assert info.value.field == "zmp_noise_m"
    with pytest.raises(ParameterError) as info:
        ComKalmanFilter(0.0, COM_HEIGHT_M)
    assert info.value.field == "dt_s"
    kf = _filter()
    with pytest.raises(ParameterError):
        kf.predict((np.nan, 0.0))
    with pytest.raises(ParameterError):
        kf.reset((np.inf, 0.0))
    assert np.all(kf.state == 0.0)
