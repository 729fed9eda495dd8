"""The strike's time law and foot pitch in the engine: planned inside the servos' envelope, applied, and kicking."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.errors import ParameterError
from omnikick.kick import KickEngine, KickRequest
from omnikick.kick.engine import KICK_ANKLE_PITCH
from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.kick.phases import Phase
from omnikick.robot.servos import servo_profile
from omnikick.runs.episode import run_kick
from omnikick.sim.simulation import Simulation


@pytest.mark.parametrize("servo", ["datasheet", "soft", "webots", "hulks"])
def test_every_default_strike_is_planned_inside_its_servos_envelope(servo: str) -> None:
    """The planner reads the profile's ratings: every direction's strike keeps the default margin."""
    params = default_parameters()
    assert params.kick.timing == "envelope"
    planner = KickEngine(params=params, servo=servo_profile(servo)).planner
    for direction in (0.0, 30.0, -45.0, 90.0, -135.0, 180.0):
        plan = planner.plan(KickRequest(direction))
        assert plan.envelope is not None and plan.envelope.servo == servo
        assert plan.envelope.margin >= params.limits.envelope_margin - 2e-3, (servo, direction, plan.envelope)
        assert plan.timing is not None and plan.timing.duration_s == pytest.approx(plan.duration_s)


def test_the_default_forward_kick_stays_in_the_envelope_and_goes_two_metres() -> None:
    result = run_kick(KickRequest(0.0))
    m = result.metrics
    assert not m.fell and not m.ground_strike
    assert m.ball_distance_m >= 2.0 and m.direction_error_deg <= 10.0
    assert m.envelope_margin_ratio >= 0.05 - 2e-3 and m.planned_speed_ratio <= 0.95 + 1e-6


def test_the_engine_pitches_the_kick_foot_by_the_plans_pitch() -> None:
    """Two engines fed the same readings, the foot pitch on and off: their kick ankles differ by the plan's pitch.

    The cubics' timing and no envelope bound keep both strikes' T equal (the pitch then changes nothing
    else the engine computes); the readings are those of the robot standing still.
    """
    base = with_overrides(default_parameters(), {"kick.timing": "cubic", "limits.envelope_margin": -2.0})
    flat, pitched = (KickEngine(params=with_overrides(base, {"kick.foot_pitch": lam})) for lam in (0.0, 0.5))
    plan = pitched.start(KickRequest(0.0))
    flat.start(KickRequest(0.0))
    assert plan.timing is not None and abs(plan.timing.start_pitch_rad) > 0.2
    sim = Simulation()
    sim.reset(flat.stand_q)
    sensors = sim.read_sensors()
    ankle = KICK_ANKLE_PITCH[plan.kick_side]
    seen: dict[Phase, list[float]] = {}
    while True:
        a, b = flat.step(sensors), pitched.step(sensors)
        phase = pitched.last.phase if pitched.last is not None else Phase.DONE
        if phase in (Phase.STAND, Phase.DONE):
            break
        t = pitched.last.time_s if pitched.last is not None else 0.0  # the tick just run
        expected = pitched.phase.foot_pitch(t) if pitched.phase is not None else 0.0
        got = b.positions_rad[ankle] - a.positions_rad[ankle]
        seen.setdefault(phase, []).append(got - expected)
        others = np.delete(b.positions_rad - a.positions_rad, ankle)
        assert np.abs(others).max() < 1e-12, phase
    for phase in (Phase.RETRACT, Phase.KICK, Phase.RETURN):
        errors = np.abs(seen[phase])
        assert np.median(errors) < 1e-9, phase  # the speed limit may clamp a tick or two
    assert np.abs(seen[Phase.SHIFT]).max() < 1e-12


def test_a_path_no_time_law_fits_is_refused_instead_of_run_outside_the_envelope() -> None:
    """A path the time law cannot run (a Table 1 run's candidate): one error naming the margin, not a plan beyond it.

    The cubics' timing plans it all the same, stretched 3 × and reported outside (a negative margin).
    """
    odd = with_overrides(default_parameters(), {"kick.duration_s": 0.309, "kick.percent": 0.8077, "kick.via_x": 0.2596,
                                                "kick.via_y": 0.2596, "kick.via_z": 0.2596})
    with pytest.raises(ParameterError, match="envelope_margin") as caught:
        KickEngine(params=odd).planner.plan(KickRequest(0.0))
    assert "\n" not in str(caught.value)
    cubic = KickEngine(params=with_overrides(odd, {"kick.timing": "cubic"})).planner.plan(KickRequest(0.0))
    assert cubic.envelope is not None and cubic.envelope.margin < 0.0 and cubic.envelope.stretch == 3.0
