"""Kick parameters: typed, nested, frozen, loaded from TOML in layers that fail on unknown keys.

The values live in ONE place, the packaged ``default_params.toml``; a user or
study file overrides some of them (:func:`load_parameters`). The valid range (or
set of choices) of every field lives in ONE table as well: the ``Annotated``
metadata of the section dataclasses below. Validation, the error messages and
the optimizer's bounds (:data:`FIELD_RANGES`) are all derived from it.

Fields are addressed by dotted names ``"<section>.<field>"``, e.g.
``"kick.duration_s"``, in :func:`with_overrides`, :data:`FIELD_RANGES` and in the
``field`` attribute of the :class:`~omnikick.errors.ParameterError` raised.

Frames: offsets are in the support foot's sole frame (origin below the ankle on
the floor, x forward, y left, z up) unless a field says otherwise.
"""

from __future__ import annotations

import os
import tempfile
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, ClassVar, TypeVar, get_args, get_type_hints

import numpy as np
import tomli_w

from omnikick.errors import ParameterError

#: Version of the parameter file format; written to every file, checked when a file states one.
FORMAT_VERSION = 1
_VERSION_KEY = "format_version"
_DEFAULTS_RESOURCE = ("kick", "default_params.toml")


@dataclass(frozen=True)
class Range:
    """Closed interval ``[low, high]`` of a numeric field, in the field's unit."""

    low: float
    high: float


@dataclass(frozen=True)
class Choice:
    """The allowed values of a string field."""

    options: tuple[str, ...]


@dataclass(frozen=True)
class FieldSpec:
    """One parameter: dotted ``name``, Python ``kind`` (float, int or str) and its ``Range`` or ``Choice``."""

    name: str
    kind: type
    constraint: Range | Choice

    def describe(self) -> str:
        """The valid values as text, e.g. ``"[0.05, 0.95]"`` or ``"one of 'exact', 'two-link'"``."""
        if isinstance(self.constraint, Range):
            return f"[{self.constraint.low:g}, {self.constraint.high:g}]"
        return "one of " + ", ".join(repr(option) for option in self.constraint.options)

    def check(self, value: object) -> float | int | str:
        """``value`` converted to ``kind`` (an int is accepted for a float), or a :class:`ParameterError`.

        Booleans are not numbers here, and an int field takes no float, not even 120.0.
        """
        constraint = self.constraint
        if isinstance(constraint, Choice):
            if not isinstance(value, str):
                raise self._wrong_type(value, "a string")
            if value not in constraint.options:
                raise ParameterError(f"{self.name} = {value!r} is not valid; expected {self.describe()}", field=self.name)
            return value
        number: float | int
        if self.kind is int and isinstance(value, int | np.integer) and not isinstance(value, bool):
            number = int(value)
        elif self.kind is float and isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool):
            number = float(value)
        else:
            raise self._wrong_type(value, "an integer" if self.kind is int else "a number")
        if not constraint.low <= number <= constraint.high:  # also rejects NaN
            raise ParameterError(f"{self.name} = {number!r} is out of range {self.describe()}", field=self.name)
        return number

    def _wrong_type(self, value: object, expected: str) -> ParameterError:
        return ParameterError(
            f"{self.name} must be {expected} in {self.describe()}, got {type(value).__name__} {value!r}",
            field=self.name,
        )


@dataclass(frozen=True)
class _Section:
    """Base of the parameter sections: validates and converts every field at construction, once."""

    section: ClassVar[str]

    def __post_init__(self) -> None:
        for spec in _SPECS_BY_CLASS[type(self)].values():
            key = spec.name.split(".", 1)[1]
            object.__setattr__(self, key, spec.check(getattr(self, key)))


_DURATION = Range(0.05, 5.0)


