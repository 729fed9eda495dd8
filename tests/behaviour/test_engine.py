"""The kick engine: purity, planning, limits, and behaviour in the simulator."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from omnikick.errors import OutOfReachError, ParameterError
from omnikick.interface import SensorReadings
from omnikick.kick import KickEngine, KickRequest, Phase, default_parameters
from omnikick.kick.parameters import load_parameters, with_overrides
from omnikick.kick.planner import BALL_RADIUS_M
from omnikick.kick.stages.placement import PlacementInputs
from omnikick.kinematics.transforms import rot_z
from omnikick.trajectory.via_spline import ViaPointTrajectory

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def engine() -> KickEngine:
    return KickEngine()


def test_importing_the_engine_does_not_import_mujoco() -> None:
    code = ("import sys, omnikick.kick, omnikick.kick.engine, omnikick.balance, omnikick.kinematics, "
            "omnikick.trajectory; sys.exit(1 if 'mujoco' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code], check=False).returncode == 0


@pytest.mark.parametrize(("direction", "ball", "side", "surface"), [
    (0.0, (0.21, 0.06), "left", "front"),
    (0.0, (0.21, -0.06), "right", "front"),
    (90.0, None, "left", "outer"),
    (-90.0, None, "right", "outer"),
    (180.0, None, None, "heel"),
])
def test_planner_picks_foot_and_surface(engine: KickEngine, direction: float, ball: tuple[float, float] | None,
                                        side: str | None, surface: str) -> None:
    plan = engine.planner.plan(KickRequest(direction, ball_xy_m=ball))
    if side is not None:
        assert plan.kick_side == side
    assert plan.surface == surface
    assert plan.support_side != plan.kick_side


def test_requested_foot_is_obeyed(engine: KickEngine) -> None:
    plan = engine.planner.plan(KickRequest(0.0, foot="right"))
    assert plan.kick_side == "right" and plan.ball_xy_m[1] < 0.0


def test_ball_out_of_reach_is_a_typed_error_saying_how_far(engine: KickEngine) -> None:
    with pytest.raises(OutOfReachError, match="outside the") as err:
        engine.planner.plan(KickRequest(0.0, ball_xy_m=(3.0, 0.0)))
    assert 2.5 < err.value.distance_m < 3.0


def test_the_typed_errors_cross_a_process_boundary_whole(engine: KickEngine) -> None:
    """A worker's error reaches the parent of a process pool with its message and its number."""
    import pickle

    with pytest.raises(OutOfReachError) as caught:
        engine.planner.plan(KickRequest(0.0, ball_xy_m=(1.0, 0.0)))
    back = pickle.loads(pickle.dumps(caught.value))
    assert isinstance(back, OutOfReachError)
    assert str(back) == str(caught.value) and back.distance_m == caught.value.distance_m > 0.5
    field = pickle.loads(pickle.dumps(ParameterError("kick.percent = 2 is not valid", field="kick.percent")))
    assert isinstance(field, ParameterError) and field.field == "kick.percent"


def test_ball_touching_the_feet_is_refused(engine: KickEngine) -> None:
    with pytest.raises(OutOfReachError, match="too close to the feet"):
        engine.planner.plan(KickRequest(0.0, ball_xy_m=(0.12, 0.05)))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_direction_is_a_parameter_error(bad: float) -> None:
    with pytest.raises(ParameterError):
        KickRequest(bad)


def test_path_is_clipped_to_the_kick_limits(engine: KickEngine) -> None:
    far_ahead = with_overrides(default_parameters(), {"foot.follow_through_m": 0.25})
    plan = KickEngine(params=far_ahead).planner.plan(KickRequest(0.0, ball_xy_m=(0.21, 0.06)))
    assert "end" in plan.clipped
    assert plan.limits.contains(plan.end_m[:2]) and plan.limits.contains(plan.retraction_m[:2])
    # clipped along the kick direction: the end point stays on the line through the contact point
    d = plan.end_m[:2] - plan.contact_m[:2]
    assert abs(d[1]) < 1e-9 and d[0] > 0.0


