"""The engine never emits an unsafe command, whatever it is fed (issue 5, item 4).

Property tests (hypothesis): after ``start(KickRequest(direction))`` the engine is
fed a whole kick's worth of sensor readings — a nominal stream (the joints read
back as commanded, the weight on the support foot in single support) into which
random corruptions are injected: NaN, ±inf, huge values, arrays of the wrong
shape or missing, sudden jumps. Every command must be finite, within the joint
limits, within the speed limits of the previous command, with both
HipYawPitch equal, and the kick must still end. With ``zmp_feedback_gain = 0``
the sensors only enter the command through the lateral feedback, so the
properties are also checked with the feedback on both axes and the gyro damping on.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import cache

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from omnikick.errors import OutOfReachError, ParameterError
from omnikick.interface import JointCommand, SensorReadings
from omnikick.kick.engine import KickEngine
from omnikick.kick.parameters import KickParameters, default_parameters, with_overrides
from omnikick.kick.phases import Phase, PhaseTimeline
from omnikick.kick.planner import KickRequest
from omnikick.kick.sensor_guard import guard_sensors
from omnikick.kick.stages.ankle import RollShares, after_strike_share, roll_shares
from omnikick.robot.nao import JOINT_INDEX, JOINT_NAMES, nao_h25
from omnikick.robot.servos import DEFAULT_SERVO, servo_profile

SINGLE_SUPPORT = frozenset({"lift", "retract", "kick", "return", "put_down"})
DIRECTIONS_DEG = (0.0, 40.0, 90.0, -120.0, 180.0)  # a few, so the planner's kick limits stay cached
FEEDBACK_GAINS = (0.0, 0.5)
FIELDS = ("joint_positions_rad", "fsr_left_n", "fsr_right_n", "gyro_radps", "accel_mps2", "torso_roll_pitch_rad",
          "time_s")
KINDS = ("fill", "element", "wrong_shape", "missing", "jump")
SPEED_TOLERANCE_RAD = 1e-9
SAFETY = settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: Room for a recovery step that sensors reading a push start (landing, shift and hold: under 2 s).
RECOVERY_TICKS = 200
Corruption = tuple[int, int, str, str, float, int]  # start tick, ticks, field, kind, value, element
Feed = Callable[[int, SensorReadings], SensorReadings]


@cache
def engine(gain: float) -> KickEngine:
    """The engine with the balance feedback at ``gain``; with the feedback on, the gyro damping is on too.

    With ``gain`` 0 every use of the sensors is off (the ankle ZMP control, the hip's gyro damping, the
    kick foot's unloading, its landing and its encoder feedback), so the engine runs the plan open loop.
    """
    if gain > 0.0:
        return KickEngine(None, with_overrides(default_parameters(), {
            "balance.zmp_feedback_gain": gain, "balance.gyro_damping_pitch_s": 0.08,
            "balance.gyro_damping_roll_s": 0.08}))
    return KickEngine(None, with_overrides(default_parameters(), {
        "balance.zmp_feedback_gain": 0.0, "balance.gyro_damping_pitch_s": 0.0, "balance.gyro_damping_roll_s": 0.0,
        "balance.gyro_damping_roll_after_s": 0.0, "balance.gyro_damping_roll_kick_nms": 0.0,
        "balance.gyro_damping_hip_pitch_s": 0.0, "balance.ankle_zmp_gain": 0.0, "foot.unload_gain": 0.0,
        "foot.hold_landing": "off", "recovery.step": "off", "foot.hip_yaw_feedback": 0.0,
        "foot.strike_tracking": 0.0}))


def nominal(engine_: KickEngine, tick: int, command: JointCommand, kick_side: str) -> SensorReadings:
    """Joints read back as commanded; 6 N per FSR in double support, 12 N on the support foot in single support."""
    left, right = np.full(4, 6.0), np.full(4, 6.0)
    if command.phase in SINGLE_SUPPORT:
        kick, support = (left, right) if kick_side == "left" else (right, left)
        kick[:] = 0.0
        support[:] = 12.0
    return SensorReadings(tick * engine_.dt, command.positions_rad.copy(), left, right)


def corrupt(reading: SensorReadings, field: str, kind: str, value: float, element: int) -> None:
    """Damage one field of ``reading`` in place."""
    current = getattr(reading, field)
    if field == "time_s":
        reading.time_s = value if kind != "missing" else None  # type: ignore[assignment]
        return
    array = np.atleast_1d(np.array(current if current is not None else np.nan, dtype=float))
    if array.size == 0:  # an earlier corruption emptied the field: put one value in it
        array = np.array([value])
    if kind == "fill":
        array[:] = value
    elif kind == "element":
        array[element % array.size] = value
    elif kind == "wrong_shape":
        array = np.full(element % (array.size + 3) if element % (array.size + 3) != array.size else 0, value)
    elif kind == "missing":
        setattr(reading, field, None)
        return
    elif kind == "jump":
        array = array + (value if math.isfinite(value) else 3.0)
    setattr(reading, field, array)


def run_kick_open(engine_: KickEngine, direction_deg: float, corruptions: Sequence[Corruption],
                  feed: Feed | None = None) -> list[JointCommand]:
    """All commands of one kick with the corrupted nominal stream; ``feed`` may transform each reading."""
    plan = engine_.start(KickRequest(direction_deg))
    assert engine_.timeline is not None
    # the timetable, then at most still_wait_max_s of standing until the robot counts as still
    wait_s = engine_.params.balance.still_wait_max_s
    ticks = int(math.ceil((engine_.timeline.total_s + wait_s) / engine_.dt)) + 5 + RECOVERY_TICKS
    previous = JointCommand(engine_.stand_q.copy(), np.ones(len(JOINT_NAMES)), "idle")
    commands = [previous]
    for tick in range(ticks):
        reading = nominal(engine_, tick, previous, plan.kick_side)
        for start, length, field, kind, value, element in corruptions:
            if start <= tick < start + length:
                corrupt(reading, field, kind, value, element)
        if feed is not None:
            reading = feed(tick, reading)
        previous = engine_.step(reading)
        commands.append(previous)
        if previous.done:
            break
    return commands


def assert_safe(engine_: KickEngine, commands: Sequence[JointCommand]) -> None:
    lower, upper = engine_.robot.lower_limits_rad, engine_.robot.upper_limits_rad
    max_step = engine_.robot.max_speeds_radps * engine_.dt + SPEED_TOLERANCE_RAD
    for k in range(1, len(commands)):
        q, q_prev = commands[k].positions_rad, commands[k - 1].positions_rad
        assert q.shape == (len(JOINT_NAMES),)
        assert np.all(np.isfinite(q)), f"tick {k}: non-finite target {q}"
        assert np.all(q >= lower) and np.all(q <= upper), f"tick {k}: target outside the joint limits"
        over = np.abs(q - q_prev) - max_step
        assert np.all(over <= 0.0), f"tick {k}: {JOINT_NAMES[int(np.argmax(over))]} exceeds its speed limit"
        assert q[JOINT_INDEX["RHipYawPitch"]] == q[JOINT_INDEX["LHipYawPitch"]], f"tick {k}: HipYawPitch differ"
        assert np.all(np.isfinite(commands[k].stiffness))
    assert commands[-1].done, "the kick did not end"


values = st.one_of(st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 1e308, 0.0]),
                   st.floats(-1e6, 1e6, allow_nan=False))
corruptions = st.lists(st.tuples(st.integers(0, 360), st.integers(1, 60), st.sampled_from(FIELDS),
                                 st.sampled_from(KINDS), values, st.integers(0, 30)), max_size=6)


@SAFETY
@given(direction=st.sampled_from(DIRECTIONS_DEG), gain=st.sampled_from(FEEDBACK_GAINS), damage=corruptions)
def test_commands_stay_safe_whatever_the_sensors_say(direction: float, gain: float,
                                                     damage: list[Corruption]) -> None:
    e = engine(gain)
    assert_safe(e, run_kick_open(e, direction, damage))


@SAFETY
@given(direction=st.sampled_from(DIRECTIONS_DEG), gain=st.sampled_from(FEEDBACK_GAINS),
       seed=st.integers(0, 2**32 - 1))
def test_commands_stay_safe_on_random_garbage(direction: float, gain: float, seed: int) -> None:
    """Every field of every reading drawn at random, many of them non-finite or of a wrong shape."""
    rng = np.random.default_rng(seed)
    specials = np.array([np.nan, np.inf, -np.inf, 1e300, -1e300])

    def garbage(tick: int, reading: SensorReadings) -> SensorReadings:
        def draw(size: int) -> np.ndarray | None:
            choice = rng.integers(4)
            if choice == 0:
                return None
            n = size if choice < 3 else int(rng.integers(0, 30))
            out = rng.normal(0.0, 10.0 ** rng.integers(-2, 6), n)
            mask = rng.random(n) < 0.3
            out[mask] = rng.choice(specials, int(mask.sum()))
            return out
        return SensorReadings(float(rng.choice([tick * 0.01, np.nan, -1e9])), draw(26), draw(4), draw(4),  # type: ignore[arg-type]
                              draw(3), draw(3), draw(2))

    e = engine(gain)
    assert_safe(e, run_kick_open(e, direction, [], feed=garbage))


def test_no_sensors_at_all_falls_back_to_the_model() -> None:
    """All readings NaN: with the feedback on, the engine runs the plan exactly as with the feedback off."""
    def dead(tick: int, reading: SensorReadings) -> SensorReadings:
        return SensorReadings(math.nan, np.full(26, np.nan), np.full(4, np.nan), np.full(4, np.nan))

    with_feedback = run_kick_open(engine(0.5), 0.0, [], feed=dead)
    open_loop = run_kick_open(engine(0.0), 0.0, [])
    assert len(with_feedback) == len(open_loop)
    for a, b in zip(with_feedback, open_loop, strict=True):
        np.testing.assert_allclose(a.positions_rad, b.positions_rad, atol=1e-12)


def _out_of_range_fsr(value: float) -> Feed:
    """The support foot's FSRs read ``value`` during 10 ticks of single support (the kick phase)."""
    def feed(tick: int, reading: SensorReadings) -> SensorReadings:
        if 150 <= tick < 160:
            reading.fsr_right_n = np.array([value, value, 0.0, 0.0])
        return reading
    return feed


def test_fsr_beyond_its_range_reads_as_saturated() -> None:
    """A reading above the FSR's 25 N means "at least 25 N": used at the range (not dropped), and flagged."""
    e = engine(0.5)
    beyond = run_kick_open(e, 0.0, [], feed=_out_of_range_fsr(1e300))
    flagged = [c.telemetry.fsr_saturated if getattr(c, "telemetry", None) is not None else 0 for c in beyond]
    at_range = run_kick_open(e, 0.0, [], feed=_out_of_range_fsr(e.robot.fsr_max_n))
    missing = run_kick_open(e, 0.0, [], feed=_out_of_range_fsr(math.nan))
    for a, b in zip(beyond, at_range, strict=True):
        np.testing.assert_allclose(a.positions_rad, b.positions_rad, atol=1e-12)
    assert max(flagged) == 2 and sum(f > 0 for f in flagged) == 10  # the 10 ticks of two sensors at the rail
    differs = max(float(np.max(np.abs(a.positions_rad - b.positions_rad))) for a, b in zip(beyond, missing,
                                                                                          strict=True))
    assert differs > 1e-6  # a saturated sensor is a measurement, a missing one is not


def test_guard_sensors_keeps_plausible_readings() -> None:
    e = engine(0.0)
    reading = SensorReadings(0.5, e.stand_q.copy(), np.array([1.0, 2.0, 3.0, 25.0]), np.zeros(4),
                             np.array([0.1, -0.2, 0.0]), np.array([0.0, 0.0, 9.81]), np.array([0.01, 0.0]))
    out = guard_sensors(reading, e.robot)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(out, name), getattr(reading, name))
    broken = SensorReadings(0.5, e.stand_q + 3.0, np.array([-5.0, -0.5, np.inf, 26.0]), None,  # type: ignore[arg-type]
                            np.zeros(2), np.array([0.0, np.nan, 9.81]))
    out = guard_sensors(broken, e.robot)
    assert np.all(np.isnan(out.joint_positions_rad))
    # beyond the noise below 0: dropped; within it: unloaded; infinite: dropped; above the range: at the range
    np.testing.assert_array_equal(out.fsr_left_n, [np.nan, 0.0, np.nan, e.robot.fsr_max_n])
    assert out.fsr_right_n.shape == (4,) and np.all(np.isnan(out.fsr_right_n))
    assert out.gyro_radps.shape == (3,) and np.all(np.isnan(out.gyro_radps))
    np.testing.assert_array_equal(np.isnan(out.accel_mps2), [False, True, False])