@dataclass(frozen=True)
class BalanceParams(_Section):
    """The ZMP preview controller and the CoM/ZMP observer.

    Attributes:
        com_height_m: Height of the cart-table model's CoM above the floor [m].
        preview_steps: Preview horizon in control cycles [-].
        q: Weight of the ZMP tracking error in the preview cost [1/m²].
        r: Weight of the CoM jerk in the preview cost [s⁶/m²].
        zmp_offset_x_m: ZMP target ahead of the support ankle [m].
        zmp_offset_y_m: Lateral ZMP target offset from the support ankle [m],
            positive inward, i.e. towards the kick foot.
        com_method: ``"exact"`` (all links) or ``"two-link"`` CoM model.
        kalman_com_noise_m: Measurement noise of the observer's CoM [m].
        kalman_zmp_noise_m: Measurement noise of the observer's ZMP [m].
        kalman_jerk_noise_mps3: Process noise, CoM jerk [m/s³].
        fsr_contact_n: A foot's FSRs enter the measured ZMP only while they read at least
            this much in all [N]; 0 = every reading counts. A foot in the air reads its
            sensors' offsets and noise, and the FSR ZMP would follow the swinging foot.
        zmp_feedback_gain: ZMP gain k_p of the CoM–ZMP balance feedback as a fraction of ω = √(g/z_c) [-]; 0 = open loop.
        zmp_feedback_x_fraction: Share of the feedback's ZMP term applied fore-aft (x);
            the lateral axis (y) always gets all of it [-].
        com_feedback_gain: The feedback's CoM gain k_c as a multiple of ω [-] (on while
            ``zmp_feedback_gain`` > 0); the law is stable only for k_c > ω.
        com_feedback_x_fraction: Share of the feedback's CoM term applied fore-aft (x); y always
            gets all of it [-].
        feedback_max_offset_m: Bound of the balance feedbacks' CoM offsets and of the planned
            whole-body ZMP correction, per axis [m].
        multibody_compensation: Fraction of the whole-body ZMP deviation from the
            cart-table model (mostly the swinging leg) subtracted from the preview
            reference at planning time [-]; 0 is the paper's plain cart-table method.
        ankle_zmp_gain: Gain [rad/(m s)] of the support ankle's ZMP control in single
            support: its pitch and roll commands turn at this rate per metre of ZMP error
            to steer the FSR ZMP onto the desired one; 0 = off.
        dcm_feedback_x, dcm_feedback_y: Gains [-] of the capture-point feedback: the CoM
            target moves back from the estimated capture point's error against the plan
            by this multiple of it, fore-aft and sideways; 0 = off.
        dcm_deadband_m: Capture-point error [m] the feedback ignores (the kick's own).
        servo_bandwidth_radps: Natural frequency [rad/s] of the critically damped lag with
            which the planning dry run lets the links follow their commands before it
            takes the whole-body ZMP of the motion; 0 = the commands are followed exactly.
        gyro_damping_pitch_s, gyro_damping_roll_s: Gains [s] from the gyrometer's torso
            pitch and roll rates [rad/s] to offsets [rad] of the support ankle's pitch and
            roll commands: the position servos then push against the body's rocking on
            its compliant joints, which damps it; 0 = off.
        gyro_damping_roll_after_s: The support ankle's roll gain [s] from the return on (the ball is
            gone; return, put-down, shift back and the stand after), in place of ``gyro_damping_roll_s``.
            On soft servos the robot leans out over its support foot's edge there, and after the
            put-down rocks from foot to foot with a growing swing; more damping holds it without
            changing the strike. The gain moves to it over the return's first ``foot.return_blend_s``.
        gyro_damping_roll_kick_nms: The kick ankle's roll damping [N·m·s/rad] once both feet are on the
            floor (shift back and the stand after), reached over the shift back's first
            ``foot.return_blend_s``; its command offset is this ÷ the servo's stiffness × the roll rate;
            0 = off. There the robot can rock onto the outer edge of either foot, and a rock onto the kick
            foot's is damped by that foot's ankle only: on the soft ``hulks`` servos with perturbations
            such a rock grew from foot to foot until the robot fell (measured).
        gyro_damping_hip_pitch_s: Gain [s] from the torso's pitch rate about its own y axis
            [rad/s] to an offset [rad] of the support hip's pitch command; 0 = off. The
            strike sets the torso ringing on the support hip at about 6 Hz (with or
            without a ball), which the FSRs see as the ZMP swinging fore and aft (measured).
            Positive: a torso pitching forwards gets a larger hip pitch command.
        feedback_leak_s: Time constant [s] with which the balance feedback's CoM offset
            decays; the longer, the more of a steady error the feedback removes.
        ankle_leak_s: Time constant [s] with which the ankle ZMP control's offsets decay.
        ankle_max_offset_rad: Bound of the ankle ZMP control's pitch and roll offsets [rad].
        sag_compensation_s: Time constant [s] of the support leg's sag compensation: the integral of
            each support-leg joint's error (command meant − angle measured) added to its command
            (:mod:`omnikick.kick.stages.sag`); 0 = off.
        sag_max_offset_rad: The largest offset [rad] the sag compensation adds to a joint.
        sag_plausible_factor: A joint error above this multiple of ``sag_max_offset_rad`` is no
            sag but a joint that does not follow (blocked, or a bad encoder): it is not integrated [-].
        still_com_speed_mps, still_zmp_error_m, still_for_s: After the kick the engine says done once
            the observer's CoM speed [m/s] and the ZMP error [m] stay under these for this long [s]
            (:mod:`omnikick.kick.stages.stillness`).
        still_wait_max_s: ... or this long [s] after the timetable's end at the latest.

    """

    section: ClassVar[str] = "balance"
    com_height_m: Annotated[float, Range(0.15, 0.35)]
    preview_steps: Annotated[int, Range(20, 400)]
    q: Annotated[float, Range(1e-3, 1e3)]
    r: Annotated[float, Range(1e-9, 1e-2)]
    zmp_offset_x_m: Annotated[float, Range(-0.03, 0.05)]
    zmp_offset_y_m: Annotated[float, Range(-0.03, 0.03)]
    com_method: Annotated[str, Choice(("exact", "two-link"))]
    kalman_com_noise_m: Annotated[float, Range(1e-5, 0.1)]
    kalman_zmp_noise_m: Annotated[float, Range(1e-5, 0.1)]
    kalman_jerk_noise_mps3: Annotated[float, Range(1e-3, 1e5)]
    fsr_contact_n: Annotated[float, Range(0.0, 20.0)]
    zmp_feedback_gain: Annotated[float, Range(0.0, 1.0)]
    zmp_feedback_x_fraction: Annotated[float, Range(0.0, 1.0)]
    com_feedback_gain: Annotated[float, Range(1.01, 5.0)]
    com_feedback_x_fraction: Annotated[float, Range(0.0, 1.0)]
    feedback_max_offset_m: Annotated[float, Range(0.0, 0.1)]
    multibody_compensation: Annotated[float, Range(0.0, 1.0)]
    ankle_zmp_gain: Annotated[float, Range(0.0, 200.0)]
    dcm_feedback_x: Annotated[float, Range(0.0, 3.0)]
    dcm_feedback_y: Annotated[float, Range(0.0, 3.0)]
    dcm_deadband_m: Annotated[float, Range(0.0, 0.1)]
    servo_bandwidth_radps: Annotated[float, Range(0.0, 500.0)]
    gyro_damping_pitch_s: Annotated[float, Range(0.0, 0.3)]
    gyro_damping_roll_s: Annotated[float, Range(0.0, 0.3)]
    gyro_damping_roll_after_s: Annotated[float, Range(0.0, 0.3)]
    gyro_damping_roll_kick_nms: Annotated[float, Range(0.0, 20.0)]
    gyro_damping_hip_pitch_s: Annotated[float, Range(-0.1, 0.1)]
    feedback_leak_s: Annotated[float, Range(0.05, 5.0)]
    ankle_leak_s: Annotated[float, Range(0.05, 10.0)]
    ankle_max_offset_rad: Annotated[float, Range(0.0, 0.3)]
    sag_compensation_s: Annotated[float, Range(0.0, 5.0)]
    sag_max_offset_rad: Annotated[float, Range(0.0, 0.5)]
    sag_plausible_factor: Annotated[float, Range(1.0, 10.0)]
    still_com_speed_mps: Annotated[float, Range(0.0, 1.0)]
    still_zmp_error_m: Annotated[float, Range(0.0, 0.1)]
    still_for_s: Annotated[float, Range(0.0, 5.0)]
    still_wait_max_s: Annotated[float, Range(0.0, 30.0)]


