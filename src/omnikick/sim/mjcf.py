"""MJCF generation from the robot table (DESIGN §4): primitive shapes, table masses, NAO-like servos.

Model layout:

- World: plane ``floor`` (turf-like sliding friction 1.0 for the feet), one light, an inline
  checker material (no files). Integrator ``implicitfast``.
- Robot: free body ``Torso`` (freejoint ``root``) and one body per joint, named as
  the joint that moves it (body ``LHipPitch`` is moved by hinge ``LHipPitch``); body
  ``pos`` is the joint's ``offset_m``; ``inertial`` is the table's mass, CoM and
  inertia about the CoM (MJCF ``fullinertia`` order Ixx Iyy Izz Ixy Ixz Iyz, the
  table's order). All 26 hinges, RHipYawPitch tied to LHipYawPitch by an
  ``<equality><joint>`` (one motor, one degree of freedom).
- Servos: one motor per joint except RHipYawPitch (it follows LHipYawPitch), from a profile
  of :mod:`omnikick.robot.servos`: a ``<position>`` servo (kp, kv, ``forcerange = ±τ_max``)
  or MuJoCo's ``<dcmotor>`` with its position loop (``input="pos"``, the loop's kp/kd, the
  drive voltage as its voltage clamp: the torque–speed line; ``saturation``: the current
  limit). The joints carry the profile's armature (reflected rotor inertia), damping and
  frictionloss. Stiffness scales ``forcerange`` (:meth:`Simulation.apply`).
- Sites: ``LSole``/``RSole`` on the sole plane straight below the ankle (AnkleRoll
  bodies), ``accelerometer``/``gyrometer`` on the torso with MuJoCo sensors of the
  same names, FSR sites ``LFsrFL`` … ``RFsrRR`` at the table positions.
- Collision: box soles of the table's outline (bottom on the sole plane) plus a
  smaller upper foot box, capsules for thighs, shins and arms, boxes/spheres for
  torso and head. Robot geoms never collide with each other (contype 2,
  conaffinity 1), except the explicit pairs left foot ↔ right foot/shin and right
  foot ↔ left shin. The floor (contype 1, conaffinity 3) collides with the robot.
- Ball: body ``ball`` with freejoint, SPL ball radius/mass. It touches only through
  explicit pairs: the floor with ``condim=6``, its own sliding friction
  (:data:`BALL_FLOOR_FRICTION`) and the calibrated rolling friction of
  :mod:`omnikick.sim.ball`; the feet and shins with the soft foam contact of
  :data:`BALL_ROBOT_SOLREF`. Friction cones are elliptic (``impratio`` 10), see
  :data:`IMPRATIO`.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Iterable, Sequence

import mujoco

from omnikick.errors import ParameterError, SimulationError
from omnikick.robot.nao import COUPLED_JOINTS, FSR_NAMES, Joint, RobotModel, Side, nao_h25
from omnikick.robot.servos import DEFAULT_SERVO, DRIVE_VOLTAGE_V, JointServo, ServoProfile, servo_profile
from omnikick.sim.ball import (
    BALL_MASS_KG,
    BALL_RADIUS_M,
    BALL_ROLLING_FRICTION_M,
    BALL_TORSIONAL_FRICTION_M,
)

#: Elliptic friction cones with frictional impedance 10× the normal one: with MuJoCo's default
#: pyramidal cone the ball's rolling friction acts like a soft viscous drag (deceleration ∝ speed,
#: measured), with this it is the constant torque μ_roll·N of Coulomb rolling resistance.
IMPRATIO = 10.0
FLOOR_FRICTION = (1.0, 0.005, 0.0001)  # sliding, torsional [m], rolling [m]
#: Time constant of the HipYawPitch coupling [s] (stiff: 2 physics steps is MuJoCo's minimum).
COUPLING_TIMECONST_S = 0.004
#: Height of the upper foot box above the sole box [m] (the instep that strikes the ball).
FOOT_UPPER_HEIGHT_M = 0.028
ROBOT_CONTYPE, ROBOT_CONAFFINITY = 2, 1
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3
#: The ball meets the floor and the robot only through explicit pairs: the floor pair carries the
#: ball's own sliding friction on the turf, the robot pairs (feet, shins) the foam ball's bounce.
BALL_CONTYPE, BALL_CONAFFINITY = 0, 0
#: Sliding friction of the ball on the turf (B-Human's SimRobot ball–carpet value, 0.4). With the
#: floor's 1.0 a ball struck at its centre by the foot's front face (friction 1) wedges between foot
#: and floor (friction angles 45° + 45° = the corner's 90°); docs/measurements.md has the figures.
BALL_FLOOR_FRICTION = 0.4
#: Ball–robot contact: time constant [s] and damping ratio ζ of MuJoCo's spring-damper contact.
#: ζ = 0.25 gives a coefficient of restitution of about exp(−ζπ/√(1−ζ²)) ≈ 0.44; 16 ms makes a
#: contact stiffness of about 3 kN/m on the ball (1 cm of squeeze at 30 N, a soft foam ball) and a
#: strike that lasts about 18 ms (a flat face at 1.4 m/s, tests/behaviour/test_ball_strike.py) instead of a few physics steps.
BALL_ROBOT_SOLREF = (0.016, 0.25)

_PREFIX: dict[Side, str] = {"left": "L", "right": "R"}


def _f(values: float | Iterable[float]) -> str:
    """Numbers as MJCF text, full precision."""
    if isinstance(values, int | float):
        return f"{float(values):.10g}"
    return " ".join(f"{float(v):.10g}" for v in values)


def foot_geom_names(side: Side) -> tuple[str, str]:
    """Names of the two collision geoms of a foot: the sole box and the upper foot box."""
    p = _PREFIX[side]
    return f"{p}SoleBox", f"{p}FootBox"


def shin_geom_name(side: Side) -> str:
    return f"{_PREFIX[side]}Shin"


def fsr_site_names(side: Side) -> tuple[str, ...]:
    """FSR site names of one foot in FSR_NAMES order (FL, FR, RL, RR)."""
    return tuple(f"{_PREFIX[side]}Fsr{n}" for n in FSR_NAMES)


def _robot_geom(name: str, kind: str, rgba: str, **attrs: str) -> str:
    extra = " ".join(f'{k}="{v}"' for k, v in attrs.items())
    return (f'<geom name="{name}" type="{kind}" {extra} contype="{ROBOT_CONTYPE}" '
            f'conaffinity="{ROBOT_CONAFFINITY}" condim="3" rgba="{rgba}"/>')


def _geoms_for(joint: str, robot: RobotModel) -> list[str]:
    """Collision/visual primitives of the body moved by ``joint`` (torso: ``"Torso"``)."""
    white, grey = "0.9 0.9 0.92 1", "0.35 0.35 0.4 1"
    side: Side = "left" if joint.startswith("L") else "right"
    name = joint[1:] if joint[0] in "LR" else joint  # "LHipPitch" → "HipPitch"
    if joint == "Torso":
        return [_robot_geom("TorsoBox", "box", white, pos="-0.01 0 0.03", size="0.05 0.075 0.08")]
    if joint == "HeadPitch":
        return [_robot_geom("Head", "sphere", white, pos="0.005 0 0.058", size="0.065")]
    if name == "ShoulderRoll":
        return [_robot_geom(f"{joint[0]}UpperArm", "capsule", white, fromto="0.015 0 0 0.09 0 0", size="0.03")]
    if name == "ElbowRoll":
        return [_robot_geom(f"{joint[0]}ForeArm", "capsule", grey, fromto="0.01 0 0 0.05 0 0", size="0.025")]
    if name == "WristYaw":
        return [_robot_geom(f"{joint[0]}HandGeom", "capsule", white, fromto="0.0 0 0 0.07 0 -0.005", size="0.025")]
    if name == "HipPitch":
        return [_robot_geom(f"{joint[0]}Thigh", "capsule", white, fromto="0 0 -0.015 0 0 -0.085", size="0.042")]
    if name == "KneePitch":
        return [_robot_geom(shin_geom_name(side), "capsule", white, fromto="0 0 -0.01 0 0 -0.085", size="0.032")]
    if name == "AnkleRoll":
        sole = robot.sole
        centre = sole.centre_in_ankle(side)
        sole_name, foot_name = foot_geom_names(side)
        sole_pos = (centre[0], centre[1], centre[2] + sole.thickness_m / 2.0)
        sole_size = (sole.length_m / 2.0, sole.width_m / 2.0, sole.thickness_m / 2.0)
        # Instep box: 1 cm shorter at each end and 0.5 cm narrower at each side than the sole.
        foot_pos = (centre[0], centre[1], centre[2] + sole.thickness_m + FOOT_UPPER_HEIGHT_M / 2.0)
        foot_size = (sole.length_m / 2.0 - 0.01, sole.width_m / 2.0 - 0.005, FOOT_UPPER_HEIGHT_M / 2.0)
        geoms = [_robot_geom(sole_name, "box", grey, pos=_f(sole_pos), size=_f(sole_size)),
                 _robot_geom(foot_name, "box", white, pos=_f(foot_pos), size=_f(foot_size))]
        # the sole frame of the kinematics: on the sole plane straight below the ankle
        below_ankle = (0.0, 0.0, -sole.foot_height_m)
        geoms.append(f'<site name="{_PREFIX[side]}Sole" pos="{_f(below_ankle)}" size="0.005" rgba="1 0 0 1"/>')
        for site, p in zip(fsr_site_names(side), robot.fsr_in_ankle_m[side], strict=True):
            geoms.append(f'<site name="{site}" pos="{_f(p)}" size="0.004" rgba="0 0 1 1"/>')
        return geoms
    return []


def _joint_xml(joint: Joint, servo: JointServo) -> str:
    return (f'<joint name="{joint.name}" type="hinge" axis="{_f(joint.axis)}" limited="true" '
            f'range="{_f((joint.lower_rad, joint.upper_rad))}" armature="{_f(servo.armature)}" '
            f'damping="{_f(servo.damping)}" frictionloss="{_f(servo.frictionloss)}"/>')


def _actuator_xml(joint: Joint, servo: JointServo) -> str:
    """The joint's motor: a position servo, or MuJoCo's DC motor run by its position loop (``input="pos"``)."""
    ctrl = f'ctrlrange="{_f((joint.lower_rad, joint.upper_rad))}" ctrllimited="true"'
    if servo.kind == "position":
        kv = f'kv="{_f(servo.kd)}" ' if servo.kd > 0 else ""
        return (f'    <position name="{joint.name}" joint="{joint.name}" kp="{_f(servo.kp)}" {kv}{ctrl} '
                f'forcerange="{_f((-servo.stall_torque_nm, servo.stall_torque_nm))}" forcelimited="true"/>')
    nominal = (DRIVE_VOLTAGE_V, servo.stall_torque_nm, servo.no_load_speed_radps)
    controller = (servo.kp, 0.0, servo.kd, 0.0, 0.0, DRIVE_VOLTAGE_V)
    return (f'    <dcmotor name="{joint.name}" joint="{joint.name}" input="pos" nominal="{_f(nominal)}" '
            f'controller="{_f(controller)}" saturation="{_f((servo.stall_torque_nm, 0.0, 0.0))}" {ctrl}/>')


def _inertial_xml(robot: RobotModel, name: str) -> str:
    link = robot.link(name)
    return (f'<inertial pos="{_f(link.com_m)}" mass="{_f(link.mass_kg)}" '
            f'fullinertia="{_f(link.inertia_kgm2)}"/>')


def _body_xml(robot: RobotModel, joint: Joint, children: dict[str | None, list[Joint]], indent: int,
              servo: ServoProfile) -> list[str]:
    pad = "  " * indent
    lines = [f'{pad}<body name="{joint.name}" pos="{_f(joint.offset_m)}">',
             f"{pad}  {_joint_xml(joint, servo.joint(joint))}",
             f"{pad}  {_inertial_xml(robot, joint.name)}"]
    lines += [f"{pad}  {g}" for g in _geoms_for(joint.name, robot)]
    for child in children.get(joint.name, []):
        lines += _body_xml(robot, child, children, indent + 1, servo)
    lines.append(f"{pad}</body>")
    return lines


def _robot_xml(robot: RobotModel, torso_height_m: float,
               servo: ServoProfile) -> tuple[list[str], list[str], list[str], list[str]]:
    """Worldbody lines, actuator lines, equality lines, contact-pair lines of the robot."""
    children: dict[str | None, list[Joint]] = {}
    for j in robot.joints:
        children.setdefault(j.parent, []).append(j)
    body = [f'    <body name="Torso" pos="0 0 {_f(torso_height_m)}">',
            '      <freejoint name="root"/>',
            f"      {_inertial_xml(robot, 'Torso')}"]
    body += [f"      {g}" for g in _geoms_for("Torso", robot)]
    body.append(f'      <site name="accelerometer" pos="{_f(robot.accelerometer_in_torso_m)}" size="0.005"/>')
    body.append(f'      <site name="gyrometer" pos="{_f(robot.gyrometer_in_torso_m)}" size="0.005"/>')
    for j in children.get(None, []):
        body += _body_xml(robot, j, children, 3, servo)
    body.append("    </body>")

    actuators = [_actuator_xml(j, servo.joint(j)) for j in robot.joints if j.name not in COUPLED_JOINTS]
    equality = [f'    <joint name="{follower}Coupling" joint1="{follower}" joint2="{leader}" '
                f'polycoef="0 1 0 0 0" solref="{_f((COUPLING_TIMECONST_S, 1.0))}"/>'
                for follower, leader in COUPLED_JOINTS.items()]
    pairs = []
    left_foot, right_foot = foot_geom_names("left"), foot_geom_names("right")
    for a in left_foot:
        for b in (*right_foot, shin_geom_name("right")):
            pairs.append(f'    <pair geom1="{a}" geom2="{b}" condim="3"/>')
    for a in right_foot:
        pairs.append(f'    <pair geom1="{a}" geom2="{shin_geom_name("left")}" condim="3"/>')
    return body, actuators, equality, pairs


def _ball_friction(rolling_friction_m: float) -> tuple[float, ...]:
    """The ball–floor pair's five friction coefficients: sliding ×2, torsional, rolling ×2."""
    return (BALL_FLOOR_FRICTION, BALL_FLOOR_FRICTION, BALL_TORSIONAL_FRICTION_M, rolling_friction_m,
            rolling_friction_m)


