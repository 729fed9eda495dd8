"""ZMP from FSR forces (paper eq. 5) and from the cart-table model (paper eq. 7)."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.balance.zmp import GRAVITY_MPS2, cart_table_zmp, fsr_zmp
from omnikick.errors import ParameterError

# A NAO-like sole: four sensors at the corners of a 10 cm × 5 cm rectangle.
SOLE_FSR_M = np.array([[0.07, 0.03, 0.0], [0.07, -0.02, 0.0], [-0.03, 0.03, 0.0], [-0.03, -0.02, 0.0]])


def test_fsr_zmp_hand_computed() -> None:
    # Σf = 10 N; x = (0.07·(4+1) − 0.03·(3+2)) / 10 = 0.02; y = (0.03·(4+3) − 0.02·(1+2)) / 10 = 0.015
    zmp = fsr_zmp(SOLE_FSR_M, [4.0, 1.0, 3.0, 2.0])
    assert zmp is not None
    np.testing.assert_allclose(zmp, [0.02, 0.015], rtol=1e-12)


def test_fsr_zmp_has_zero_moment_about_it() -> None:
    """Rigid-body balance: the vertical forces exert no horizontal moment about the ZMP."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        points = np.column_stack([rng.uniform(-0.1, 0.1, 8), rng.uniform(-0.15, 0.15, 8), np.zeros(8)])
        forces = rng.uniform(0.0, 30.0, 8)
        zmp = fsr_zmp(points, forces)
        assert zmp is not None
        lever = points - np.array([zmp[0], zmp[1], 0.0])
        force_vectors = np.column_stack([np.zeros(8), np.zeros(8), forces])
        moment = np.cross(lever, force_vectors).sum(axis=0)
        np.testing.assert_allclose(moment[:2], 0.0, atol=1e-12 * forces.sum())


def test_fsr_zmp_of_two_feet_and_2d_points() -> None:
    left = SOLE_FSR_M + (0.0, 0.05, 0.0)
    right = SOLE_FSR_M + (0.0, -0.05, 0.0)
    points = np.vstack([left, right])[:, :2]
    zmp = fsr_zmp(points, np.r_[np.full(4, 3.0), np.full(4, 1.0)])
    assert zmp is not None
    # The centroid of each sole is (0.02, 0.005) ± 5 cm in y; weights 3:1 → y = 0.005 + 0.05·(3 − 1)/4.
    np.testing.assert_allclose(zmp, [0.02, 0.03], rtol=1e-12)


def test_fsr_zmp_ignores_dead_sensors_and_clips_pull() -> None:
    zmp = fsr_zmp(SOLE_FSR_M, [4.0, np.nan, 3.0, -2.0])
    assert zmp is not None
    np.testing.assert_allclose(zmp, [(0.07 * 4 - 0.03 * 3) / 7, 0.03], rtol=1e-12)
    points = SOLE_FSR_M.copy()
    points[0, 0] = np.inf
    zmp = fsr_zmp(points, [100.0, 1.0, 1.0, 0.0])
    assert zmp is not None
    np.testing.assert_allclose(zmp, [0.02, 0.005], rtol=1e-12)


def test_fsr_zmp_is_none_in_the_air() -> None:
    assert fsr_zmp(SOLE_FSR_M, [0.2, 0.2, 0.2, 0.2]) is None
    assert fsr_zmp(SOLE_FSR_M, [np.nan] * 4) is None
    assert fsr_zmp(SOLE_FSR_M, [0.2, 0.2, 0.2, 0.2], min_total_n=0.5) is not None


def test_fsr_zmp_rejects_bad_shapes() -> None:
    with pytest.raises(ParameterError) as info:
        fsr_zmp(SOLE_FSR_M, [1.0, 2.0])
    assert info.value.field == "forces_n"
    with pytest.raises(ParameterError) as info:
        fsr_zmp(np.zeros((4, 4)), np.ones(4))
    assert info.value.field == "points_m"
    with pytest.raises(ParameterError) as info:
        fsr_zmp(SOLE_FSR_M, np.ones(4), min_total_n=0.0)
    assert info.value.field == "min_total_n"


def test_cart_table_zmp_of_a_sinusoid() -> None:
    """With c = a sin ωt and c̈ = −a ω² sin ωt, p = a (1 + z_c ω² / g) sin ωt."""
    z_c, amp, omega = 0.26, 0.03, 2.0 * np.pi * 1.5
    t = np.linspace(0.0, 2.0, 401)
    com = np.column_stack([amp * np.sin(omega * t), 0.5 * amp * np.cos(omega * t)])
    acc = -(omega**2) * com
    zmp = cart_table_zmp(com, acc, z_c, GRAVITY_MPS2)
    gain = 1.0 + z_c * omega**2 / GRAVITY_MPS2
    np.testing.assert_allclose(zmp, gain * com, rtol=1e-12, atol=1e-15)
    assert zmp.shape == com.shape


def test_cart_table_zmp_matches_point_mass_moment_balance() -> None:
    """A point mass at height z_c: gravity and inertia have no moment about the ZMP."""
    rng = np.random.default_rng(2)
    mass_kg, z_c = 5.2, 0.26
    com = rng.uniform(-0.05, 0.05, (20, 2))
    acc = rng.uniform(-2.0, 2.0, (20, 2))
    zmp = cart_table_zmp(com, acc, z_c)
    for c_xy, a_xy, p_xy in zip(com, acc, zmp, strict=True):
        lever = np.array([c_xy[0] - p_xy[0], c_xy[1] - p_xy[1], z_c])
        # The ground must supply m (c̈ − g): net force of gravity minus the inertial force.
        load = mass_kg * np.array([-a_xy[0], -a_xy[1], -GRAVITY_MPS2])
        moment = np.cross(lever, load)
        np.testing.assert_allclose(moment[:2], 0.0, atol=1e-12)


def test_cart_table_zmp_rejects_bad_height() -> None:
    with pytest.raises(ParameterError) as info:
        cart_table_zmp([0.0, 0.0], [0.0, 0.0], 0.0)
    assert info.value.field == "com_height_m"
