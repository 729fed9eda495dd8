"""Preview control: gains against independent references, and closed-loop behaviour."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from omnikick.balance.preview import DEFAULT_PREVIEW_STEPS, PreviewController, preview_gains
from omnikick.balance.zmp import GRAVITY_MPS2
from omnikick.errors import ParameterError

DT_S = 0.01
COM_HEIGHT_M = 0.26
STEP_M = 0.05


def _model() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cart-table matrices written out again here, not taken from the module."""
    a = np.array([[1.0, DT_S, DT_S**2 / 2.0], [0.0, 1.0, DT_S], [0.0, 0.0, 1.0]])
    b = np.array([DT_S**3 / 6.0, DT_S**2 / 2.0, DT_S])
    c = np.array([1.0, 0.0, -COM_HEIGHT_M / GRAVITY_MPS2])
    return a, b, c


def _riccati_by_iteration(q: float, r: float) -> np.ndarray:
    """Iterate P ← AᵀPA + CᵀQC − AᵀPb (R + bᵀPb)⁻¹ bᵀPA to a fixed point (no scipy)."""
    a, b, c = _model()
    p = q * np.outer(c, c)
    for _ in range(200_000):
        pb = p @ b
        p_next = a.T @ p @ a + q * np.outer(c, c) - np.outer(a.T @ pb, a.T @ pb) / (r + b @ pb)
        if np.max(np.abs(p_next - p)) <= 1e-13 * np.max(np.abs(p_next)):
            return p_next
        p = p_next
    raise AssertionError("Riccati iteration did not converge")