def _ball_xml(ball_xy: Sequence[float], rolling_friction_m: float) -> list[str]:
    friction = _ball_friction(rolling_friction_m)[1:4]  # sliding, torsional, rolling, as a geom lists them
    return [f'    <body name="ball" pos="{_f((ball_xy[0], ball_xy[1], BALL_RADIUS_M))}">',
            '      <freejoint name="ball"/>',
            f'      <geom name="ball" type="sphere" size="{_f(BALL_RADIUS_M)}" mass="{_f(BALL_MASS_KG)}" '
            f'condim="6" friction="{_f(friction)}" contype="{BALL_CONTYPE}" conaffinity="{BALL_CONAFFINITY}" '
            'material="ball"/>',
            "    </body>"]


def build_mjcf(robot: RobotModel | None, ball_xy: tuple[float, float] | None = (0.15, 0.05),
               physics_dt_s: float = 0.002, ball_rolling_friction_m: float = BALL_ROLLING_FRICTION_M,
               torso_height_m: float = 0.35, servo: str | ServoProfile = DEFAULT_SERVO) -> str:
    """MJCF text of the floor, the robot (None: no robot) and the ball (None: no ball).

    ``ball_xy`` is the ball's position on the floor [m] in the world frame, which
    :class:`omnikick.sim.simulation.Simulation` makes the robot's ground frame at
    reset. ``torso_height_m`` is only the compiled default pose; ``reset`` moves it.
    ``servo`` is a profile of :mod:`omnikick.robot.servos` (or its name).
    """
    if physics_dt_s <= 0:
        raise ParameterError(f"physics_dt_s must be positive, got {physics_dt_s}", field="physics_dt_s")
    gravity = (robot if robot is not None else nao_h25()).gravity_mps2
    world: list[str] = []
    actuators: list[str] = []
    equality: list[str] = []
    pairs: list[str] = []
    if robot is not None:
        world, actuators, equality, pairs = _robot_xml(robot, torso_height_m, servo_profile(servo))
    if ball_xy is not None:
        world += _ball_xml(ball_xy, ball_rolling_friction_m)
        pairs.append(f'    <pair geom1="ball" geom2="floor" condim="6" '
                     f'friction="{_f(_ball_friction(ball_rolling_friction_m))}"/>')
        if robot is not None:
            hitters = [g for side in ("left", "right") for g in (*foot_geom_names(side), shin_geom_name(side))]
            pairs += [f'    <pair geom1="ball" geom2="{g}" condim="3" solref="{_f(BALL_ROBOT_SOLREF)}"/>'
                      for g in hitters]
    name = robot.name if robot is not None else "ball"
    lines = [
        f'<mujoco model="omnikick {name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        f'  <option timestep="{_f(physics_dt_s)}" integrator="implicitfast" cone="elliptic" '
        f'impratio="{_f(IMPRATIO)}" gravity="0 0 {_f(-gravity)}"/>',
        '  <visual><global offwidth="1280" offheight="720"/><quality shadowsize="2048"/></visual>',
        "  <asset>",
        '    <texture name="turf" type="2d" builtin="checker" rgb1="0.20 0.55 0.20" rgb2="0.24 0.60 0.24" '
        'width="256" height="256"/>',
        '    <material name="turf" texture="turf" texrepeat="20 20"/>',
        '    <material name="ball" rgba="0.95 0.95 0.95 1"/>',
        "  </asset>",
        "  <worldbody>",
        '    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" diffuse="0.8 0.8 0.8"/>',
        f'    <geom name="floor" type="plane" size="10 10 0.1" material="turf" friction="{_f(FLOOR_FRICTION)}" '
        f'contype="{WORLD_CONTYPE}" conaffinity="{WORLD_CONAFFINITY}" condim="3"/>',
        *world,
        "  </worldbody>",
    ]
    if actuators:
        lines += ["  <actuator>", *actuators, "  </actuator>"]
    if equality:
        lines += ["  <equality>", *equality, "  </equality>"]
    if pairs:
        lines += ["  <contact>", *pairs, "  </contact>"]
    if robot is not None:
        lines += ["  <sensor>",
                  '    <accelerometer name="accelerometer" site="accelerometer"/>',
                  '    <gyro name="gyrometer" site="gyrometer"/>',
                  "  </sensor>"]
    lines.append("</mujoco>")
    return "\n".join(lines) + "\n"


def build_model(robot: RobotModel | None, **kw: object) -> mujoco.MjModel:
    """Compile :func:`build_mjcf` (same keyword arguments) into a MuJoCo model.

    Every call returns a model of its own (callers edit theirs, e.g. for model error);
    the compiled models of the last few distinct MJCF texts are kept, and a repeated
    text gets a copy (``mj_copyModel``: the same numbers as a fresh compile, faster).
    """
    xml = build_mjcf(robot, **kw)  # type: ignore[arg-type]
    return copy.copy(_compiled(xml))


@functools.lru_cache(maxsize=8)
def _compiled(xml: str) -> mujoco.MjModel:
    """The compiled model of ``xml``; never handed out itself, only copies of it."""
    try:
        return mujoco.MjModel.from_xml_string(xml)
    except ValueError as err:  # MuJoCo reports compile errors as ValueError
        raise SimulationError(f"the generated MJCF does not compile: {err}") from err