def test_guard_drops_readings_beyond_the_imus_range() -> None:
    """A gyro of ±1e6 rad/s or a tilt of 100 rad cannot come from a NAO: dropped like NaN, component-wise."""
    from omnikick.kick.sensor_guard import ACCEL_RANGE_MPS2, GYRO_RANGE_RADPS, RANGE_SLACK

    e = engine(0.0)
    at_rail = RANGE_SLACK * GYRO_RANGE_RADPS  # a saturated gyro still says "at least this"
    wild = SensorReadings(0.5, e.stand_q.copy(), np.full(4, 5.0), np.full(4, 5.0),
                          np.array([1e6, -at_rail, 0.2]), np.array([0.0, 3.0 * ACCEL_RANGE_MPS2, 9.81]),
                          np.array([100.0, 0.02]))
    out = guard_sensors(wild, e.robot)
    np.testing.assert_array_equal(np.isnan(out.gyro_radps), [True, False, False])
    np.testing.assert_array_equal(np.isnan(out.accel_mps2), [False, True, False])
    np.testing.assert_array_equal(np.isnan(out.torso_roll_pitch_rad), [True, False])
    np.testing.assert_array_equal(out.joint_positions_rad, wild.joint_positions_rad)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(direction=st.floats(-720.0, 720.0, allow_nan=False, allow_infinity=False),
       ball=st.none() | st.tuples(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4)),
       foot=st.sampled_from(["left", "right", "auto"]))