@dataclass(frozen=True)
class PhaseParams(_Section):
    """Durations of the kick phases around the strike (DESIGN §3.5) [s]; the strike itself is ``kick.duration_s``.

    Attributes:
        shift_s: Shift the weight onto the support foot.
        lift_s: Lift the kick foot.
        retract_s: Move the kick foot to the retraction point.
        return_s: Return from the end point to the lifted pose.
        put_down_s: Put the kick foot down.
        shift_back_s: Shift the weight back onto both feet.
        settle_s: Stand still before reporting the kick done (may be 0).

    """

    section: ClassVar[str] = "phases"
    shift_s: Annotated[float, _DURATION]
    lift_s: Annotated[float, _DURATION]
    retract_s: Annotated[float, _DURATION]
    return_s: Annotated[float, _DURATION]
    put_down_s: Annotated[float, _DURATION]
    shift_back_s: Annotated[float, _DURATION]
    settle_s: Annotated[float, Range(0.0, _DURATION.high)]

    @property
    def total_s(self) -> float:
        """Sum of these phase durations, not counting the strike [s]."""
        return sum(float(getattr(self, f.name)) for f in fields(self))


@dataclass(frozen=True)
class FootParams(_Section):
    """Where the kick foot goes.

    Attributes:
        lift_height_m: Sole height above the floor in the lifted pose [m].
        strike_height_m: Sole height above the floor at the end point of the kick [m]
            (the foot's face meets the ball between 0 and 0.04 m above the sole; the
            SPL ball's centre is at 0.05 m).
        retraction_m: Distance of the sole behind its position at ball contact, along
            the kick direction, at the retraction point [m].
        follow_through_m: Distance of the end point past the ball's centre along the
            kick direction [m].
        max_foot_yaw_deg: Largest yaw of the kick foot relative to the support foot [deg].
        turned_retraction_m: ``retraction_m`` of a kick with the foot turned by
            ``max_foot_yaw_deg`` [m]; from a yaw of ``turned_from_deg`` the retraction goes
            linearly from ``retraction_m`` to it. A front kick towards ±55–65° swings its turned
            foot back and across, behind the support foot, and the long backward swing tips the
            robot over its support foot's toe (true centre of pressure 11 cm off, measured).
        turned_from_deg: The foot yaw [deg] from which the retraction shortens.
        contact_fraction: Where along the foot's free path the planner puts a ball
            it places itself (request without a ball), 0 = retraction end [-].
        side_aim_deg: Side (inner/outer) kicks aim this much towards the front to
            cancel their measured drift towards the back [deg], at ±90°.
        side_aim_per_deg: ... plus this much per degree the kick points further to the
            front than ±90° (less behind it) [deg/deg]: the drift grows as the foot turns
            towards the front.
        aim_window_deg: A striking surface is tried for a direction up to this much beyond
            the largest yaw its foot may turn to [deg].
        min_run_up_m: The foot needs at least this much path before the ball to gather speed [m] ...
        min_follow_front_m: ... and this much past it with the front or the heel [m]: the servos
            lag a fore-aft swing by 2–3 cm (measured) ...
        min_follow_side_m: ... and this much with the inner or outer side [m] (a sideways swing,
            hip roll under a lighter load, lags much less).
        heel_strike_height_m: ``strike_height_m`` of heel kicks [m] (the heel's back face
            is lower than the toe, and a backward swing needs its own height).
        heel_contact_fraction: ``contact_fraction`` of heel kicks [-].
        heel_swing_deg: A heel kick's foot path turns this much inwards (behind the
            support foot) of the kick direction; its back face stays square to the kick
            [deg]. Hip extension with adduction swings the foot faster than extension alone.
        heel_max_yaw_deg: Largest foot yaw of a heel kick [deg]; a strong heel swing with
            the foot turned further tips the robot when the ball is a little off its spot
            (measured), so the outer side takes those directions.
        return_blend_s: Time within which the return fades out the deceleration the kick
            ends with [s]; the path is C² at the end point either way. A value of at least
            the return's duration carries it over the whole return (the default); over a
            long return that throws the foot far behind the lifted pose.
        unload_gain: Rate at which the kick sole's height target rises per newton the kick
            foot still bears while the weight shifts onto the support foot [m/(N s)]
            (0 = off). Both feet on the floor form a closed chain whose share of the weight
            the servos' sag decides, not the CoM alone; the kick foot must be free before it
            lifts, or its load jumps onto the support foot at lift-off.
        unload_max_m: Bound of that rise [m]; the lift starts from it.
        hold_landing: ``"on"``: as the weight starts to shift back, the kick foot's target
            moves (within 0.2 s) from its planned rest spot to where the foot landed (the
            encoders' forward kinematics at the start of the shift back), and stays there. The support leg's
            sag puts the foot down a few millimetres off the plan (6 mm inwards in the
            forward kick, measured); a stand pose that ignores it squeezes the feet
            against the floor's friction and they creep apart for seconds. ``"off"``: back
            to the planned spot, as the paper.
        landing_blend_s: The time [s] within which that target moves to where the foot landed
            (at most the shift back's duration).
        landing_max_offset_m: Bound of that move [m]: a foot measured further off keeps this much of it.
        yaw_servo_lead: While the kick foot is off the floor, the shared HipYawPitch's command
            leads the planned joint by this × its servo's damping lag ``(k_d + b)/k_p`` in the
            profile the engine plans for × the joint's rate [-] (0 = off;
            :mod:`omnikick.kick.stages.yaw_lead`). A soft servo trails a turning foot, and the
            foot meets the ball turned wrong. Off by default: 1 helps the soft servos' angled
            kicks and costs the stiff ones a little aim (``docs/measurements.md``).
        hip_yaw_feedback: While the kick foot is off the floor, the shared HipYawPitch's command
            gets this × its servo's damping lag ``(k_d + b)/k_p`` ÷ the control period ×
            (planned − measured angle) added [-] (0 = off;
            :mod:`omnikick.kick.stages.tracking`): the encoder closes the loop a soft servo
            leaves open, and a stiff one, which barely trails, gets little of it.
        strike_tracking: During the strike, the kick-sole target moves across the strike's line
            by this × the HipRoll servo's lag ÷ the control period × the measured sole's distance
            from the planned one across it [-] (0 = off; the kick leg's encoders' forward
            kinematics; :mod:`omnikick.kick.stages.tracking`).

    """

    section: ClassVar[str] = "foot"
    lift_height_m: Annotated[float, Range(0.01, 0.10)]
    strike_height_m: Annotated[float, Range(0.0, 0.05)]
    retraction_m: Annotated[float, Range(0.02, 0.20)]
    follow_through_m: Annotated[float, Range(0.0, 0.25)]
    max_foot_yaw_deg: Annotated[float, Range(0.0, 60.0)]
    turned_retraction_m: Annotated[float, Range(0.02, 0.20)]
    turned_from_deg: Annotated[float, Range(0.0, 60.0)]
    contact_fraction: Annotated[float, Range(0.3, 0.9)]
    side_aim_deg: Annotated[float, Range(-20.0, 20.0)]
    side_aim_per_deg: Annotated[float, Range(-1.0, 1.0)]
    aim_window_deg: Annotated[float, Range(0.0, 30.0)]
    min_run_up_m: Annotated[float, Range(0.0, 0.1)]
    min_follow_front_m: Annotated[float, Range(0.0, 0.1)]
    min_follow_side_m: Annotated[float, Range(0.0, 0.1)]
    heel_strike_height_m: Annotated[float, Range(0.0, 0.06)]
    heel_contact_fraction: Annotated[float, Range(0.3, 0.9)]
    heel_swing_deg: Annotated[float, Range(0.0, 40.0)]
    heel_max_yaw_deg: Annotated[float, Range(0.0, 45.0)]
    return_blend_s: Annotated[float, Range(0.02, 5.0)]
    unload_gain: Annotated[float, Range(0.0, 0.05)]
    unload_max_m: Annotated[float, Range(0.0, 0.03)]
    hold_landing: Annotated[str, Choice(("on", "off"))]
    landing_blend_s: Annotated[float, Range(0.0, 2.0)]
    landing_max_offset_m: Annotated[float, Range(0.0, 0.1)]
    yaw_servo_lead: Annotated[float, Range(0.0, 3.0)]
    hip_yaw_feedback: Annotated[float, Range(0.0, 3.0)]
    strike_tracking: Annotated[float, Range(0.0, 3.0)]


