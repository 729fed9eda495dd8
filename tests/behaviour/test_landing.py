"""``foot.hold_landing``: after the put-down the kick foot's target is where it landed, not the plan's spot.

The support leg's sag sets the kick foot down a few millimetres off its planned rest spot. The
engine measures the landing through the encoders (its own forward kinematics); MuJoCo's site
positions are the independent reference. A stand pose that ignored the landing would squeeze the
feet against the floor's friction: they creep apart for seconds.

The engine's sag compensation (``balance.sag_compensation_s``) takes most of the sag out (the foot
lands within about 0.5 mm of its spot with it); these tests turn it off, so that the foot lands
off its spot as it does on a servo that sags more than the compensation can take out.
"""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.interface import JointCommand
from omnikick.kick import KickEngine, KickRequest, Phase, default_parameters
from omnikick.kick.parameters import with_overrides
from omnikick.kinematics.forward import leg_angles
from omnikick.runs.episode import SETTLE_S, STAND_AFTER_S
from omnikick.sim.simulation import Simulation


def _kick(hold: str, direction_deg: float) -> dict[str, object]:
    """One kick closed loop, then ``STAND_AFTER_S`` holding the last command; what the tests look at."""
    engine = KickEngine(params=with_overrides(default_parameters(), {"foot.hold_landing": hold,
                                                                     "balance.sag_compensation_s": 0.0}))
    plan = engine.start(KickRequest(direction_deg))
    sim = Simulation(control_dt_s=engine.dt, ball_xy=(float(plan.ball_xy_m[0]), float(plan.ball_xy_m[1])))
    sim.reset(engine.stand_q)
    sim.apply(JointCommand(engine.stand_q.copy(), np.ones_like(engine.stand_q), Phase.IDLE.value))
    for _ in range(round(SETTLE_S / engine.dt)):
        sim.step()
    kick, sup = plan.kick_side, plan.support_side
    landed_true = None
    command = None
    while command is None or not command.done:
        command = engine.step(sim.read_sensors())
        if landed_true is None and engine.last is not None and engine.last.phase is Phase.SHIFT_BACK:
            # the place the engine measured, in the support sole's frame (the support foot has not turned)
            landed_true = sim.sole_position(kick) - sim.sole_position(sup)
        sim.apply(command)
        sim.step()
    gap_done = sim.sole_position(kick) - sim.sole_position(sup)
    for _ in range(round(STAND_AFTER_S / engine.dt)):
        sim.step()
    gap_after = sim.sole_position(kick) - sim.sole_position(sup)
    assert not sim.fell()
    q = command.positions_rad  # where the last command puts the kick sole, relative to the support sole
    r_sup, p_sup = engine.kin.sole_in_torso(sup, leg_angles(q, sup))
    _, p_kick = engine.kin.sole_in_torso(kick, leg_angles(q, kick))
    return {"engine": engine, "plan": plan, "landed_true": landed_true, "creep": gap_after - gap_done,
            "commanded_gap": r_sup.T @ (p_kick - p_sup)}


@pytest.fixture(scope="module")
def held() -> dict[str, object]:
    return _kick("on", 0.0)


def test_the_measured_landing_matches_the_simulators_foot_places(held: dict[str, object]) -> None:
    engine, plan = held["engine"], held["plan"]
    assert isinstance(engine, KickEngine) and engine.landing.offset_m is not None
    planned_gap = plan.kick_start_m - plan.support_sole_m  # type: ignore[attr-defined]
    true_offset = np.asarray(held["landed_true"])[:2] - planned_gap[:2]
    assert np.linalg.norm(true_offset) > 0.003  # the foot does land off the plan (6 mm in, measured)
    np.testing.assert_allclose(engine.landing.offset_m, true_offset, atol=0.0005)


def test_the_final_command_puts_the_kick_foot_where_it_landed(held: dict[str, object]) -> None:
    landed = np.asarray(held["landed_true"])
    np.testing.assert_allclose(np.asarray(held["commanded_gap"])[:2], landed[:2], atol=0.0015)


@pytest.mark.parametrize("direction", [0.0, 90.0])
def test_holding_the_landing_stops_the_feet_creeping_after_the_kick(direction: float) -> None:
    """Over the 2 s after the kick the feet creep less than 0.3 mm; back to the plan's spot they creep 1 mm and more."""
    held_creep = float(np.linalg.norm(np.asarray(_kick("on", direction)["creep"])[:2]))
    planned_creep = float(np.linalg.norm(np.asarray(_kick("off", direction)["creep"])[:2]))
    assert held_creep < 0.0003
    assert planned_creep > 0.0006