def test_valid_requests_plan_or_raise_a_typed_error(direction: float, ball: tuple[float, float] | None,
                                                    foot: str) -> None:
    e = engine(0.0)
    try:
        plan = e.start(KickRequest(direction, ball, foot))  # type: ignore[arg-type]
    except (OutOfReachError, ParameterError) as error:
        assert str(error)
        if isinstance(error, OutOfReachError):
            assert error.distance_m > 0.0
        return
    assert plan.kick_side in ("left", "right")
    assert np.all(np.isfinite(plan.ball_xy_m))
    assert foot == "auto" or plan.kick_side == foot


@pytest.mark.parametrize("direction", [math.nan, math.inf, -math.inf, "90", None])
def test_non_finite_or_non_numeric_direction_is_a_parameter_error(direction: object) -> None:
    with pytest.raises(ParameterError, match="direction") as info:
        KickRequest(direction)  # type: ignore[arg-type]
    assert info.value.field == "direction_deg"


def spun_and_still(params: KickParameters, rate: np.ndarray) -> tuple[list[JointCommand], list[JointCommand]]:
    """The commands of one forward kick with the gyrometer reading ``rate`` (3,) [rad/s] every tick, and without."""

    def spin(tick: int, reading: SensorReadings) -> SensorReadings:
        reading.gyro_radps = rate.copy()
        return reading

    return (run_kick_open(KickEngine(None, params), 0.0, [], feed=spin),
            run_kick_open(KickEngine(None, params), 0.0, []))