@pytest.mark.parametrize("direction", [30.0, 52.5, -60.0])
def test_a_turned_kick_foot_retracts_less(engine: KickEngine, direction: float) -> None:
    foot = default_parameters().foot
    plan = engine.planner.plan(KickRequest(direction))
    yaw = abs(math.degrees(plan.foot_yaw_rad))
    share = min(max((yaw - foot.turned_from_deg) / (foot.max_foot_yaw_deg - foot.turned_from_deg), 0.0), 1.0)
    expected = foot.retraction_m + share * (foot.turned_retraction_m - foot.retraction_m)
    if "retraction" not in plan.clipped:  # the limits may cut it shorter still, never longer
        assert np.linalg.norm(plan.contact_m[:2] - plan.retraction_m[:2]) == pytest.approx(expected, abs=1e-9)
    assert np.linalg.norm(plan.contact_m[:2] - plan.retraction_m[:2]) <= expected + 1e-9
    if direction == -60.0:  # the foot at its largest yaw, and the ±55-65° front kicks that tipped the robot
        assert plan.surface == "front" and yaw == pytest.approx(foot.max_foot_yaw_deg)
        assert expected == pytest.approx(foot.turned_retraction_m)
        m = sim.run_kick(KickRequest(direction)).metrics
        assert m["fell"] is False and m["cop_error_max_m"] < 0.05 and m["direction_error_deg"] <= 5.0


def test_kick_limits_come_from_the_kinematics(engine: KickEngine) -> None:
    limits = engine.planner.limits("left", 0.0)
    gx, gy = np.meshgrid(limits.xs, limits.ys, indexing="ij")
    ok = np.column_stack([gx[limits.ok], gy[limits.ok]])
    assert len(ok) > 50
    # nothing reachable overlaps the support (right) sole: x in [-back, front], |y + 0.05| small
    sole = engine.robot.sole
    support = engine.stand.sole_xyz["right"]
    inside_support = (np.abs(ok[:, 0] - support[0]) < 0.02) & (np.abs(ok[:, 1] - support[1]) < 0.02)
    assert not inside_support.any()
    # a reachable point is reachable by the leg IK (ankle roll may clip); one far away is not
    rng = np.random.default_rng(0)
    zmp = engine.planner.support_zmp("right")
    torso = np.array([zmp[0] - engine.stand.com_in_torso[0], zmp[1] - engine.stand.com_in_torso[1],
                      engine.stand.torso_xyz[2]])
    for x, y in ok[rng.choice(len(ok), 20, replace=False)]:
        res = engine.ik.solve_sole("left", np.eye(3), np.array([x, y, default_parameters().foot.strike_height_m]) - torso)
        assert res.clamped_m == 0.0
    assert not limits.contains(np.array([0.3, 0.3]))
    assert sole.length_m > 0.1  # the outline the clearance check used


@pytest.mark.parametrize("direction", [0.0, 45.0, 90.0, -90.0, 135.0, 180.0])
def test_planned_foot_never_goes_below_the_floor(engine: KickEngine, direction: float) -> None:
    engine.start(KickRequest(direction))
    assert engine.timeline is not None and engine.motion is not None
    times = np.arange(0.0, engine.timeline.total_s, 0.005)
    heights = [engine.kick_sole_target(t)[1][2] for t in times]
    assert min(heights) >= -1e-12
    assert engine.motion.spline.min_height_m() >= 0.0


