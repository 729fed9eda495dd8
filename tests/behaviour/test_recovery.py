"""Stepping out of a push (omnikick.kick.recovery; issue 5, item 3)."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from omnikick.kick import recovery
from omnikick.kick.parameters import KickParameters, RecoveryParams, default_parameters, load_parameters, with_overrides
from omnikick.kick.planner import KickRequest
from omnikick.runs.episode import kick_sim_factory, run_kick
from omnikick.sim.perturbations import Perturbations, Push, sim_factory

DT = 0.01
OMEGA = math.sqrt(9.81 / 0.265)


@pytest.mark.parametrize(("roll", "pitch", "sole_rpy"), [
    (0.0, 0.0, (0.0, 0.0, 0.0)),
    (0.1, -0.2, (0.05, 0.3, 0.4)),
    (-0.3, 0.15, (0.2, -0.1, -0.7)),
])
def test_sole_tilt_is_the_vertical_part_of_the_sole_axes_in_the_world(roll: float, pitch: float,
                                                                        sole_rpy: tuple[float, float, float]) -> None:
    """Against scipy's rotations: world = Rz(yaw) Ry(pitch) Rx(roll) · (sole in torso), any torso yaw."""
    sole_in_torso = Rotation.from_euler("ZYX", sole_rpy[::-1]).as_matrix()
    for yaw in (0.0, 1.2):
        torso = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()
        sole = torso @ sole_in_torso
        assert recovery.sole_tilt(sole_in_torso, roll, pitch) == pytest.approx((sole[2, 0], sole[2, 1]), abs=1e-12)


def test_a_sole_rolled_onto_its_heel_reads_toe_up() -> None:
    """A torso pitched back by θ over a flat-standing leg: the sole's toe points up by sin θ."""
    theta = 0.05
    toe_up, left_up = recovery.sole_tilt(np.eye(3), 0.0, -theta)
    assert toe_up == pytest.approx(math.sin(theta)) and left_up == pytest.approx(0.0)
    toe_up, left_up = recovery.sole_tilt(np.eye(3), theta, 0.0)  # rolled to the right: the left edge up
    assert left_up == pytest.approx(math.sin(theta)) and toe_up == pytest.approx(0.0)


def test_push_watch_adds_the_measured_velocity_error_over_omega() -> None:
    watch = recovery.PushWatch(DT, OMEGA, default_parameters().recovery.watch_ticks)
    plan = np.array([0.01, -0.02])
    velocity = np.array([-0.3, 0.1])  # the measured CoM runs away from the plan at this speed
    for k in range(watch.watch_ticks + 1):
        assert watch.capture_point_error(plan, plan) is None  # not enough ticks yet
        watch.observe(plan + 0.002 + velocity * k * DT, plan)
    observer = plan + np.array([-0.004, 0.003])
    np.testing.assert_allclose(watch.capture_point_error(observer, plan), [-0.004, 0.003] + velocity / OMEGA)
    watch.observe(None, plan)  # a tick without a usable measurement starts the differences afresh
    assert watch.capture_point_error(observer, plan) is None


def test_push_direction_needs_both_signals() -> None:
    p = default_parameters().recovery
    back_error = np.array([-(p.capture_back_m + 0.01), 0.0])
    heel = (p.tilt_back_rad + 0.01, 0.0)
    assert recovery.push_direction(back_error, heel, 1.0, True, p) == "back"
    assert recovery.push_direction(back_error, (p.tilt_back_rad - 0.01, 0.0), 1.0, True, p) is None  # foot flat
    assert recovery.push_direction(np.array([-(p.capture_back_m - 0.01), 0.0]), heel, 1.0, True, p) is None
    assert recovery.push_direction(back_error, heel, 1.0, False, p) is None  # the kick foot is ahead
    assert recovery.push_direction(None, heel, 1.0, True, p) is None
    assert recovery.push_direction(back_error, None, 1.0, True, p) is None
    off = with_overrides(default_parameters(), {"recovery.step": "off"}).recovery
    assert recovery.push_direction(back_error, heel, 1.0, True, off) is None
    # towards the kick foot: left of a right support foot, which rolls onto its left (inner) edge
    out_error = np.array([0.0, p.capture_out_m + 0.01])
    inner_edge = (0.0, -(p.tilt_out_rad + 0.01))  # the right edge up ... is negative left_up
    assert recovery.push_direction(out_error, inner_edge, 1.0, True, p) == "out"
    assert recovery.push_direction(out_error, (0.0, p.tilt_out_rad + 0.01), 1.0, True, p) is None
    assert recovery.push_direction(-out_error, (0.0, p.tilt_out_rad + 0.01), -1.0, True, p) == "out"  # mirrored
    assert recovery.push_direction(-out_error, inner_edge, 1.0, True, p) is None  # away from the kick foot