def test_gyro_damping_offsets_the_support_ankle_against_the_rocking() -> None:
    """A forward pitch rate raises the support ankle's pitch command by gain × rate, a roll rate its roll."""
    gain = 0.05
    params = with_overrides(default_parameters(), {"balance.gyro_damping_pitch_s": gain,  # alone: no ZMP feedback
                                                   "balance.gyro_damping_roll_s": gain,
                                                   "balance.gyro_damping_roll_after_s": gain,
                                                   "balance.gyro_damping_roll_kick_nms": 0.0,
                                                   "balance.gyro_damping_hip_pitch_s": 0.0,
                                                   "balance.zmp_feedback_gain": 0.0, "balance.ankle_zmp_gain": 0.0,
                                                   "foot.hold_landing": "off"})  # these would follow the offset legs
    rate = np.array([0.2, 0.3, 0.0])  # rad/s about the torso's x and y (the kick has no torso yaw)

    damped, plain = spun_and_still(params, rate)
    support = "R"  # a forward kick with the left foot
    pitch, roll = JOINT_INDEX[f"{support}AnklePitch"], JOINT_INDEX[f"{support}AnkleRoll"]
    for a, b in zip(damped[5:-2], plain[5:-2], strict=True):
        assert a.positions_rad[pitch] - b.positions_rad[pitch] == pytest.approx(gain * rate[1], abs=1e-9)
        assert a.positions_rad[roll] - b.positions_rad[roll] == pytest.approx(gain * rate[0], abs=1e-9)
        others = [i for i in range(len(JOINT_NAMES)) if i not in (pitch, roll)]
        np.testing.assert_allclose(a.positions_rad[others], b.positions_rad[others], atol=1e-12)


