"""The compiled kernels against their readable versions and the tested equations they share."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.balance.zmp import fsr_zmp
from omnikick.interface import SensorReadings
from omnikick.kick.dry_run import DryRun
from omnikick.kick.engine import KickEngine
from omnikick.kick.planner import KickRequest
from omnikick.kinematics import tick
from omnikick.kinematics.forward import leg_angles
from omnikick.kinematics.transforms import rot_z


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_measured_zmp_is_fsr_zmp_of_the_sensor_points_from_forward_kinematics(seed: int) -> None:
    """Random bent legs and forces: the measurement kernel's ZMP is ``fsr_zmp`` of the FSR points in G."""
    rng = np.random.default_rng(seed)
    engine = KickEngine()
    plan = engine.start(KickRequest(0.0))
    q = engine.stand_q + rng.normal(0.0, 0.05, engine.stand_q.shape)
    forces = rng.uniform(0.0, 20.0, (2, 4))
    forces[0, 1] = np.nan  # a dead sensor counts for nothing
    reading = SensorReadings(0.0, q, forces[0].copy(), forces[1].copy(), torso_roll_pitch_rad=np.full(2, np.nan))
    com, zmp = engine.measurement.step(reading, engine.posture.upper_moment)
    assert com is not None and zmp is not None
    kin, sup = engine.kin, plan.support_side
    r_sup, p_sup = kin.sole_in_torso(sup, leg_angles(q, sup))  # the support sole flat at its stand place
    r_t = r_sup.T
    p_t = engine.stand.sole_xyz[sup] - r_t @ p_sup
    points = []
    for side in ("left", "right"):
        r_a, p_a = kin.ankle_in_torso(side, leg_angles(q, side))
        points.extend(p_t + r_t @ (p_a + r_a @ f) for f in engine.robot.fsr_in_ankle_m[side])
    expected = fsr_zmp(np.array(points), forces.ravel())
    assert expected is not None
    np.testing.assert_allclose(zmp, expected, rtol=0.0, atol=1e-12)


def test_the_compiled_rot_z_is_transforms_rot_z() -> None:
    for angle in (0.0, 0.3, -2.0, np.pi):
        np.testing.assert_array_equal(tick.rot_z(angle), rot_z(angle))


@pytest.mark.parametrize("direction", [0.0, 60.0, -135.0])
def test_the_compiled_dry_run_is_the_step_by_step_one(direction: float) -> None:
    """:func:`omnikick.kick.dry_run.dry_run_loop` against :meth:`DryRun.stepwise`, its readable version."""
    engine = KickEngine()
    plan = engine.start(KickRequest(direction))
    assert engine.timeline is not None
    n = int(np.ceil(engine.timeline.total_s / engine.dt)) + 1
    targets = [engine.kick_sole_target(k * engine.dt) for k in range(n)]
    dry = DryRun(engine.kin, engine.model, engine.placement, engine.limits, engine.gains, engine.params.balance,
                 (engine.stand, engine.stand_q))
    zref = engine.references.desired
    upper_mass = 2.0
    compiled = (np.zeros((n, 13, 3)), np.zeros(n))
    stepwise = (np.zeros((n, 13, 3)), np.zeros(n))
    assert dry.compiled(plan, zref, targets, upper_mass, compiled)
    dry.stepwise(zref, targets, upper_mass, stepwise)
    np.testing.assert_allclose(compiled[0], stepwise[0], rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(compiled[1], stepwise[1], rtol=0.0, atol=1e-9)
    assert np.ptp(compiled[0][:, :, 2], axis=0).max() > 0.02  # the kick foot rose


@pytest.mark.parametrize("side", ["left", "right"])
def test_the_batched_sole_ik_is_the_single_one_bit_for_bit(side: str) -> None:
    """``LegIK.solve_soles`` (one compiled loop) against ``solve_sole`` per target, out-of-reach and NaN targets included."""
    from omnikick.kinematics.forward import Kinematics
    from omnikick.kinematics.leg_ik import LegIK
    from omnikick.robot.nao import nao_h25

    ik = LegIK(Kinematics(nao_h25()))
    rng = np.random.default_rng(3)
    y0 = 0.05 if side == "left" else -0.05
    targets = np.c_[rng.uniform(-0.1, 0.15, 300), y0 + rng.uniform(-0.08, 0.08, 300), rng.uniform(-0.34, -0.2, 300)]
    targets[:20] *= 2.0  # out of reach
    targets[:2] = np.nan
    reached = []
    for yaw in (0.0, 0.3, -0.6):
        r = rot_z(yaw)
        one_by_one = [ik.solve_sole(side, r, p) for p in targets]  # type: ignore[arg-type]
        reached += [res.reachable for res in one_by_one]
        assert np.array_equal(np.array([res.angles_rad for res in one_by_one]), ik.solve_soles(side, r, targets),
                              equal_nan=True)  # type: ignore[arg-type]
    assert any(reached) and not all(reached)  # clamped targets among them


def test_inverse_dynamics_on_shared_frames_is_the_same_and_cross_is_numpys() -> None:
    """The leg's frames computed once for several motions along q give the same torques; ``_cross`` is ``np.cross``."""
    from omnikick.kick.envelope import _cross, inverse_dynamics, leg_frames
    from omnikick.kinematics.forward import Kinematics
    from omnikick.robot.nao import nao_h25

    kin = Kinematics(nao_h25())
    rng = np.random.default_rng(4)
    q, qd, qdd = rng.uniform(-1.0, 1.0, (3, 50, 6))
    armature = rng.uniform(0.0, 0.05, 6)
    own = inverse_dynamics(kin, "right", q, qd, qdd, armature, 9.81)
    shared = inverse_dynamics(kin, "right", q, qd, qdd, armature, 9.81, leg_frames(kin, "right", q))
    assert all(np.array_equal(a, b) for a, b in zip(own, shared, strict=True))
    a, b = rng.uniform(-1.0, 1.0, (50, 4, 3)), rng.uniform(-1.0, 1.0, (4, 3))
    assert np.array_equal(_cross(a, b), np.cross(a, b)) and np.array_equal(_cross(a[:, 0], a[:, 1]),
                                                                            np.cross(a[:, 0], a[:, 1]))


@pytest.mark.parametrize("side", ["left", "right"])
def test_the_planners_compiled_inverse_dynamics_is_the_numpy_one_to_rounding(side: str) -> None:
    """The compiled Newton–Euler pass (the planner's) against the readable NumPy one, torques and their gravity part."""
    from omnikick.kick.envelope import inverse_dynamics, inverse_dynamics_compiled, leg_frames
    from omnikick.kinematics.forward import Kinematics
    from omnikick.robot.nao import nao_h25

    kin = Kinematics(nao_h25())
    rng = np.random.default_rng(11)
    q, qd, qdd = rng.uniform(-1.0, 1.0, (3, 80, 6)) * np.array([1.0, 8.0, 60.0])[:, None, None]
    armature = rng.uniform(0.0, 0.05, 6)
    frames = leg_frames(kin, side, q)  # type: ignore[arg-type]
    ref = inverse_dynamics(kin, side, q, qd, qdd, armature, 9.81, frames)  # type: ignore[arg-type]
    ours = inverse_dynamics_compiled(kin, side, frames, qd, qdd, armature, 9.81)  # type: ignore[arg-type]
    for a, b in zip(ours, ref, strict=True):
        assert a.shape == b.shape == (80, 6)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * float(np.abs(b).max()))
    assert float(np.abs(ref[0] - ref[1]).max()) > 0.1  # the motion's own torques are there, not gravity alone