def _detector_inputs(capture_error: tuple[float, float], tilt: tuple[float, float]) -> recovery.PushInputs:
    """One tick's inputs of a right-foot kick whose foot is behind its rest spot: the errors as given."""
    plan = SimpleNamespace(kick_side="right", kick_start_m=np.array([0.0, -0.05, 0.0]))
    return recovery.PushInputs(np.asarray(capture_error, dtype=float), np.zeros(2), np.array([-0.1, -0.05, 0.02]),
                               plan, lambda: tilt)  # type: ignore[arg-type]


def _detector(p: RecoveryParams) -> recovery.PushDetector:
    detector = recovery.PushDetector(DT, OMEGA, p)
    for _ in range(p.watch_ticks + 1):  # the watch's velocity part is zero: the observer's error is the push
        detector.watch.observe(np.zeros(2), np.zeros(2))
    return detector


def test_a_step_needs_the_sole_still_rolling_onto_its_edge() -> None:
    """A push that rolls the sole further every tick gives the step; a sole coming back down, or a first look, not."""
    p = default_parameters().recovery
    back = -(p.capture_back_m + 0.01)
    rise = p.roll_rate_radps * DT  # the least growth per tick that counts as rolling
    tilts = [p.tilt_back_rad + d * rise for d in (1.0, 3.0, 2.0, 4.5, 5.0)]
    detector = _detector(p)
    got = [detector.step(_detector_inputs((back, 0.0), (tilt, 0.0))) for tilt in tilts]
    # the first tick has no tilt before it; the third rolls back; the fifth rolls on, but slower than the rate
    assert got == [None, "back", None, "back", None]
    # the tilt is watched from half the capture threshold: the tick the error passes it can step at once
    detector = _detector(p)
    assert detector.step(_detector_inputs((0.6 * -p.capture_back_m, 0.0), (0.01, 0.0))) is None
    assert detector.step(_detector_inputs((back, 0.0), (tilts[0], 0.0))) == "back"
    # below half the threshold nothing is watched, and a pause forgets the tilt
    detector = _detector(p)
    assert detector.step(_detector_inputs((0.4 * -p.capture_back_m, 0.0), (0.01, 0.0))) is None
    assert detector.step(_detector_inputs((back, 0.0), (tilts[0], 0.0))) is None
    detector.pause()
    assert detector.step(_detector_inputs((back, 0.0), (tilts[1], 0.0))) is None
    # the same for a step out: a right support foot rolling onto its left (inner) edge, left_up < 0
    out = p.capture_out_m + 0.01  # towards the kick foot, which is the ... right one here: negative y
    detector = _detector(p)
    inner = [-(p.tilt_out_rad + d * rise) for d in (1.0, 3.0, 2.0)]
    got = [detector.step(_detector_inputs((0.0, -out), (0.0, -edge))) for edge in inner]
    assert got == [None, "out", None]


def test_push_direction_with_the_tilt_before() -> None:
    p = default_parameters().recovery
    back_error = np.array([-(p.capture_back_m + 0.01), 0.0])
    heel = (p.tilt_back_rad + 0.01, 0.0)
    assert recovery.push_direction(back_error, heel, 1.0, True, p, (heel[0] - 0.001, 0.0)) == "back"
    assert recovery.push_direction(back_error, heel, 1.0, True, p, (heel[0] + 0.001, 0.0)) is None
    assert recovery.push_direction(back_error, heel, 1.0, True, p, heel) is None  # not rolling any further
    slower = (heel[0] - 0.001, 0.0)  # grew by 1 mrad since ...
    assert recovery.push_direction(back_error, heel, 1.0, True, p, slower, growth=0.0009) == "back"
    assert recovery.push_direction(back_error, heel, 1.0, True, p, slower, growth=0.0011) is None  # ... not enough


