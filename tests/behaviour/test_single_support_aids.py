"""Aids of single support: the kick foot freed before it lifts, the support hip's gyro damping, FSR contact.

``foot.unload_gain``, ``balance.gyro_damping_hip_pitch_s`` and ``balance.fsr_contact_n``: the law in the
engine, the effect in simulation.

The hip damping's law (offset = gain × pitch rate) is tested with the ankle's in test_engine_safety.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from omnikick.interface import SensorReadings
from omnikick.kick import KickEngine, KickRequest, Phase, default_parameters
from omnikick.kick.parameters import load_parameters, with_overrides
from omnikick.runs.episode import run_kick
from omnikick.sim.simulation import Simulation

LONG_KICK = Path(__file__).resolve().parents[2] / "examples" / "long_kick.toml"


def _smoothstep(s: np.ndarray) -> np.ndarray:
    """The quintic with zero slope and curvature at 0 and 1, from its coefficients."""
    s = np.clip(s, 0.0, 1.0)
    return np.polyval([6.0, -15.0, 10.0, 0.0, 0.0, 0.0], s)


def _sole_heights(overrides: dict[str, float], kick_load_n: float) -> tuple[KickEngine, np.ndarray, list[Phase]]:
    """The kick sole's height target per tick, with the kick foot's four FSRs reading ``kick_load_n`` in all."""
    engine = KickEngine(params=with_overrides(default_parameters(), overrides))
    plan = engine.start(KickRequest(0.0))
    weight = engine.robot.total_mass_kg * engine.robot.gravity_mps2
    kick = np.full(4, kick_load_n / 4.0)
    support = np.full(4, (weight - kick_load_n) / 4.0)
    left, right = (kick, support) if plan.kick_side == "left" else (support, kick)
    q = engine.stand_q.copy()
    heights, phases = [], []
    assert engine.timeline is not None
    for k in range(int(engine.timeline.end_of(Phase.RETRACT) / engine.dt)):
        command = engine.step(SensorReadings(k * engine.dt, q, left.copy(), right.copy()))
        assert engine.last is not None
        heights.append(float(engine.last.kick_sole_target[2]))
        phases.append(engine.last.phase)
        q = command.positions_rad
    return engine, np.array(heights), phases


@pytest.mark.parametrize(("gain", "bound_m", "bounded"), [(0.002, 0.03, False), (0.01, 0.004, True)])
def test_the_sole_rises_with_the_load_it_bears_as_the_reference_moves_over_and_the_lift_starts_from_there(
        gain: float, bound_m: float, bounded: bool) -> None:
    load = 12.0
    engine, z, phases = _sole_heights({"foot.unload_gain": gain, "foot.unload_max_m": bound_m}, load)
    _, z0, _ = _sole_heights({"foot.unload_gain": 0.0}, load)
    assert engine.timeline is not None
    shift_s, lift_s = engine.timeline.duration_of(Phase.SHIFT), engine.timeline.duration_of(Phase.LIFT)
    t = np.arange(len(z)) * engine.dt
    # independent reference: the rise integrates gain × progress of the shift × load, tick by tick, then is bounded
    progress = _smoothstep((t - 0.1 * shift_s) / (0.5 * shift_s))
    in_shift = np.array([p is Phase.SHIFT for p in phases])
    rise = np.minimum(bound_m, np.cumsum(np.where(in_shift, engine.dt * gain * progress * load, 0.0)))
    np.testing.assert_allclose((z - z0)[in_shift], rise[in_shift], atol=1e-12)
    top = rise[in_shift][-1]
    assert top > 0.001
    assert bool(top == bound_m) == bounded  # the second case reaches the bound, the first stays below it
    # the lift fades the rise out with the lift's own smoothstep, and the retraction is untouched
    in_lift = np.array([p is Phase.LIFT for p in phases])
    tau = t[in_lift] - engine.timeline.start_of(Phase.LIFT)
    np.testing.assert_allclose((z - z0)[in_lift], top * (1.0 - _smoothstep(tau / lift_s)), atol=1e-12)
    in_retract = np.array([p is Phase.RETRACT for p in phases])
    np.testing.assert_array_equal(z[in_retract], z0[in_retract])


def test_a_foot_that_bears_nothing_is_not_raised() -> None:
    _, z, _ = _sole_heights({"foot.unload_gain": 0.01}, 0.0)
    _, z0, _ = _sole_heights({"foot.unload_gain": 0.0}, 0.0)
    np.testing.assert_array_equal(z, z0)


def _kick_foot_load_at_lift_off(gain: float) -> tuple[float, float]:
    """The kick foot's true floor load as the lift starts [N], and the lift's largest true CoP error [m].

    On examples/long_kick.toml, the hand-tuned set, whose other fields were tuned without the unloading
    (the defaults unload, and their other fields were searched with it).
    """
    params = with_overrides(load_parameters(LONG_KICK), {"foot.unload_gain": gain})
    loads: list[dict[str, float]] = []
    cops: list[np.ndarray | None] = []

    def on_tick(sim: Simulation) -> None:
        loads.append({side: sim.foot_normal_force_n(side) for side in ("left", "right")})
        cops.append(sim.centre_of_pressure())

    result = run_kick(KickRequest(0.0), params, record=True, on_tick=on_tick)
    kick_loads = [load[result.plan.kick_side] for load in loads]
    trace = result.trace
    assert trace is not None
    phases = [tel.phase for tel in trace.telemetry]
    first_lift = phases.index(Phase.LIFT)
    n = len(phases)  # one on_tick call per control tick
    errors = [float(np.hypot(*(cop[:2] - tel.zmp_ref)))
              for tel, cop, load in zip(trace.telemetry, cops[:n], kick_loads[:n], strict=True)
              if tel.phase is Phase.LIFT and cop is not None and load < 2.0]
    return kick_loads[first_lift], max(errors)


def test_in_simulation_the_kick_foot_is_free_before_it_lifts_and_the_lift_keeps_the_zmp_closer() -> None:
    """Off, the kick foot still bears a third of the weight when it lifts; on, almost nothing."""
    load_off, error_off = _kick_foot_load_at_lift_off(0.0)
    load_on, error_on = _kick_foot_load_at_lift_off(0.003)
    assert load_off > 10.0
    assert load_on < 3.0
    assert error_on < 0.6 * error_off


def _torso_pitch_spread_deg(gain: float) -> float:
    """Standard deviation of the torso's true pitch from the strike to the end of single support [deg]."""
    params = with_overrides(default_parameters(), {"balance.gyro_damping_hip_pitch_s": gain})
    pitches: list[float] = []

    def on_tick(sim: Simulation) -> None:
        rot = sim.truth().torso_rot
        pitches.append(math.atan2(-rot[2, 0], rot[0, 0]))

    trace = run_kick(KickRequest(0.0), params, record=True, on_tick=on_tick).trace
    assert trace is not None
    phases = [tel.phase for tel in trace.telemetry]
    after_strike = [p for p, phase in zip(pitches[:len(phases)], phases, strict=True)
                    if phase in (Phase.KICK, Phase.RETURN, Phase.PUT_DOWN)]
    return math.degrees(float(np.std(after_strike)))