@pytest.mark.parametrize("timing", ["cubic", "envelope"])
@pytest.mark.parametrize("direction", [0.0, 90.0, 180.0])
def test_the_return_continues_the_kick_with_its_acceleration(direction: float, timing: str) -> None:
    """The foot's path is C² at the end point: the return starts with the acceleration the kick ends with.

    The cubics' own timing ends decelerating hard; the time-optimal one (:mod:`omnikick.kick.timing`)
    comes to rest with its deceleration fading to nothing.
    """
    engine = KickEngine(params=with_overrides(default_parameters(), {"kick.timing": timing}))
    plan = engine.start(KickRequest(direction))
    assert engine.timeline is not None and engine.motion is not None
    t_end, h = engine.timeline.end_of(Phase.KICK), 1e-4
    p = np.array([engine.kick_sole_target(t_end + i * h)[1] for i in range(-2, 3)])
    before = (p[0] - 2.0 * p[1] + p[2]) / h**2  # acceleration at t_end − h (the kick)
    after = (p[2] - 2.0 * p[3] + p[4]) / h**2  # ... at t_end + h (the return)
    a_end = engine.motion.end_acceleration  # the cubics' at T, or their time law's
    if timing == "cubic":
        assert np.linalg.norm(a_end) > 1.0  # the cubic ends decelerating hard: there is something to continue
        np.testing.assert_allclose(a_end, engine.motion.spline.acceleration(plan.duration_s))
    else:
        assert np.linalg.norm(a_end) < 1.0
    np.testing.assert_allclose(before, a_end, rtol=0.02, atol=0.05)
    np.testing.assert_allclose(after, a_end, rtol=0.02, atol=0.05)
    np.testing.assert_allclose((p[3] - p[1]) / (2 * h), 0.0, atol=1e-3)  # at rest at the end point


def _quintic(p0: float, a0: float, p1: float, duration: float, tau: float) -> float:
    """One axis at ``tau``, by numpy's solve of its 6 boundary conditions: p0, v = 0, a = a0 at 0; p1, 0, 0 at ``duration``."""
    rows = []
    for t in (0.0, duration):
        rows += [[t**k for k in range(6)], [k * t ** (k - 1) if k else 0.0 for k in range(6)],
                 [k * (k - 1) * t ** (k - 2) if k > 1 else 0.0 for k in range(6)]]
    coeffs = np.linalg.solve(np.array(rows), [p0, 0.0, a0, p1, 0.0, 0.0])
    return float(sum(c * tau**k for k, c in enumerate(coeffs)))


def test_the_return_path_is_the_quintic_of_its_boundary_conditions(engine: KickEngine) -> None:
    """Against numpy's solve of the 6 boundary conditions per axis: p, v = 0, a = a_end at 0; p, 0, 0 at D.

    That is the return when foot.return_blend_s is at least its duration.
    """
    engine = KickEngine(params=with_overrides(default_parameters(), {"foot.return_blend_s": 5.0, "kick.timing": "cubic"}))
    plan = engine.start(KickRequest(0.0))
    assert engine.timeline is not None and engine.motion is not None
    assert engine.params.foot.return_blend_s >= engine.timeline.duration_of(Phase.RETURN)
    duration, t0 = engine.timeline.duration_of(Phase.RETURN), engine.timeline.start_of(Phase.RETURN)
    a_end = engine.motion.end_acceleration  # the strike's acceleration where it ends
    for axis in range(3):
        for tau in np.linspace(0.0, duration, 7):
            expected = _quintic(plan.end_m[axis], a_end[axis], plan.lifted_m[axis], duration, tau)
            assert engine.kick_sole_target(t0 + tau)[1][axis] == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize(("return_s", "blend_s"), [(0.35, 0.1), (0.9, 0.1), (0.9, 0.35)])
def test_the_return_fades_the_kicks_deceleration_out_and_then_is_the_rest_to_rest_quintic(return_s: float,
                                                                                         blend_s: float) -> None:
    """After foot.return_blend_s the path is the rest-to-rest quintic; before, within 0.0173 |a_end| τ_b² of it.

    That bound is the largest value of ½ τ² (1 − τ/τ_b)³ on [0, τ_b]; a long return does not carry
    the kick's end deceleration over its whole duration (which threw the foot 17 cm behind the
    lifted pose at return_s = 0.9).
    """
    engine = KickEngine(params=with_overrides(default_parameters(), {"phases.return_s": return_s,
                                                                     "foot.return_blend_s": blend_s,
                                                                     "kick.timing": "cubic"}))
    plan = engine.start(KickRequest(0.0))
    assert engine.timeline is not None and engine.motion is not None
    duration, t0 = engine.timeline.duration_of(Phase.RETURN), engine.timeline.start_of(Phase.RETURN)
    a_end = engine.motion.end_acceleration  # the strike's acceleration where it ends
    bound = 0.0173 * np.abs(a_end) * blend_s**2
    for tau in np.linspace(0.0, duration, 41):
        got = engine.kick_sole_target(t0 + tau)[1]
        for axis in range(3):
            expected = _quintic(plan.end_m[axis], 0.0, plan.lifted_m[axis], duration, tau)
            if tau >= blend_s:
                assert got[axis] == pytest.approx(expected, abs=1e-9)
            else:
                assert abs(got[axis] - expected) <= bound[axis] + 1e-12
    assert np.linalg.norm(a_end) * blend_s**2 * 0.0173 < 0.05  # the fade moves the foot by < 5 cm