def test_the_roll_damping_changes_to_its_after_strike_gain_from_the_return_on() -> None:
    """The support ankle's roll gain goes from gyro_damping_roll_s to ..._after_s, the kick ankle's from 0 to its own.

    The support ankle's changes from the return on; the kick ankle's once both feet are down, to
    gyro_damping_roll_kick_nms ÷ its servo's stiffness (``datasheet``: 83.8 N·m/rad). Each tick's roll
    command moves by that gain × the roll rate against the same kick without the rate.
    """
    before, after, damping = 0.03, 0.11, 6.0
    kick = damping / servo_profile(DEFAULT_SERVO).joint(nao_h25().joint("LAnkleRoll")).kp
    assert kick == pytest.approx(6.0 / 83.8, rel=1e-3)
    params = with_overrides(default_parameters(), {"balance.gyro_damping_pitch_s": 0.0,
                                                   "balance.gyro_damping_roll_s": before,
                                                   "balance.gyro_damping_roll_after_s": after,
                                                   "balance.gyro_damping_roll_kick_nms": damping,
                                                   "balance.gyro_damping_hip_pitch_s": 0.0,
                                                   "balance.zmp_feedback_gain": 0.0, "balance.ankle_zmp_gain": 0.0,
                                                   "foot.hold_landing": "off"})
    rate = np.array([0.4, 0.0, 0.0])  # rad/s about the torso's x

    damped, plain = spun_and_still(params, rate)
    roll, kick_roll = JOINT_INDEX["RAnkleRoll"], JOINT_INDEX["LAnkleRoll"]  # a forward kick stands on the right foot
    seen, blended, kick_blended = set(), [], []
    for a, b in zip(damped[5:-2], plain[5:-2], strict=True):
        gain = (a.positions_rad[roll] - b.positions_rad[roll]) / rate[0]
        kick_gain = (a.positions_rad[kick_roll] - b.positions_rad[kick_roll]) / rate[0]
        if a.phase == "return":  # blended in over foot.return_blend_s
            blended.append(gain)
        else:
            assert gain == pytest.approx(after if a.phase in ("put_down", "shift_back", "stand") else before,
                                         abs=1e-8), a.phase
        if a.phase == "shift_back":  # blended in over the same time
            kick_blended.append(kick_gain)
        else:
            assert kick_gain == pytest.approx(kick if a.phase == "stand" else 0.0, abs=1e-8), a.phase
        seen.add(a.phase)
    assert {"shift", "kick", "return", "shift_back", "stand"} <= seen
    assert np.all(np.diff(blended) >= -1e-9) and before - 1e-9 <= blended[0] < blended[-1]
    assert blended[-1] == pytest.approx(after, abs=1e-8)  # the blend is shorter than the return
    assert np.all(np.diff(kick_blended) >= -1e-9) and -1e-9 <= kick_blended[0] < kick_blended[-1]
    assert kick_blended[-1] == pytest.approx(kick, abs=1e-8)