def test_in_simulation_the_support_hip_damping_calms_the_torso_after_the_strike() -> None:
    """Measured (datasheet servos): 0.65° without, 0.52° with a gain of 0.04 s (legacy servos: 0.98°, 0.67°)."""
    assert _torso_pitch_spread_deg(0.04) < 0.85 * _torso_pitch_spread_deg(0.0)


def _measured_zmp(contact_n: float, kick_reading_n: float) -> np.ndarray:
    """The engine's FSR ZMP at the stand pose, support foot 12 N per sensor, kick foot ``kick_reading_n`` each."""
    engine = KickEngine(params=with_overrides(default_parameters(), {"balance.fsr_contact_n": contact_n}))
    plan = engine.start(KickRequest(0.0))
    support, kick = np.full(4, 12.0), np.full(4, kick_reading_n)
    left, right = (kick, support) if plan.kick_side == "left" else (support, kick)
    _, zmp = engine.measurement.step(SensorReadings(0.0, engine.stand_q.copy(), left, right),
                                     engine.posture.upper_moment)
    assert zmp is not None
    return zmp


def test_a_foot_below_the_contact_load_adds_nothing_to_the_measured_zmp() -> None:
    """A kick foot reading 0.5 N per sensor (its offsets, in the air): ignored at 3 N, pulls the ZMP at 0."""
    free = _measured_zmp(0.0, 0.0)
    np.testing.assert_array_equal(_measured_zmp(3.0, 0.5), free)
    pulled = _measured_zmp(0.0, 0.5)
    assert pulled[1] - free[1] > 0.002  # towards the left (kick) foot: 2 N of 50 N, 0.1 m away
    np.testing.assert_array_equal(_measured_zmp(3.0, 1.0), _measured_zmp(0.0, 1.0))  # 4 N in all: it counts
