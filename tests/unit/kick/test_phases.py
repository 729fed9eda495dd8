"""The kick's phase machine (omnikick.kick.phases): one class per phase, typed transitions, durations by phase."""

from __future__ import annotations

import numpy as np
import pytest

from omnikick.kick.engine import KickEngine
from omnikick.kick.parameters import default_parameters
from omnikick.kick.phases import ORDER, Clock, Done, Phase, PhaseTimeline, PostKickStand, Shift, Stand
from omnikick.kick.phases.recover import Recover, Recovered, RecoveredStand
from omnikick.kick.planner import KickRequest
from omnikick.kick.recovery import RecoveryStep

DT = 0.01


@pytest.fixture(scope="module")
def engine() -> KickEngine:
    e = KickEngine()
    e.start(KickRequest(0.0))
    return e


def test_durations_are_addressed_by_phase() -> None:
    p = default_parameters()
    tl = PhaseTimeline.from_parameters(p, 0.9)
    assert tl.duration_of(Phase.SHIFT) == p.phases.shift_s
    assert tl.duration_of(Phase.KICK) == 0.9
    assert tl.duration_of(Phase.SHIFT_BACK) == p.phases.shift_back_s
    assert tl.start_of(Phase.LIFT) == p.phases.shift_s
    assert tl.end_of(Phase.STAND) == pytest.approx(tl.total_s)
    assert tl.at(tl.start_of(Phase.KICK) + 0.1) == (Phase.KICK, pytest.approx(0.1))
    assert tl.at(-1.0)[0] is Phase.IDLE and tl.at(tl.total_s)[0] is Phase.DONE


def test_the_planned_phases_follow_one_another_in_order(engine: KickEngine) -> None:
    assert engine.motion is not None
    phase = Shift(engine.motion)
    kinds = [phase.kind]
    while not isinstance(phase, Done):
        phase = phase.next()
        kinds.append(phase.kind)
    assert tuple(kinds) == (*ORDER, Phase.DONE)


def test_a_phase_ends_when_its_time_is_up(engine: KickEngine) -> None:
    assert engine.motion is not None and engine.timeline is not None
    end = engine.timeline.end_of(Phase.SHIFT)
    shift = Shift(engine.motion)
    assert shift.advanced(Clock(0, end - 1e-9, False)) is shift
    assert shift.advanced(Clock(0, end, False)).kind is Phase.LIFT
    assert shift.advanced(Clock(0, engine.timeline.total_s, False)).kind is Phase.DONE  # runs through all


def test_after_the_stand_the_kick_holds_or_balances(engine: KickEngine) -> None:
    assert engine.motion is not None and engine.timeline is not None
    after = Clock(0, engine.timeline.total_s + 1.0, False)
    done = Stand(engine.motion).advanced(after)
    assert isinstance(done, Done) and done.holds and done.done
    balancing = done.advanced(after._replace(balance_after_kick=True))
    assert isinstance(balancing, PostKickStand) and not balancing.holds
    assert balancing.kind is Phase.STAND and balancing.reported is Phase.DONE and balancing.done
    assert isinstance(balancing.advanced(after), Done)  # switched off again: hold


def test_the_recovery_step_lands_then_holds(engine: KickEngine) -> None:
    assert engine.motion is not None
    start, land = np.array([0.0, 0.1, 0.03]), np.array([-0.06, 0.1, 0.0])
    step = RecoveryStep("back", 100, start, 0.2, land, 20, 150)
    phase = Recover(engine.motion, step, DT, engine.params.recovery)
    np.testing.assert_allclose(phase.target(100 * DT)[0], start)
    sole, yaw = phase.target(120 * DT)
    np.testing.assert_allclose(sole, land, atol=1e-15)
    assert yaw == 0.0 and phase.recovery is step
    assert phase.advanced(Clock(149, 1.49, False)) is phase
    balancing = phase.advanced(Clock(150, 1.50, True))  # the stand's feedback goes on after the step
    assert isinstance(balancing, RecoveredStand) and not balancing.holds and balancing.done
    assert balancing.kind is Phase.STAND and balancing.recovery is step
    np.testing.assert_allclose(balancing.target(2.0)[0], land, atol=1e-15)  # the foot stays where it landed
    held = phase.advanced(Clock(150, 1.50, False))  # the open-loop hold of old, on request
    assert isinstance(held, Recovered) and held.holds and held.recovery is step
    assert isinstance(held.advanced(Clock(151, 1.51, True)), RecoveredStand)
    assert isinstance(balancing.advanced(Clock(151, 1.51, False)), Recovered)