def test_spline_of_the_plan_joins_retraction_and_end_points(engine: KickEngine) -> None:
    plan = engine.start(KickRequest(0.0))
    p = engine.params
    spline = ViaPointTrajectory.from_fractions(plan.retraction_m, plan.end_m, p.kick.duration_s, p.kick.percent,
                                               p.via_fractions)
    t_kick = engine.timeline.start_of(Phase.KICK) if engine.timeline else 0.0
    np.testing.assert_allclose(engine.kick_sole_target(t_kick + 1e-9)[1], spline.position(1e-9), atol=1e-6)
    np.testing.assert_allclose(engine.kick_sole_target(t_kick + plan.duration_s - 1e-9)[1], plan.end_m, atol=1e-6)


def test_commands_stay_within_joint_and_speed_limits_with_perfect_servos(engine: KickEngine) -> None:
    engine.start(KickRequest(30.0))
    robot = engine.robot
    q = engine.stand_q.copy()
    weight = robot.total_mass_kg * robot.gravity_mps2 / 8.0
    # the timetable, then at most still_wait_max_s until the robot counts as still (these even FSRs never
    # put the ZMP on its reference: the engine waits the longest)
    wait_s = engine.params.balance.still_wait_max_s
    for k in range(int((engine.timeline.total_s + wait_s) / engine.dt) + 20):  # type: ignore[union-attr]
        command = engine.step(SensorReadings(k * engine.dt, q, np.full(4, weight), np.full(4, weight)))
        new = command.positions_rad
        assert np.all(np.isfinite(new))
        assert np.all(new >= robot.lower_limits_rad - 1e-12) and np.all(new <= robot.upper_limits_rad + 1e-12)
        assert np.all(np.abs(new - q) <= robot.max_speeds_radps * engine.dt + 1e-9)
        assert new[8] == new[14]  # LHipYawPitch == RHipYawPitch: one motor
        q = new
    assert command.done and engine.stillness.waited_out


def test_standing_still_gives_a_constant_command(engine: KickEngine) -> None:
    idle = KickEngine()
    q = idle.stand_q.copy()
    for k in range(5):
        command = idle.step(SensorReadings(k * idle.dt, q))
        np.testing.assert_array_equal(command.positions_rad, idle.stand_q)
        assert command.phase == "idle"


def test_torso_yaw_lets_both_legs_share_hip_yaw_pitch(engine: KickEngine) -> None:
    plan = engine.start(KickRequest(45.0))
    assert abs(plan.foot_yaw_rad) > 0.5
    t = engine.timeline.start_of(Phase.KICK) + engine.params.kick.via_time_s  # type: ignore[union-attr]
    _, sole, yaw = engine.kick_sole_target(t)
    com = plan.zmp_support_m  # the CoM over the support foot, as in single support
    _, torso, _ = engine.placement.step(PlacementInputs(com, sole, yaw, engine.stand_q, engine.stand.com_in_torso,
                                                        yaw / 2))
    psi = engine.placement.torso_yaw(torso, sole, yaw, yaw / 2)
    assert 0.3 * yaw < psi < 0.7 * yaw  # about half the foot's yaw
    q, torso2, reachable = engine.placement.step(PlacementInputs(com, sole, yaw, engine.stand_q,
                                                                 engine.stand.com_in_torso, psi))
    assert np.linalg.norm(torso2 - torso) < 3e-3  # the torso barely moves with its yaw
    from omnikick.kinematics import leg_angles

    r_t = rot_z(psi)
    r_k, p_k = engine.kin.sole_in_torso(plan.kick_side, leg_angles(q, plan.kick_side))
    r_s, p_s = engine.kin.sole_in_torso(plan.support_side, leg_angles(q, plan.support_side))
    # both soles land where asked, in the ground frame, with the shared HipYawPitch (the airborne
    # kick foot may roll at its ankle-roll limit, which moves its sole point by a few mm)
    assert q[8] == q[14]
    assert np.linalg.norm(torso2 + r_t @ p_s - engine.stand.sole_xyz[plan.support_side]) < 2e-3
    assert np.linalg.norm(torso2 + r_t @ p_k - sole) < 6e-3
    assert abs(math.degrees(math.atan2((r_t @ r_k)[1, 0], (r_t @ r_k)[0, 0]) - yaw)) < 2.0