@dataclass(frozen=True)
class SplineParams(_Section):
    """The paper's kick parameters (Table 1) of the via-point trajectory (DESIGN §3.4).

    Attributes:
        duration_s: Kick duration ``T`` from the retraction point to the end point [s].
        percent: ``t_v / T``, when the via-point is passed [-].
        via_x: Via-point as a fraction of the way from ``p0`` to ``p_f`` along x [-].
        via_y: Same along y [-].
        via_z: Same along z [-].
        side_duration_factor: ``T`` of kicks with the inner or outer side,
            as a fraction of ``duration_s`` (their paths are shorter than a front
            kick's) [-].
        heel_duration_factor: ``T`` of heel kicks as a fraction of ``duration_s`` [-].
        side_path_ref_m: The path length [m] of a side or heel kick that takes its duration
            factor × ``duration_s``; a longer or shorter one scales it by √(path / this), within 0.6–1.2.
        timing: ``"envelope"``: the cubics give the strike's path, and it runs along it as fast as
            the kick leg's drives allow with ``limits.envelope_margin`` (:mod:`omnikick.kick.timing`),
            but nowhere faster than the cubics over ``T`` (``duration_s`` and the factors; ``percent``
            shapes the path); ``"cubic"``: the paper's timing, the cubics in time over
            ``T``, stretched if below the margin.
        foot_pitch: The fraction of the shank's swing during the strike that the kick foot follows
            about its ankle, flat at the ball (:func:`omnikick.kick.timing.foot_pitch`), times the
            cosine of the foot's yaw (a turned foot pitches across the swing) [-]; 0 holds the sole
            flat throughout (the paper), and the kick ankle then sets the strike's pace.

    """

    section: ClassVar[str] = "kick"
    duration_s: Annotated[float, Range(0.08, 2.0)]
    percent: Annotated[float, Range(0.05, 0.95)]
    via_x: Annotated[float, Range(0.0, 1.0)]
    via_y: Annotated[float, Range(0.0, 1.0)]
    via_z: Annotated[float, Range(0.0, 1.0)]
    side_duration_factor: Annotated[float, Range(0.3, 1.5)]
    heel_duration_factor: Annotated[float, Range(0.3, 3.0)]
    side_path_ref_m: Annotated[float, Range(0.02, 0.3)]
    timing: Annotated[str, Choice(("envelope", "cubic"))]
    foot_pitch: Annotated[float, Range(0.0, 1.0)]

    @property
    def via_fractions(self) -> np.ndarray:
        """``v = (vx, vy, vz)``, (3,) [-]."""
        return np.array([self.via_x, self.via_y, self.via_z])

    @property
    def via_time_s(self) -> float:
        """``t_v = percent · T`` [s]."""
        return self.percent * self.duration_s