def test_after_strike_share_is_a_smoothstep_over_the_returns_blend() -> None:
    """0 before the return, 10 s³ − 15 s⁴ + 6 s⁵ of the blend's fraction s in it, 1 after."""
    params = default_parameters()
    timeline = PhaseTimeline.from_parameters(params)
    start, blend = timeline.start_of(Phase.RETURN), 0.2
    for s in (0.0, 0.25, 0.5, 0.8, 1.0):
        expected = 10 * s**3 - 15 * s**4 + 6 * s**5
        assert after_strike_share(Phase.RETURN, start + s * blend, timeline, blend) == pytest.approx(expected)
    assert after_strike_share(Phase.RETURN, start + 2 * blend, timeline, blend) == 1.0
    assert after_strike_share(Phase.KICK, start - 0.01, timeline, blend) == 0.0
    assert after_strike_share(Phase.SHIFT, 0.1, timeline, blend) == 0.0
    for later in (Phase.PUT_DOWN, Phase.SHIFT_BACK, Phase.STAND):
        assert after_strike_share(later, start, timeline, blend) == 1.0


def test_the_kick_ankles_roll_share_is_a_smoothstep_over_the_shift_back() -> None:
    """0 before both feet are down, the smoothstep of the shift back's first foot.return_blend_s in it, 1 after.

    0 also in the stand after a push-recovery step, which has no shift back to blend it in.
    """
    timeline = PhaseTimeline.from_parameters(default_parameters())
    start, blend = timeline.start_of(Phase.SHIFT_BACK), 0.3
    for s in (0.0, 0.3, 0.6, 1.0):
        expected = 10 * s**3 - 15 * s**4 + 6 * s**5
        assert roll_shares(Phase.SHIFT_BACK, start + s * blend, timeline, blend).kick == pytest.approx(expected)
    assert roll_shares(Phase.STAND, start, timeline, blend) == RollShares(1.0, 1.0)
    for before in (Phase.SHIFT, Phase.KICK, Phase.RETURN, Phase.PUT_DOWN, Phase.RECOVER):
        assert roll_shares(before, start + blend, timeline, blend).kick == 0.0
    assert roll_shares(Phase.SHIFT_BACK, start + blend, timeline, blend).support == 1.0
    assert roll_shares(Phase.STAND, start, timeline, blend, after_step=True) == RollShares(1.0, 0.0)  # a step's stand


@pytest.mark.parametrize("gain", [0.04, -0.03])
def test_hip_gyro_damping_offsets_the_support_hip_pitch_by_gain_times_the_pitch_rate(gain: float) -> None:
    """Only the support hip's pitch command moves, by gain × the torso's pitch rate; the roll rate does nothing."""
    params = with_overrides(default_parameters(), {"balance.gyro_damping_hip_pitch_s": gain,
                                                   "balance.gyro_damping_pitch_s": 0.0,
                                                   "balance.gyro_damping_roll_s": 0.0,
                                                   "balance.gyro_damping_roll_after_s": 0.0,
                                                   "balance.gyro_damping_roll_kick_nms": 0.0,
                                                   "balance.zmp_feedback_gain": 0.0, "balance.ankle_zmp_gain": 0.0,
                                                   "foot.hold_landing": "off"})  # these would follow the offset legs
    rate = np.array([0.5, 0.2, 0.0])  # rad/s about the torso's x and y

    damped, plain = spun_and_still(params, rate)
    hip = JOINT_INDEX["RHipPitch"]  # a forward kick stands on the right foot
    others = [i for i in range(len(JOINT_NAMES)) if i != hip]
    for a, b in zip(damped[5:-2], plain[5:-2], strict=True):
        assert a.positions_rad[hip] - b.positions_rad[hip] == pytest.approx(gain * rate[1], abs=1e-9)
        np.testing.assert_allclose(a.positions_rad[others], b.positions_rad[others], atol=1e-12)