# -- in the simulator --------------------------------------------------------------------------------
sim = pytest.importorskip("omnikick.runs.episode")


def test_fsr_zmp_matches_the_contact_centre_of_pressure_in_simulation() -> None:
    from omnikick.sim.simulation import Simulation

    engine = KickEngine()
    plan = engine.start(KickRequest(0.0))
    s = Simulation(ball_xy=tuple(plan.ball_xy_m))
    s.reset(engine.stand_q)
    errors = []
    for _ in range(int(engine.timeline.end_of(Phase.RETRACT) / engine.dt)):  # type: ignore[union-attr]
        command = engine.step(s.read_sensors())
        s.apply(command)
        s.step()
        truth = s.truth()
        tel = engine.last
        if tel is not None and tel.zmp_measured is not None and truth.cop_m is not None:
            errors.append(float(np.linalg.norm(tel.zmp_measured - truth.cop_m[:2])))
    # the FSR ZMP goes through the measured leg kinematics; the contact CoP is MuJoCo's own
    assert len(errors) > 50
    assert float(np.median(errors)) < 0.005


@pytest.fixture(scope="module")
def forward_kick() -> dict:
    return sim.run_kick(KickRequest(0.0)).metrics


def test_forward_kick_stands_and_goes_straight_and_far(forward_kick: dict) -> None:
    m = forward_kick
    assert m["fell"] is False  # at any time until 2 s after the kick
    assert m["ground_strike"] is False
    assert m["direction_error_deg"] <= 5.0
    assert m["ball_distance_m"] >= 2.0
    assert m["foot_speed_at_contact_mps"] > 0.5


def test_the_true_centre_of_pressure_error_is_measured_beside_the_fsr_one(forward_kick: dict) -> None:
    """Same window and reference as the FSR ZMP error; the FSRs' 25 N range only makes them differ."""
    m = forward_kick
    assert math.isfinite(m["cop_error_max_m"]) and 0.0 < m["cop_error_rms_m"] <= m["cop_error_max_m"]
    assert 0.5 * m["zmp_error_max_m"] <= m["cop_error_max_m"] <= 2.0 * m["zmp_error_max_m"]
    assert 0.5 * m["zmp_error_rms_m"] <= m["cop_error_rms_m"] <= 2.0 * m["zmp_error_rms_m"]


def test_the_forward_kick_keeps_the_zmp_within_1_5_cm(forward_kick: dict) -> None:
    """FSR ZMP and true centre of pressure, the ball's impact included.

    Measured on the datasheet servos: 1.39 cm, 1.08 cm outside the impact; the paper's 1 cm is not
    met at this kick's 3 m.
    """
    assert forward_kick["zmp_error_max_m"] < 0.015
    assert forward_kick["cop_error_max_m"] < 0.015
    assert forward_kick["zmp_error_max_outside_impact_m"] < 0.0115


@pytest.fixture(scope="module")
def long_kick() -> dict:
    """The hand-tuned set on the legacy servos it was tuned on."""
    return sim.run_kick(KickRequest(0.0), params=load_parameters(EXAMPLES / "long_kick.toml"), servo="legacy").metrics