@dataclass(frozen=True)
class LimitParams(_Section):
    """Margins of the kick limits (DESIGN §3.6).

    Attributes:
        margin_m: Clearance kept between the kick foot and the support leg [m].
        reach_margin_m: Distance kept inside the kinematic reach of the kick leg [m].
        envelope_margin: The least margin of the planned strike in the kick leg's
            torque–speed envelope (:mod:`omnikick.kick.envelope`: 0 on it, 1 at rest without load,
            negative beyond it) [-]. With ``kick.timing = "envelope"`` the strike runs as fast as this
            margin allows (:mod:`omnikick.kick.timing`); with ``"cubic"`` a strike below it is stretched
            in time until it meets it. Negative values let the plan ask more than the drives give,
            which they then clip (the cubics' default forward strike asks 1.31 × the no-load speed of
            the datasheet drives, a margin of −0.39).
        envelope_max_stretch: The largest factor a strike is stretched by in time to meet
            ``envelope_margin`` [-]; a strike that does not meet it so keeps this stretch.

    """

    section: ClassVar[str] = "limits"
    margin_m: Annotated[float, Range(0.0, 0.05)]
    reach_margin_m: Annotated[float, Range(0.0, 0.05)]
    envelope_margin: Annotated[float, Range(-2.0, 0.5)]
    envelope_max_stretch: Annotated[float, Range(1.0, 10.0)]