def test_ankle_zmp_control_turns_the_support_ankle_against_a_zmp_on_the_toes() -> None:
    """Support FSRs loaded on the front pair only (ZMP ahead of the desired one): the ankle pitch command backs off."""
    params = with_overrides(default_parameters(), {"balance.ankle_zmp_gain": 10.0, "balance.zmp_feedback_gain": 0.0,
                                                   "balance.gyro_damping_pitch_s": 0.0,
                                                   "balance.gyro_damping_roll_s": 0.0,
                                                   "balance.gyro_damping_roll_after_s": 0.0,
                                                   "balance.gyro_damping_roll_kick_nms": 0.0})

    def toes(tick: int, reading: SensorReadings) -> SensorReadings:
        if reading.fsr_right_n is not None and float(np.sum(reading.fsr_left_n)) == 0.0:  # single support on R
            reading.fsr_right_n = np.array([24.0, 24.0, 0.0, 0.0])  # FL, FR, RL, RR
        return reading

    on_toes = run_kick_open(KickEngine(None, params), 0.0, [], feed=toes)
    plain = run_kick_open(KickEngine(None, params), 0.0, [])
    pitch = JOINT_INDEX["RAnklePitch"]
    diffs = np.array([a.positions_rad[pitch] - b.positions_rad[pitch]
                      for a, b in zip(on_toes, plain, strict=True) if a.phase == "kick"])
    assert diffs.size and np.all(diffs < 0.0)  # pitch (toes down) lowered: less pressure on the toes


def test_capture_point_feedback_moves_the_com_target_back_from_a_push() -> None:
    params = with_overrides(default_parameters(), {"balance.dcm_feedback_x": 0.5, "balance.dcm_feedback_y": 0.25,
                                                   "balance.dcm_deadband_m": 0.0})
    e = KickEngine(None, params)
    e.start(KickRequest(0.0))
    planned = e.preview.state
    e.observer.reset(planned[0])
    assert np.allclose(e.capture_point.step(planned, e.observer.state, sensors_usable=True), 0.0)
    pushed = planned.copy()
    pushed[1] += np.array([0.2, -0.1])  # the estimate runs ahead and to the right of the plan
    e.observer.set_state(pushed)
    omega = math.sqrt(e.robot.gravity_mps2 / params.balance.com_height_m)
    offset = e.capture_point.step(planned, e.observer.state, sensors_usable=True)
    np.testing.assert_allclose(offset, [-0.5 * 0.2 / omega, 0.25 * 0.1 / omega])
    assert np.allclose(e.capture_point.step(planned, e.observer.state, sensors_usable=False), 0.0)


@pytest.mark.parametrize("overrides", [{}, {"balance.zmp_feedback_x_fraction": 0.5, "balance.com_feedback_x_fraction": 0.3,
                                            "balance.ankle_zmp_gain": 5.0, "balance.zmp_feedback_gain": 0.6},
                                       {"foot.yaw_servo_lead": 0.5}])  # the yaw lead on: two compiled calls a tick
def test_fused_tick_gives_the_same_commands_as_the_step_by_step_code(overrides: dict) -> None:
    """The stages are the compiled tick's oracle: the same commands, to rounding (today: bit for bit)."""
    params = with_overrides(default_parameters(), overrides)
    rng = np.random.default_rng(3)
    noise = rng.normal(0.0, 1.0, (400, 8))

    def noisy(tick: int, reading: SensorReadings) -> SensorReadings:
        reading.fsr_left_n = np.clip(np.asarray(reading.fsr_left_n) + noise[tick % 400, :4], 0.0, 25.0)
        reading.fsr_right_n = np.clip(np.asarray(reading.fsr_right_n) + noise[tick % 400, 4:], 0.0, 25.0)
        reading.gyro_radps = 0.05 * noise[tick % 400, :3]
        return reading

    fused = run_kick_open(KickEngine(None, params), 30.0, [], feed=noisy)
    stepwise = run_kick_open(KickEngine(None, params, fused=False), 30.0, [], feed=noisy)  # stage by stage
    assert len(fused) == len(stepwise)
    for a, b in zip(fused, stepwise, strict=True):
        np.testing.assert_allclose(a.positions_rad, b.positions_rad, rtol=0.0, atol=1e-9)