def test_the_strike_rocking_the_support_foot_does_not_give_the_kick_up() -> None:
    """The ``simrobot`` servos' 45° kick of ``omnikick transfer`` (perturbed, seed 173).

    The strike rocks the support sole onto its heel (by 2.5°) and inner edge (2.1°) within 30 ms, and the
    measured CoM's velocity swings with it: both signals passed their thresholds the tick the sole began to
    come back down. Stepping then gave the kick up, and the robot fell (measured); without the step it kicks 3.16 m.
    """
    metrics = run_kick(KickRequest(45.0), seed=173, sim_factory=kick_sim_factory(1.0), servo="simrobot").metrics
    assert metrics["recovery_step"] == "none" and not metrics["fell"]
    assert metrics["ball_distance_m"] > 2.0 and metrics["direction_error_deg"] < 10.0


def test_landing_spot_and_time() -> None:
    p = default_parameters().recovery
    rest = np.array([0.0, 0.05, 0.0])
    np.testing.assert_allclose(recovery.landing_spot(rest, "back", 1.0, p), [-p.step_back_m, 0.05, 0.0])
    np.testing.assert_allclose(recovery.landing_spot(rest, "out", -1.0, p), [0.0, 0.05 - p.step_out_m, 0.0])
    near = recovery.landing_ticks(rest, rest + [0.01, 0.0, 0.0], DT, p)
    assert near == round(p.land_min_s / DT)  # never faster than the shortest step
    assert recovery.landing_ticks(rest, rest + [1.0, 0.0, 0.0], DT, p) == round(p.land_max_s / DT)
    way = 0.5 * (p.land_min_s + p.land_max_s) * p.step_speed_mps  # a step between the two bounds
    assert recovery.landing_ticks(rest, rest + [way, 0.0, 0.0], DT, p) == round(way / p.step_speed_mps / DT)


LONG_KICK = Path(__file__).resolve().parents[2] / "examples" / "long_kick.toml"


def _pushed_kick(impulse: float, heading: float, step: str, base: KickParameters | None = None,
                 ) -> dict[str, float | bool | str]:
    params = with_overrides(base or default_parameters(), {"recovery.step": step})
    push = Perturbations.none().with_push(Push(impulse, heading, "kick", 0.0, 0.05))
    return run_kick(KickRequest(0.0), params, sim_factory=sim_factory(push)).metrics


@pytest.mark.parametrize(("impulse", "heading", "direction", "params_file"),
                         [(1.1, 90.0, "out", None), (1.5, 90.0, "out", None), (2.1, 180.0, "back", LONG_KICK),
                          (1.6, 90.0, "out", LONG_KICK)])
def test_a_step_catches_a_push_the_support_foot_cannot_hold(impulse: float, heading: float, direction: str,
                                                            params_file: Path | None) -> None:
    """Pushed at the start of the kick phase: the kick is given up and the robot stays up; without the step it falls.

    On the datasheet servos the defaults' step out catches 0.8, 1.1-1.6 N s that fell without it, but not 0.9, 1.0
    or 1.8 (measured). 1.5 N s fell after the step while the engine held its last pose open loop; it stands
    now that the stand's feedback goes on after the step (:class:`~omnikick.kick.phases.recover.RecoveredStand`).
    The back step is tested with examples/long_kick.toml, which falls at 2.1 N s without the step and stands
    with it.
    """
    base = None if params_file is None else load_parameters(params_file)
    stepped = _pushed_kick(impulse, heading, "on", base)
    assert stepped["recovery_step"] == direction
    assert not stepped["fell"]
    assert _pushed_kick(impulse, heading, "off", base)["fell"]


def test_a_push_the_ankle_holds_does_not_give_the_kick_up() -> None:
    metrics = _pushed_kick(1.0, 180.0, "on")
    assert metrics["recovery_step"] == "none" and not metrics["fell"]
    assert metrics["ball_distance_m"] > 1.0