@dataclass(frozen=True)
class RecoveryParams(_Section):
    """Stepping out of a push (:mod:`omnikick.kick.recovery`).

    Attributes:
        step: ``"on"``: in single support, a push the support foot cannot hold gives the
            kick up, and the kick foot steps to catch the robot; ``"off"``: never.
        capture_back_m: Capture-point error behind the plan [m] ...
        tilt_back_rad: ... together with the support sole rolled this far onto its heel
            [rad], that makes the kick foot step back.
        capture_out_m: Capture-point error towards the kick foot's side [m] ...
        tilt_out_rad: ... together with the support sole rolled this far onto its inner
            edge [rad], that makes the kick foot step out.
        step_back_m: How far behind its rest spot the kick foot lands in a step back [m].
        step_out_m: How far outside its rest spot it lands in a step out [m].
        behind_m: A step back is taken only while the kick foot is at least this far behind its
            rest spot [m]: from beside or in front of the support foot it could not get behind in time.
        roll_rate_radps: A step is taken only while the support sole rolls further onto its heel or
            edge faster than this [rad/s] (its tilt grew since the tick before by more than this × dt).
        watch_ticks: The measured CoM's velocity in the capture-point error is differenced over
            this many ticks [-] (the Kalman filter's own velocity lags a push by about 0.1 s).
        step_speed_mps: The stepping foot moves to its landing spot at this speed [m/s] ...
        land_min_s, land_max_s: ... taking at least and at most this long [s].
        contact_n: The stepping foot is down once its FSRs read this much in all [N]; until then
            it goes on down ...
        seek_mps: ... at this speed [m/s] ...
        seek_depth_m: ... to at most this far below the model's floor (a pushed robot is tilted) [m].
        shift_s: Once the foot is down, the ZMP reference moves to the middle of the feet in this time [s] ...
        hold_s: ... and the robot holds on both feet this much longer before the kick counts as done [s].

    """

    section: ClassVar[str] = "recovery"
    step: Annotated[str, Choice(("on", "off"))]
    capture_back_m: Annotated[float, Range(0.0, 0.2)]
    tilt_back_rad: Annotated[float, Range(0.0, 0.5)]
    capture_out_m: Annotated[float, Range(0.0, 0.2)]
    tilt_out_rad: Annotated[float, Range(0.0, 0.5)]
    step_back_m: Annotated[float, Range(0.0, 0.15)]
    step_out_m: Annotated[float, Range(0.0, 0.1)]
    behind_m: Annotated[float, Range(0.0, 0.1)]
    roll_rate_radps: Annotated[float, Range(0.0, 5.0)]
    watch_ticks: Annotated[int, Range(1, 20)]
    step_speed_mps: Annotated[float, Range(0.1, 5.0)]
    land_min_s: Annotated[float, Range(0.02, 1.0)]
    land_max_s: Annotated[float, Range(0.02, 2.0)]
    contact_n: Annotated[float, Range(0.0, 100.0)]
    seek_mps: Annotated[float, Range(0.0, 1.0)]
    seek_depth_m: Annotated[float, Range(0.0, 0.1)]
    shift_s: Annotated[float, Range(0.05, 3.0)]
    hold_s: Annotated[float, Range(0.0, 5.0)]

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.land_min_s > self.land_max_s:
            raise ParameterError(f"recovery.land_min_s = {self.land_min_s!r} is above recovery.land_max_s = "
                                 f"{self.land_max_s!r}", field="recovery.land_min_s")