def test_the_balance_tuned_forward_kick_keeps_the_zmp_closer(long_kick: dict) -> None:
    """examples/balanced_forward_kick.toml (a `--objective balance` study) goes 2 m with a ZMP error near 1.5 cm.

    Both the FSR figure and the true centre of pressure's: the study scored the larger of the two.
    Compared with the hand-tuned set whose other fields it keeps (examples/long_kick.toml).
    """
    m = sim.run_kick(KickRequest(0.0), params=load_parameters(EXAMPLES / "balanced_forward_kick.toml"),
                     servo="legacy").metrics  # the servo it was tuned on
    assert m["fell"] is False and m["ground_strike"] is False
    assert m["ball_distance_m"] >= 2.0 and m["direction_error_deg"] <= 5.0
    assert m["zmp_error_max_m"] < 0.0175 and m["cop_error_max_m"] < 0.0175  # measured 1.54 / 1.62 cm
    assert m["zmp_error_max_m"] < 0.5 * long_kick["zmp_error_max_m"]
    assert m["cop_error_max_m"] < 0.5 * long_kick["cop_error_max_m"]


def test_the_long_kick_example_kicks_everywhere(long_kick: dict) -> None:
    """examples/long_kick.toml (the hand-tuned set): 3 m on its legacy servos, and it holds on the datasheet servos.

    It was a tenth further than the defaults of its time; the defaults of the datasheet servos
    (a faster strike) now go further (3.03 m against its 1.99 m there, measured).
    """
    params = load_parameters(EXAMPLES / "long_kick.toml")
    m = long_kick
    assert m["fell"] is False and m["ground_strike"] is False and m["direction_error_deg"] <= 5.0
    assert m["ball_distance_m"] > 2.8
    for direction in (0.0, -90.0, 135.0, 180.0):
        other = sim.run_kick(KickRequest(direction), params=params).metrics
        assert other["fell"] is False and other["direction_error_deg"] <= 10.0 and other["ball_distance_m"] >= 0.5


@pytest.mark.parametrize("direction", [90.0, -90.0, -120.0, 165.0, 180.0])
def test_other_directions_stand_and_go_where_asked(direction: float) -> None:
    m = sim.run_kick(KickRequest(direction)).metrics
    assert m["fell"] is False
    assert m["direction_error_deg"] <= 10.0
    assert m["ball_distance_m"] >= 0.5


@pytest.mark.parametrize("direction", [90.0, -90.0])
def test_a_side_kick_does_not_jump_when_the_ball_moves_2_mm(direction: float) -> None:
    """A side kick 2 mm of ball offset apart goes as far, within 4 cm.

    The LoLA robot starts a kick a few cycles earlier or later than run_kick: a side kick on the edge
    of a contact mode (measured with the side aim at 11°: 1.25 m, 2 mm further 1.14 m) then differs by
    more than the lock-step test's 5 cm. The default side aim keeps it off that edge (the strike inside
    the envelope, measured: 0.72–0.77 m, a spread of 3.1 cm at 90° and 3.0 cm at −90°; the cubics'
    strike, outside it: under 2 cm).
    """
    spot = KickEngine(control_dt_s=0.012).natural_ball(direction)
    distances = [sim.run_kick(KickRequest(direction, (float(spot[0]) + dx, float(spot[1]))),
                              control_dt_s=0.012).metrics["ball_distance_m"] for dx in (-0.002, 0.0, 0.002)]
    assert max(distances) - min(distances) < 0.04, distances


@pytest.mark.parametrize("direction", [180.0, 165.0, -165.0])
def test_heel_swings_inwards_with_its_back_face_square_to_the_kick(engine: KickEngine, direction: float) -> None:
    plan = engine.planner.plan(KickRequest(direction))
    assert plan.surface == "heel"
    path = plan.end_m[:2] - plan.retraction_m[:2]
    inward = -1.0 if plan.kick_side == "left" else 1.0  # towards the support foot
    turn = math.degrees(math.atan2(path[1], path[0])) - direction
    turn = (turn + 180.0) % 360.0 - 180.0
    fade = 1.0 - abs(math.degrees(plan.foot_yaw_rad)) / 45.0  # the swing fades out as the foot turns
    assert turn * -inward == pytest.approx(engine.params.foot.heel_swing_deg * fade, abs=1e-6)  # +angle: inwards, left
    face = math.degrees(plan.foot_yaw_rad) + 180.0  # the back face's outward normal
    assert abs((face - direction + 180.0) % 360.0 - 180.0) < 1e-6
    assert plan.contact_m[2] == pytest.approx(engine.params.foot.heel_strike_height_m)