def _simulate_step(n_preview: int, ticks: int = 1500, step_tick: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Closed loop with a previewed 5 cm step in x at ``step_tick``; returns (ZMP (T, 2), CoM (T, 2))."""
    gains = preview_gains(DT_S, COM_HEIGHT_M, n_preview=n_preview)
    controller = PreviewController(gains)
    ref = np.zeros((ticks + n_preview + 1, 2))
    ref[step_tick:, 0] = STEP_M
    zmp = np.empty((ticks, 2))
    com = np.empty((ticks, 2))
    for k in range(ticks):
        zmp[k] = controller.zmp_xy
        com[k] = controller.com_xy
        controller.step(ref[k + 1 : k + 1 + n_preview])
    return zmp, com


def test_riccati_solution_and_feedback_match_hand_iteration() -> None:
    gains = preview_gains(DT_S, COM_HEIGHT_M, q=1.0, r=1e-6)
    a, b, _ = _model()
    p = _riccati_by_iteration(1.0, 1e-6)
    k = (b @ p @ a) / (1e-6 + b @ p @ b)
    np.testing.assert_allclose(gains.P, p, rtol=1e-6)
    np.testing.assert_allclose(gains.K, k, rtol=1e-6)
    np.testing.assert_allclose(gains.A, a, rtol=0, atol=0)
    np.testing.assert_allclose(gains.b, b, rtol=0, atol=0)


def test_preview_gains_match_augmented_lqr() -> None:
    """f_i are the LQR gains on the previewed reference of the state augmented with the reference queue.

    Augmented state z_k = [x_k, p_ref(k), …, p_ref(k+M)], the queue shifting by one per tick
    with zero entering at the end; cost Q (C x_k − p_ref(k))² + R u². The optimal u_k is
    −K x_k + Σ_{i=1..M} f_i p_ref(k+i), so the gain on queue entry i is −f_i.
    """
    m = 40
    q, r = 1.0, 1e-6
    a, b, c = _model()
    n = 3 + m + 1
    a_aug = np.zeros((n, n))
    a_aug[:3, :3] = a
    a_aug[3 : n - 1, 4:n] = np.eye(m)
    b_aug = np.zeros((n, 1))
    b_aug[:3, 0] = b
    e = np.zeros(n)
    e[:3] = c
    e[3] = -1.0
    p_aug = scipy.linalg.solve_discrete_are(a_aug, b_aug, q * np.outer(e, e), np.array([[r]]))
    gain_aug = np.linalg.solve(r + b_aug.T @ p_aug @ b_aug, b_aug.T @ p_aug @ a_aug)[0]
    gains = preview_gains(DT_S, COM_HEIGHT_M, q=q, r=r, n_preview=m)
    np.testing.assert_allclose(gains.K, gain_aug[:3], rtol=1e-5)
    assert abs(gain_aug[3]) < 1e-6 * abs(gain_aug[4])  # u_k cannot change p_k, so p_ref(k) has no gain
    np.testing.assert_allclose(gains.f, -gain_aug[4:], rtol=1e-5, atol=1e-6 * np.max(np.abs(gains.f)))


def test_preview_gains_match_power_recursion_and_do_not_depend_on_horizon() -> None:
    a, b, c = _model()
    gains = preview_gains(DT_S, COM_HEIGHT_M)
    p = _riccati_by_iteration(1.0, 1e-6)
    s = 1e-6 + b @ p @ b
    k = (b @ p @ a) / s
    a_cl_t = (a - np.outer(b, k)).T
    power = np.eye(3)
    expected = []
    for _ in range(DEFAULT_PREVIEW_STEPS):
        expected.append(b @ power @ c / s)
        power = power @ a_cl_t
    np.testing.assert_allclose(gains.f, expected, rtol=1e-6, atol=1e-9 * np.max(np.abs(expected)))
    short = preview_gains(DT_S, COM_HEIGHT_M, n_preview=30)
    np.testing.assert_allclose(short.f, gains.f[:30], rtol=1e-12)
    assert short.f_sum == pytest.approx(float(np.sum(gains.f[:30])))


def test_gains_are_cached_and_read_only() -> None:
    first = preview_gains(DT_S, COM_HEIGHT_M)
    assert preview_gains(dt_s=DT_S, com_height_m=COM_HEIGHT_M, q=1.0, r=1e-6) is first
    assert preview_gains(DT_S, COM_HEIGHT_M, 1.0, 1e-6, DEFAULT_PREVIEW_STEPS, GRAVITY_MPS2) is first
    assert preview_gains(DT_S, COM_HEIGHT_M, n_preview=60) is not first
    with pytest.raises(ValueError):
        first.f[0] = 0.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"dt_s": 0.0}, "dt_s"),
        ({"com_height_m": -0.26}, "com_height_m"),
        ({"q": float("nan")}, "q"),
        ({"r": 0.0}, "r"),
        ({"n_preview": 0}, "n_preview"),
        ({"n_preview": 12.5}, "n_preview"),
        ({"gravity_mps2": -GRAVITY_MPS2}, "gravity_mps2"),
    ],
)
def test_invalid_arguments_name_the_field(kwargs: dict[str, float], field: str) -> None:
    args: dict[str, float] = {"dt_s": DT_S, "com_height_m": COM_HEIGHT_M} | kwargs
    with pytest.raises(ParameterError) as info:
        preview_gains(**args)  # type: ignore[arg-type]
    assert info.value.field == field


def test_default_horizon_leaves_offset_below_half_a_millimetre() -> None:
    zmp, com = _simulate_step(DEFAULT_PREVIEW_STEPS)
    assert abs(STEP_M - zmp[-1, 0]) < 0.5e-3
    assert abs(STEP_M - com[-1, 0]) < 0.5e-3
    assert np.max(np.abs(zmp[:, 1])) == 0.0  # the y axis is untouched by an x step


@pytest.mark.parametrize(("n_preview", "low_mm", "high_mm"), [(50, 5.3, 5.9), (100, 0.24, 0.28), (160, 0.005, 0.015)])
def test_steady_state_offset_matches_design_figures(n_preview: int, low_mm: float, high_mm: float) -> None:
    """DESIGN §3.2: N = 50 → 5.6 mm, N = 100 → 0.26 mm, N = 160 → 0.01 mm (measured 5.56, 0.256, 0.0075)."""
    zmp, com = _simulate_step(n_preview)
    offset_mm = (STEP_M - zmp[-1, 0]) * 1e3
    assert low_mm < offset_mm < high_mm
    assert zmp[-1, 0] == pytest.approx(com[-1, 0], abs=1e-9)  # at rest, ZMP = CoM
    gains = preview_gains(DT_S, COM_HEIGHT_M, n_preview=n_preview)
    # At rest u = 0: −K_1 c + f_sum r = 0, the offset predicted by the gains alone.
    assert offset_mm == pytest.approx(STEP_M * (1.0 - gains.f_sum / gains.K[0]) * 1e3, rel=1e-3)


def test_preview_moves_the_com_before_the_reference_steps() -> None:
    step_tick = 200
    zmp, com = _simulate_step(DEFAULT_PREVIEW_STEPS, step_tick=step_tick)
    assert com[step_tick, 0] > 0.2 * STEP_M  # well under way when the reference changes
    assert np.all(np.abs(com[: step_tick - DEFAULT_PREVIEW_STEPS, 0]) < 1e-5)  # nothing before the preview sees it
    assert np.min(zmp[:step_tick, 0]) < -0.3e-3  # the ZMP first moves back to push the CoM forward
    assert np.all(np.diff(com[step_tick - 100 : step_tick + 20, 0]) > 0.0)


def test_zmp_tracks_the_step() -> None:
    step_tick = 200
    zmp, _ = _simulate_step(DEFAULT_PREVIEW_STEPS, step_tick=step_tick)
    settle = step_tick + 100  # 1 s after the step
    assert np.max(np.abs(zmp[settle:, 0] - STEP_M)) < 0.5e-3
    assert np.max(zmp[:, 0]) < STEP_M + 5e-3  # small overshoot
    assert np.min(zmp[:, 0]) > -0.02


def test_step_constant_equals_step_with_a_held_reference() -> None:
    gains = preview_gains(DT_S, COM_HEIGHT_M)
    ref = np.array([0.03, -0.02])
    full = PreviewController(gains, com_xy=(0.01, 0.04))
    constant = PreviewController(gains, com_xy=(0.01, 0.04))
    short = PreviewController(gains, com_xy=(0.01, 0.04))
    for _ in range(50):
        x_full = full.step(np.tile(ref, (gains.n_preview, 1)))
        x_constant = constant.step_constant(ref)
        x_short = short.step(ref[None, :])  # padded with its last row
        np.testing.assert_allclose(x_constant, x_full, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(x_short, x_full, rtol=1e-12, atol=1e-15)
    assert np.linalg.norm(x_full[0] - (0.01, 0.04)) > 1e-3  # it did move towards the reference


def test_short_reference_is_padded_with_its_last_row() -> None:
    gains = preview_gains(DT_S, COM_HEIGHT_M)
    future = np.zeros((10, 2))
    future[4:] = (0.04, 0.01)
    padded = np.vstack([future, np.tile(future[-1], (gains.n_preview - 10, 1))])
    short, full = PreviewController(gains), PreviewController(gains)
    np.testing.assert_allclose(short.step(future), full.step(padded), rtol=1e-12, atol=1e-15)


def test_step_advances_the_cart_table_model() -> None:
    a, b, c = _model()
    gains = preview_gains(DT_S, COM_HEIGHT_M)
    controller = PreviewController(gains)
    x0 = np.array([[0.01, -0.02], [0.1, 0.05], [0.3, -0.4]])
    controller.set_state(x0)
    ref = np.full((gains.n_preview, 2), 0.02)
    x1 = controller.step(ref)
    u = -gains.K @ x0 + gains.f @ ref
    np.testing.assert_allclose(controller.jerk_xy, u, rtol=1e-12)
    np.testing.assert_allclose(x1, a @ x0 + np.outer(b, u), rtol=1e-12)
    np.testing.assert_allclose(controller.zmp_xy, c @ x1, rtol=1e-12)
    np.testing.assert_allclose(controller.com_xy, x1[0], rtol=0)


def test_standing_at_the_origin_gives_zero_command() -> None:
    controller = PreviewController(preview_gains(DT_S, COM_HEIGHT_M))
    for _ in range(20):
        controller.step_constant((0.0, 0.0))
    assert np.all(controller.state == 0.0)
    assert np.all(controller.jerk_xy == 0.0)


def test_reset_and_set_state_validate() -> None:
    controller = PreviewController(preview_gains(DT_S, COM_HEIGHT_M))
    controller.reset((0.02, -0.01), vel_xy=(0.1, 0.0), acc_xy=(0.0, 0.5))
    np.testing.assert_allclose(controller.state, [[0.02, -0.01], [0.1, 0.0], [0.0, 0.5]])
    with pytest.raises(ParameterError):
        controller.set_state(np.full((3, 2), np.nan))
    with pytest.raises(ParameterError):
        controller.set_state(np.zeros((3, 3)))
    with pytest.raises(ParameterError):
        controller.step(np.zeros((0, 2)))
    with pytest.raises(ParameterError):
        controller.step(np.full((5, 2), np.inf))
    np.testing.assert_allclose(controller.com_xy, (0.02, -0.01))  # a rejected step changes nothing