_SECTIONS: tuple[type[_Section], ...] = (BalanceParams, PhaseParams, FootParams, SplineParams, LimitParams,
                                         RecoveryParams)


@dataclass(frozen=True)
class KickParameters:
    """All kick parameters; attribute names are the TOML section names."""

    balance: BalanceParams
    phases: PhaseParams
    foot: FootParams
    kick: SplineParams
    limits: LimitParams
    recovery: RecoveryParams

    @property
    def via_fractions(self) -> np.ndarray:
        """``(vx, vy, vz)`` of the kick trajectory, (3,) [-]."""
        return self.kick.via_fractions


def _section_specs(cls: type[_Section]) -> dict[str, FieldSpec]:
    """Field specs of one section class, by dotted name, in declaration order, read from its annotations."""
    hints = get_type_hints(cls, include_extras=True)
    specs: dict[str, FieldSpec] = {}
    for f in fields(cls):
        kind, constraint = get_args(hints[f.name])[:2]
        specs[f"{cls.section}.{f.name}"] = FieldSpec(f"{cls.section}.{f.name}", kind, constraint)
    return specs


_SPECS_BY_CLASS: dict[type[_Section], dict[str, FieldSpec]] = {cls: _section_specs(cls) for cls in _SECTIONS}
#: Every field's spec by dotted name, e.g. ``FIELD_SPECS["kick.percent"]``.
FIELD_SPECS: dict[str, FieldSpec] = {name: spec for specs in _SPECS_BY_CLASS.values() for name, spec in specs.items()}
#: ``(low, high)`` of every numeric field by dotted name: the optimizer's bounds.
FIELD_RANGES: dict[str, tuple[float, float]] = {
    name: (spec.constraint.low, spec.constraint.high)
    for name, spec in FIELD_SPECS.items()
    if isinstance(spec.constraint, Range)
}
_SECTION_CLASSES: dict[str, type[_Section]] = {cls.section: cls for cls in _SECTIONS}


_SectionT = TypeVar("_SectionT", bound=_Section)


def _valid(names: Iterable[str]) -> str:
    return ", ".join(names)


def _prefixed(source: str | None, message: str) -> str:
    return f"{source}: {message}" if source else message


def _section(cls: type[_SectionT], table: object, source: str | None) -> _SectionT:
    """One section from its COMPLETE table; errors name the first bad key or value."""
    section = cls.section
    if not isinstance(table, Mapping):
        raise ParameterError(_prefixed(source, f"[{section}] must be a table, got {type(table).__name__}"), field=section)
    keys = [f.name for f in fields(cls)]
    for key in table:
        if key not in keys:
            raise ParameterError(
                _prefixed(source, f"unknown key '{section}.{key}'; valid keys in [{section}]: {_valid(keys)}"),
                field=f"{section}.{key}",
            )
    missing = [key for key in keys if key not in table]
    if missing:
        raise ParameterError(_prefixed(source, f"missing key '{section}.{missing[0]}'"), field=f"{section}.{missing[0]}")
    try:
        return cls(**table)
    except ParameterError as error:
        raise ParameterError(_prefixed(source, str(error)), field=error.field) from None