def test_a_natural_ball_too_close_to_the_feet_slides_along_the_path_until_it_clears_them(engine: KickEngine) -> None:
    params = with_overrides(default_parameters(), {"foot.heel_contact_fraction": 0.3})
    plan = KickEngine(params=params).planner.plan(KickRequest(180.0))
    clearance = engine.planner.ball_clearance(plan.ball_xy_m, plan.kick_side)
    assert clearance == 0.0
    sole = engine.robot.sole  # the left sole's rectangle at rest, then the ball's distance to it (shapely-free)
    assert plan.kick_side == "left"
    x0, y0 = plan.kick_start_m[:2]
    nearest = np.clip(plan.ball_xy_m, [x0 - sole.back_m, y0 - sole.inner_m], [x0 + sole.front_m, y0 + sole.outer_m])
    gap = float(np.hypot(*(plan.ball_xy_m - nearest))) - BALL_RADIUS_M
    assert engine.params.limits.margin_m - 1e-9 <= gap <= engine.params.limits.margin_m + 0.01


@pytest.mark.parametrize("params_file", [None, "long_kick.toml"])
def test_every_whole_degree_has_a_plan_with_a_natural_ball(params_file: str | None) -> None:
    """No direction is refused for want of room: a natural ball leaves the minimum run-up and follow-through."""
    params = default_parameters() if params_file is None else load_parameters(EXAMPLES / params_file)
    planner = KickEngine(params=params).planner
    refused = []
    for direction in range(-180, 180):
        try:
            plan = planner.plan(KickRequest(float(direction)))
        except OutOfReachError as err:
            refused.append((direction, str(err)))
            continue
        run_up = float(np.linalg.norm(plan.retraction_m[:2] - plan.contact_m[:2]))
        # the clipped run-up may fall short of the minimum by one of the clip's 1/40 steps
        assert run_up >= 0.03 - params.foot.retraction_m / 40 - 1e-9, direction
    assert refused == []


def test_com_placement_exact_beats_the_two_link_approximation() -> None:
    """Both CoM methods put the model's CoM near the target; the exact one within a millimetre."""
    errors: dict[str, float] = {}
    for method in ("exact", "two-link"):
        params = with_overrides(default_parameters(), {"balance.com_method": method})
        eng = KickEngine(params=params, com_iterations=6)
        plan = eng.start(KickRequest(0.0))
        t = eng.timeline.start_of(Phase.KICK)  # type: ignore[union-attr]
        _, sole, yaw = eng.kick_sole_target(t)  # kick foot lifted and retracted
        worst = 0.0
        for dx, dy in [(0.0, 0.0), (0.01, 0.0), (-0.01, 0.005), (0.0, -0.01)]:
            target = plan.zmp_support_m + np.array([dx, dy])
            q, torso, _ = eng.placement.step(PlacementInputs(target, sole, yaw, eng.stand_q, eng.stand.com_in_torso, 0.0))
            worst = max(worst, float(np.linalg.norm(torso[:2] + eng.kin.com_in_torso(q)[:2] - target)))
        errors[method] = worst
    assert errors["exact"] < 1e-3
    assert errors["exact"] < errors["two-link"] < 0.03


def test_ball_radius_is_the_spl_ball() -> None:
    assert BALL_RADIUS_M == 0.05


def test_vectorised_limit_test_agrees_with_the_pointwise_one(engine: KickEngine) -> None:
    limits = engine.planner.limits("right", 0.3)
    points = np.random.default_rng(1).uniform(-0.3, 0.35, (2000, 2))
    expected = np.array([limits.contains(p) for p in points])
    np.testing.assert_array_equal(limits.contains_many(points), expected)
    assert expected.any() and not expected.all()