@pytest.mark.parametrize("shapes", [((3, 3), (3, 3)), ((4, 3), (3, 3)), ((13, 3), (3, 3)), ((3, 3), (3, 2))])
def test_the_kernels_small_products_are_numpys_to_rounding(shapes: tuple[tuple[int, int], tuple[int, int]]) -> None:
    """``mm`` and ``mv`` (plain loops, no BLAS call) against NumPy's ``@``, transposed operands too."""
    from omnikick._jit import mm, mv

    rng = np.random.default_rng(7)
    a, b = rng.normal(size=shapes[0]), rng.normal(size=shapes[1])
    np.testing.assert_allclose(mm(a, b), a @ b, rtol=1e-14, atol=1e-15)
    square = rng.normal(size=(3, 3))
    np.testing.assert_allclose(mm(square.T, b[:3]), square.T @ b[:3], rtol=1e-14, atol=1e-15)
    v = rng.normal(size=shapes[0][1])
    np.testing.assert_allclose(mv(a, v), a @ v, rtol=1e-14, atol=1e-15)
    w = rng.normal(size=shapes[1][0])
    np.testing.assert_allclose(mv(b.T, w), w @ b, rtol=1e-14, atol=1e-15)  # a row vector times b


@pytest.mark.parametrize("direction", [0.0, 135.0])
def test_each_rows_feedforward_is_the_preview_controllers_own(direction: float) -> None:
    """The references' feedforward per row (worked out at planning time, all rows at once) against the controller.

    ``PreviewController.feedforward`` of the row's slice (its last row held where the slice is short), or
    ``f_sum · p_ref(k)`` where the preview is constant; none for the last row. Also after ``hold_for_step``,
    which works the rows out again from its row on.
    """
    from omnikick.balance.preview import PreviewController
    from omnikick.kick.engine import KickEngine
    from omnikick.kick.planner import KickRequest

    engine = KickEngine()
    engine.start(KickRequest(direction))
    refs = engine.references
    controller = PreviewController(refs.gains)

    def check(first: int, least_moving: int) -> None:
        m, n = len(refs.tracked), refs.gains.n_preview
        moving = 0
        for k in range(first, m):
            got = refs.feedforward(k)
            if refs.constant[k]:
                want = refs.gains.f_sum * refs.tracked[k]
            elif k + 1 >= m:
                assert got is None
                continue
            else:
                want = controller.feedforward(refs.tracked[k + 1:k + 1 + n])
                moving += 1
            assert got is not None
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
        assert moving >= least_moving and refs.constant[first:].any()

    check(0, 100)
    k = 150
    refs.hold_for_step(k, (5, k + 40), refs.tracked[k] + 0.01, engine.dt, 0.2)
    check(k, 20)