def _build(data: Mapping[str, Any], source: str | None) -> KickParameters:
    """Parameters from a COMPLETE nested mapping ``{section: {field: value}}``."""
    for key in data:
        if key != _VERSION_KEY and key not in _SECTION_CLASSES:
            raise ParameterError(
                _prefixed(source, f"unknown section [{key}]; valid sections: {_valid(_SECTION_CLASSES)}"), field=key
            )
    version = data.get(_VERSION_KEY, FORMAT_VERSION)
    if isinstance(version, bool) or version != FORMAT_VERSION:
        raise ParameterError(
            _prefixed(source, f"{_VERSION_KEY} = {version!r} is not supported; expected {FORMAT_VERSION}"),
            field=_VERSION_KEY,
        )
    return KickParameters(
        balance=_section(BalanceParams, data.get("balance"), source),
        phases=_section(PhaseParams, data.get("phases"), source),
        foot=_section(FootParams, data.get("foot"), source),
        kick=_section(SplineParams, data.get("kick"), source),
        limits=_section(LimitParams, data.get("limits"), source),
        recovery=_section(RecoveryParams, data.get("recovery"), source),
    )


def _merge(base: KickParameters, overrides: Mapping[str, Any], source: str | None) -> dict[str, Any]:
    """``parameters_to_dict(base)`` with the tables of ``overrides`` laid over it, key by key.

    Unknown sections and non-table sections are left for :func:`_build` to report.
    """
    merged = parameters_to_dict(base)
    for section, table in overrides.items():
        if isinstance(table, Mapping) and isinstance(merged.get(section), Mapping):
            merged[section] = {**merged[section], **table}
        else:
            merged[section] = table
    return merged


@cache
def default_parameters() -> KickParameters:
    """The package defaults, read from ``omnikick/kick/default_params.toml``."""
    resource = resources.files("omnikick").joinpath(*_DEFAULTS_RESOURCE)
    source = "/".join(("omnikick",) + _DEFAULTS_RESOURCE)
    try:
        data = tomllib.loads(resource.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as error:
        raise ParameterError(f"cannot read the package defaults {source}: {error}") from error
    return _build(data, source)


def parameters_from_dict(data: Mapping[str, Any], base: KickParameters | None = None) -> KickParameters:
    """Parameters from a nested mapping ``{section: {field: value}}`` laid over ``base`` (default: package defaults).

    Keys missing from ``data`` keep ``base``'s values; unknown sections or keys,
    wrong types and out-of-range values raise :class:`ParameterError`.
    """
    return _build(_merge(base or default_parameters(), data, None), None)


def parameters_to_dict(params: KickParameters) -> dict[str, Any]:
    """Nested plain dict ``{"format_version": 1, section: {field: value}}`` of ``params``."""
    data: dict[str, Any] = {_VERSION_KEY: FORMAT_VERSION}
    for section in _SECTION_CLASSES:
        values = getattr(params, section)
        data[section] = {f.name: getattr(values, f.name) for f in fields(values)}
    return data


def load_parameters(path: str | os.PathLike[str], base: KickParameters | None = None) -> KickParameters:
    """Parameters from the TOML file ``path`` laid over ``base`` (default: package defaults).

    A missing or unreadable file, invalid TOML and every invalid entry raise
    :class:`ParameterError` whose message starts with the path.
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ParameterError(f"parameter file {file} not found") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ParameterError(f"cannot read parameter file {file}: {error}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ParameterError(f"{file}: invalid TOML: {error}") from None
    return _build(_merge(base or default_parameters(), data, str(file)), str(file))


def save_parameters(params: KickParameters, path: str | os.PathLike[str]) -> None:
    """Write all of ``params`` to the TOML file ``path``, atomically (temp file in the same directory, then rename).

    Floats are written by ``repr`` and so read back bit for bit.
    """
    file = Path(path)
    text = "# omnikick kick parameters (see omnikick/kick/default_params.toml for the meaning of each field)\n"
    text += tomli_w.dumps(parameters_to_dict(params))
    descriptor, temporary = tempfile.mkstemp(prefix=f".{file.name}.", suffix=".tmp", dir=file.parent)
    try:
        mask = os.umask(0o022)
        os.umask(mask)
        os.fchmod(descriptor, 0o666 & ~mask)  # mkstemp's 0600 → what open() would give the file
        with os.fdopen(descriptor, "w", encoding="utf-8") as stream:
            stream.write(text)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, file)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def with_overrides(params: KickParameters, overrides: Mapping[str, object]) -> KickParameters:
    """A new validated copy of ``params`` with dotted fields replaced, e.g. ``{"kick.duration_s": 0.3}``."""
    nested: dict[str, dict[str, object]] = {}
    for name, value in overrides.items():
        if name not in FIELD_SPECS:
            raise ParameterError(f"unknown parameter '{name}'; valid names: {_valid(FIELD_SPECS)}", field=name)
        section, key = name.split(".", 1)
        nested.setdefault(section, {})[key] = value
    return _build(_merge(params, nested, None), None)
