"""The NAO's servos: its motors' data, a DC-motor servo model built from it, and named profiles.

A NAO joint is a DC motor behind a gear, run by a motor board's position loop whose
current limit is the joint's *stiffness* (0..1 of the maximum current). The data
(``../shared/reference/nao/nao_parameters.md`` §2 "Motors", Aldebaran's "H25 - Motors -
V3.2" page; no later motor page exists) gives per motor type the stall torque, the
nominal (continuous) torque and the no-load speed, and per joint the reduction N.

The model of a joint (profile kind ``"dcmotor"``, simulated by MuJoCo's ``dcmotor``
actuator, :mod:`omnikick.sim.mjcf`):

- **torque–speed line**: at full drive voltage the torque at the joint is
  τ(ω) = τ_stall · (1 − ω/ω₀) with τ_stall = η · N · τ_stall,motor and ω₀ = ω₀,motor / N,
  in both directions of motion: driving with the motion the torque falls to 0 at ω₀;
  braking (torque against the motion) the back-EMF adds to the drive and the torque may
  exceed τ_stall, up to the current limit;
- **current limit = stiffness**: |τ| ≤ stiffness · τ_stall (at stiffness 1 the stall current);
- **position loop** of the motor board: τ = kp (q_target − q) − kd q̇, delivered exactly until
  the voltage or the current limit is reached; kp = τ_stall / ``full_current_error_rad``
  (the error at which the loop asks for the full current), kd for a damping ratio
  ``loop_damping_ratio`` on the reflected rotor inertia;
- **reflected rotor inertia**: armature = J_rotor · N²;
- **friction**: Coulomb (``coulomb_fraction`` · τ_stall) and viscous
  (``viscous_fraction`` · τ_stall/ω₀, i.e. that fraction of the back-EMF's slope) at the joint;
- **HipYawPitch**: one motor drives both hip yaw-pitch joints; its armature, friction
  and torque belong to LHipYawPitch, RHipYawPitch follows by a constraint and adds nothing.

What the data does not give, and the values chosen (each profile below names its own):

- gear efficiency η: not published for the NAO. Multi-stage spur gears of this size run
  at 0.6–0.85; ``datasheet`` takes 0.7, ``soft`` 0.5, ``stiff`` 0.85;
- the position loop's gain: not published. ``datasheet`` asks for the full current at
  0.1 rad of error (5.7°), ``soft`` at 0.2 rad, ``stiff`` at 0.05 rad;
- rotor inertias: not in the reference file. Ironless-rotor motors of 24 mm (RE-max 24)
  have 3–6 g·cm², of 17 mm (RE-max 17) 0.6–1.2 g·cm²: ``datasheet`` takes the middle,
  ``soft`` the high and ``stiff`` the low end (a heavier rotor is a slower servo);
- friction: not published. Coulomb 1–3 % of the stall torque, viscous 0–5 % of the
  back-EMF's slope.

The other profiles are simulators' published settings (reference file, "Simulator actuator
settings"), run as position servos (kind ``"position"``: τ = kp (q_target − q) − kv q̇,
|τ| ≤ stiffness · τ_max, setpoints moving at most at the joint's speed): ``webots``
(Webots' Nao.proto, V4/V5 maxTorque, the URDF speeds), ``simrobot`` (B-Human's NaoV6H25.rsi2:
maxForce, maxVelocity; both simulators' velocity servos run as stiff position servos, see
:data:`VELOCITY_SERVO_FULL_TORQUE_ERROR_RAD`, their P and I gains do not enter), ``hulks`` (HULKs' MuJoCo nao.xml), and
``legacy`` (omnikick's servo before this model: kp = τ / 0.1 rad with τ the motor's stall
torque × reduction, no gear losses, damping τ/ω₀ standing in for back-EMF).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Literal

from omnikick.errors import ParameterError
from omnikick.robot.nao import COUPLED_JOINTS, Joint

RPM = 2.0 * math.pi / 60.0  # [rad/s per rpm]
G_CM2 = 1e-7  # [kg·m² per g·cm²]


@dataclass(frozen=True)
class Motor:
    """One motor type of the NAO (V3.2 data sheet, reference file §2 "Motors")."""

    model: str
    stall_torque_nm: float  # at the motor shaft
    nominal_torque_nm: float  # continuous rating at the motor shaft
    no_load_speed_radps: float  # at the motor shaft
    rotor_inertia_kgm2: tuple[float, float, float]  # low, middle, high: not in the data (module doc)


#: The four motor types. Stall, nominal torque and no-load speed: the data sheet. Rotor inertia: see the module doc.
MOTORS: dict[str, Motor] = {
    "1": Motor("RE-Max 24", 59.5e-3, 12.3e-3, 8000 * RPM, (3.0 * G_CM2, 4.5 * G_CM2, 6.0 * G_CM2)),
    "2": Motor("RE-Max 17", 15.1e-3, 3.4e-3, 11900 * RPM, (0.6 * G_CM2, 0.9 * G_CM2, 1.2 * G_CM2)),
    "3": Motor("A-max 12", 1.52e-3, 0.931e-3, 12300 * RPM, (0.04 * G_CM2, 0.06 * G_CM2, 0.08 * G_CM2)),
    "4": Motor("GM20", 0.08e-3, 0.08e-3, 13206 * RPM, (0.01 * G_CM2, 0.015 * G_CM2, 0.02 * G_CM2)),
}
#: Joint (without its L/R prefix) → (motor type, reduction N), the data sheet's "Joint → motor/reduction".
DRIVES: dict[str, tuple[str, float]] = {
    "HipYawPitch": ("1", 201.3), "HipRoll": ("1", 201.3), "AnkleRoll": ("1", 201.3),
    "HipPitch": ("1", 130.85), "KneePitch": ("1", 130.85), "AnklePitch": ("1", 130.85),
    "HeadYaw": ("2", 150.27), "ShoulderPitch": ("2", 150.27), "ElbowYaw": ("2", 150.27),
    "HeadPitch": ("2", 173.22), "ShoulderRoll": ("2", 173.22), "ElbowRoll": ("2", 173.22),
    "WristYaw": ("3", 800.0), "Hand": ("4", 372.0),
}
#: The drive voltage the data's stall torque and no-load speed hold at [V]. Its value cancels out of the
#: torque–speed line (MuJoCo derives K = V/ω₀ and R = K·V/τ_stall, and τ = K/R·(V − Kω) = τ_stall(1 − ω/ω₀)).
DRIVE_VOLTAGE_V = 12.0

#: Webots' Nao.proto maxTorque [N·m] (V4/V5), by joint without prefix; the others keep the legacy torque.
WEBOTS_MAX_TORQUE_NM: dict[str, float] = {
    "HipYawPitch": 14.8, "HipRoll": 14.8, "AnkleRoll": 14.8, "HipPitch": 9.8, "KneePitch": 9.8, "AnklePitch": 9.8,
    "HeadYaw": 4.0, "ShoulderPitch": 4.0, "ElbowYaw": 4.0, "HeadPitch": 5.0, "ShoulderRoll": 5.0, "ElbowRoll": 5.0,
}
#: B-Human's SimRobot NaoV6H25.rsi2 ServoMotor (maxVelocity [deg/s], maxForce [N·m]); p 80 for legs and arms.
SIMROBOT_SERVO: dict[str, tuple[float, float]] = {
    "HeadYaw": (474.0, 5.0), "HeadPitch": (412.0, 6.0),
    "ShoulderPitch": (600.0, 16.0), "ShoulderRoll": (600.0, 16.0), "ElbowYaw": (600.0, 16.0),
    "ElbowRoll": (600.0, 16.0), "WristYaw": (600.0, 16.0), "Hand": (600.0, 16.0),
    "HipYawPitch": (500.0, 24.0), "HipRoll": (500.0, 24.0), "AnkleRoll": (500.0, 24.0),
    "HipPitch": (330.0, 16.0), "KneePitch": (500.0, 16.0), "AnklePitch": (500.0, 16.0),
}
#: A velocity-servo simulator (Webots, SimRobot: ODE) commands the velocity P·error, capped at maxVelocity, and its
#: motor constraint reaches it within a step if τ_max allows: the joint holds its target against any load up to
#: τ_max. Run here as a stiff position servo: τ_max at this error [rad], critically damped on the rotor's inertia,
#: its setpoints moving at most at maxVelocity (the cap). P then only sets how fast an error closes, which the
#: setpoint's speed limit and τ_max bound already.
VELOCITY_SERVO_FULL_TORQUE_ERROR_RAD = 0.05
#: HULKs' MuJoCo nao.xml, every joint: position kp, forcerange, joint damping, armature, frictionloss.
HULKS = {"kp": 21.1, "torque_nm": 5.0, "damping": 1.084, "armature": 0.045, "frictionloss": 0.03}
#: The legacy servo's constants (the model before this one).
LEGACY_FULL_TORQUE_ERROR_RAD = 0.1
LEGACY_ARMATURE_PER_TORQUE_S2 = 0.002
LEGACY_FRICTIONLOSS_FRACTION = 0.01


#: The simulators' settings a position-servo profile may name as its ``source``.
POSITION_SOURCES: tuple[str, ...] = ("webots", "simrobot", "hulks", "legacy")


@dataclass(frozen=True)
class JointServo:
    """One joint's servo in a profile: what the simulator builds, and the ratings the metrics divide by.

    Attributes:
        kind: ``"dcmotor"`` (torque–speed line, current limit) or ``"position"`` (torque ceiling only).
        kp: position gain [N·m/rad].
        kd: velocity gain of the loop [N·m·s/rad].
        stall_torque_nm: the torque at rest at stiffness 1 (the position kind's ceiling) [N·m].
        no_load_speed_radps: the speed at which the drive torque reaches 0 (the position kind: the setpoints'
            speed limit) [rad/s].
        continuous_torque_nm: the motor's continuous rating at the joint (nominal torque · N · η) [N·m].
        armature: reflected rotor inertia [kg·m²]; damping: passive viscous friction [N·m·s/rad];
        frictionloss: Coulomb friction [N·m].

    """

    kind: Literal["dcmotor", "position"]
    kp: float
    kd: float
    stall_torque_nm: float
    no_load_speed_radps: float
    continuous_torque_nm: float
    armature: float
    damping: float
    frictionloss: float


@dataclass(frozen=True)
class ServoProfile:
    """A named set of servo constants (see the module doc for each constant's source and range).

    The ``dcmotor`` constants are used by kind ``"dcmotor"``; ``source`` names the settings
    of the ``"position"`` kind (``webots``, ``simrobot``, ``hulks``, ``legacy``).
    """

    name: str
    kind: Literal["dcmotor", "position"]
    source: str = ""
    gear_efficiency: float = 0.7
    full_current_error_rad: float = 0.1
    loop_damping_ratio: float = 1.0
    rotor_inertia_end: int = 1  # 0 low, 1 middle, 2 high (Motor.rotor_inertia_kgm2)
    coulomb_fraction: float = 0.02
    viscous_fraction: float = 0.02

    def joint(self, joint: Joint) -> JointServo:
        """The servo of ``joint`` (RHipYawPitch of a dcmotor profile: no motor of its own, no losses)."""
        base = joint.name[1:] if joint.name[0] in "LR" and joint.name[1:] in DRIVES else joint.name
        motor_key, reduction = DRIVES[base]
        motor = MOTORS[motor_key]
        omega0 = motor.no_load_speed_radps / reduction
        if self.kind == "dcmotor":
            eta = self.gear_efficiency
            stall = eta * reduction * motor.stall_torque_nm
            continuous = eta * reduction * motor.nominal_torque_nm
            armature = motor.rotor_inertia_kgm2[self.rotor_inertia_end] * reduction**2
            kp = stall / self.full_current_error_rad
            kd = 2.0 * self.loop_damping_ratio * math.sqrt(kp * armature)
            coupled = joint.name in COUPLED_JOINTS
            return JointServo("dcmotor", kp, kd, stall, omega0, continuous,
                              0.0 if coupled else armature,
                              0.0 if coupled else self.viscous_fraction * stall / omega0,
                              0.0 if coupled else self.coulomb_fraction * stall)
        continuous = reduction * motor.nominal_torque_nm
        if self.source == "legacy":
            tau = joint.max_torque_nm
            return JointServo("position", tau / LEGACY_FULL_TORQUE_ERROR_RAD, 0.0, tau, joint.max_speed_radps,
                              continuous, LEGACY_ARMATURE_PER_TORQUE_S2 * tau, tau / joint.max_speed_radps,
                              LEGACY_FRICTIONLOSS_FRACTION * tau)
        if self.source == "hulks":
            return JointServo("position", HULKS["kp"], 0.0, HULKS["torque_nm"], joint.max_speed_radps, continuous,
                              HULKS["armature"], HULKS["damping"], HULKS["frictionloss"])
        if self.source == "webots":
            tau, speed = WEBOTS_MAX_TORQUE_NM.get(base, joint.max_torque_nm), joint.max_speed_radps
        elif self.source == "simrobot":
            speed_deg, tau = SIMROBOT_SERVO[base]
            speed = math.radians(speed_deg)
        else:
            raise ParameterError(f"servo profile {self.name!r}: unknown source {self.source!r}; "
                                 f"valid: {', '.join(POSITION_SOURCES)}", field="source")
        # the rotor's inertia is the robot's, not the simulator's: the datasheet value (the settings give none)
        armature = motor.rotor_inertia_kgm2[1] * reduction**2
        kp = tau / VELOCITY_SERVO_FULL_TORQUE_ERROR_RAD
        return JointServo("position", kp, 2.0 * math.sqrt(kp * armature), tau, speed, continuous, armature, 0.0, 0.0)


SERVOS: dict[str, ServoProfile] = {
    "datasheet": ServoProfile("datasheet", "dcmotor"),
    "soft": ServoProfile("soft", "dcmotor", gear_efficiency=0.5, full_current_error_rad=0.2, loop_damping_ratio=0.7,
                         rotor_inertia_end=2, coulomb_fraction=0.03, viscous_fraction=0.05),
    "stiff": ServoProfile("stiff", "dcmotor", gear_efficiency=0.85, full_current_error_rad=0.05,
                          loop_damping_ratio=1.0, rotor_inertia_end=0, coulomb_fraction=0.01, viscous_fraction=0.0),
    "webots": ServoProfile("webots", "position", source="webots"),
    "simrobot": ServoProfile("simrobot", "position", source="simrobot"),
    "hulks": ServoProfile("hulks", "position", source="hulks"),
    "legacy": ServoProfile("legacy", "position", source="legacy"),
}
#: The profile names.
SERVO_PROFILES: tuple[str, ...] = tuple(SERVOS)
#: The profile a simulation runs when none is named: the model from the motor data.
DEFAULT_SERVO = "datasheet"

_NUMBERS = ("gear_efficiency", "full_current_error_rad", "loop_damping_ratio", "coulomb_fraction", "viscous_fraction")


def servo_profile(name: str | ServoProfile) -> ServoProfile:
    """The profile called ``name``, or the profile of the servo file ``name`` (a path ending in ``.json``).

    A servo file is one JSON object with every field of :class:`ServoProfile` but ``name``
    (its name is the file's stem); a missing, unknown, non-finite or negative constant is
    a :class:`ParameterError` naming it and the valid profile names.
    """
    if isinstance(name, ServoProfile):
        return name
    if name in SERVOS:
        return SERVOS[name]
    valid = f"valid: {', '.join(SERVO_PROFILES)}, or a servo file NAME.json"
    if not str(name).endswith(".json"):
        raise ParameterError(f"unknown servo {name!r}; {valid}", field="servo")
    path = Path(name)
    try:
        values = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise ParameterError(f"servo file {name}: cannot read it as JSON ({err}); {valid}", field="servo") from err
    if not isinstance(values, dict):
        raise ParameterError(f"servo file {name}: not a JSON object; {valid}", field="servo")
    wanted = [f.name for f in fields(ServoProfile) if f.name != "name"]
    missing = [k for k in wanted if k not in values]
    unknown = sorted(set(values) - set(wanted))
    if missing or unknown:
        what = "; ".join(p for p in (f"missing {', '.join(missing)}" if missing else "",
                                     f"unknown {', '.join(unknown)}" if unknown else "") if p)
        raise ParameterError(f"servo file {name}: {what}; {valid}", field="servo")
    if values["kind"] not in ("dcmotor", "position"):
        raise ParameterError(f"servo file {name}: kind must be dcmotor or position, got {values['kind']!r}; {valid}",
                             field="servo")
    for key in _NUMBERS:
        v = values[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise ParameterError(f"servo file {name}: {key} must be a finite number >= 0, got {v!r}; {valid}",
                                 field="servo")
    if values["kind"] == "dcmotor":
        if not 0 < values["gear_efficiency"] <= 1:
            raise ParameterError(f"servo file {name}: gear_efficiency must be in (0, 1], got "
                                 f"{values['gear_efficiency']!r}; {valid}", field="servo")
        if not values["full_current_error_rad"] > 0:
            raise ParameterError(f"servo file {name}: full_current_error_rad must be > 0 for a dcmotor, got "
                                 f"{values['full_current_error_rad']!r}; {valid}", field="servo")
    end = values["rotor_inertia_end"]
    if isinstance(end, bool) or not isinstance(end, int) or end not in (0, 1, 2):
        raise ParameterError(f"servo file {name}: rotor_inertia_end must be 0, 1 or 2, got {end!r}; {valid}",
                             field="servo")
    if values["kind"] == "position" and values["source"] not in POSITION_SOURCES:
        raise ParameterError(f"servo file {name}: a position servo's source must be one of "
                             f"{', '.join(POSITION_SOURCES)}, got {values['source']!r}; {valid}", field="servo")
    if not isinstance(values["source"], str):
        raise ParameterError(f"servo file {name}: source must be a string, got {values['source']!r}; {valid}",
                             field="servo")
    return replace(SERVOS["datasheet"], name=path.stem, **values)
