"""The NAO H25 parameter table: the single source of the robot's numbers.

Both the controller's model (``omnikick.kinematics``) and the simulator's model
(``omnikick.sim.mjcf``) are built from :func:`nao_h25`. Numbers are facts from the
NAO documentation and Aldebaran's URDF files as collected in
``reference/nao/nao_parameters.md`` (section numbers below refer to that file).

Frames: Aldebaran's, x forward, y left, z up. Every offset, axis, CoM and inertia
is expressed in torso-aligned axes at the zero pose (legs straight, arms pointing
forward). A link is the rigid body moved by the joint of the same name; its
origin is that joint's origin. The torso frame's origin is 85 mm above the hip
line.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from omnikick.errors import ParameterError

Vec3 = tuple[float, float, float]
Inertia6 = tuple[float, float, float, float, float, float]  # Ixx, Iyy, Izz, Ixy, Ixz, Iyz

# Body order of NAOqi (parameters §2): Head, LArm, LLeg, RLeg, RArm.
JOINT_NAMES: tuple[str, ...] = (
    "HeadYaw", "HeadPitch",
    "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll", "LWristYaw", "LHand",
    "LHipYawPitch", "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
    "RHipYawPitch", "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll",
    "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll", "RWristYaw", "RHand",
)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}
LEG_JOINTS: dict[str, tuple[str, ...]] = {
    side: tuple(f"{side[0].upper()}{j}" for j in
                ("HipYawPitch", "HipRoll", "HipPitch", "KneePitch", "AnklePitch", "AnkleRoll"))
    for side in ("left", "right")
}
#: RHipYawPitch is driven by the LHipYawPitch motor (parameters §2): one degree of freedom.
COUPLED_JOINTS: dict[str, str] = {"RHipYawPitch": "LHipYawPitch"}
FSR_NAMES: tuple[str, ...] = ("FL", "FR", "RL", "RR")

Side = Literal["left", "right"]


@dataclass(frozen=True)
class Joint:
    """A revolute joint and its servo.

    ``offset_m`` is the position of this joint's origin relative to its parent
    joint's origin (or the torso origin) [m], torso-aligned axes at q = 0.
    """

    name: str
    parent: str | None
    offset_m: Vec3
    axis: Vec3
    lower_rad: float
    upper_rad: float
    max_speed_radps: float
    max_torque_nm: float

    def __post_init__(self) -> None:
        if not self.lower_rad < self.upper_rad:
            raise ParameterError(f"joint {self.name}: lower limit {self.lower_rad} >= upper {self.upper_rad}")
        if self.max_speed_radps <= 0 or self.max_torque_nm <= 0:
            raise ParameterError(f"joint {self.name}: speed and torque limits must be positive")


@dataclass(frozen=True)
class Link:
    """Mass properties of the body moved by joint ``name`` (or of the torso).

    ``com_m`` is in the link frame [m]; ``inertia_kgm2`` is about the CoM
    (Ixx, Iyy, Izz, Ixy, Ixz, Iyz) [kg m²], torso-aligned axes at q = 0.
    """

    name: str
    mass_kg: float
    com_m: Vec3
    inertia_kgm2: Inertia6

    def __post_init__(self) -> None:
        if self.mass_kg <= 0:
            raise ParameterError(f"link {self.name}: mass must be positive, got {self.mass_kg}")


@dataclass(frozen=True)
class Sole:
    """Rectangular sole outline of the LEFT foot in the AnkleRoll frame [m].

    The right sole is the mirror image (y → −y). ``inner`` is towards the other
    foot (−y for the left foot).
    """

    front_m: float
    back_m: float
    inner_m: float
    outer_m: float
    foot_height_m: float  # AnkleRoll axis → sole plane
    thickness_m: float

    @property
    def length_m(self) -> float:
        return self.front_m + self.back_m

    @property
    def width_m(self) -> float:
        return self.inner_m + self.outer_m

    def centre_in_ankle(self, side: Side) -> np.ndarray:
        """Centre of the sole rectangle in the ankle frame, on the sole plane, shape (3,)."""
        y = (self.outer_m - self.inner_m) / 2.0
        return np.array([(self.front_m - self.back_m) / 2.0, y if side == "left" else -y,
                         -self.foot_height_m])


@dataclass(frozen=True)
class RobotModel:
    """Everything omnikick knows about one robot; see the module docstring."""

    name: str
    joints: tuple[Joint, ...]
    links: tuple[Link, ...]  # links[0] is the torso; the rest are named after their joint
    fsr_in_ankle_m: dict[str, np.ndarray] = field(repr=False)  # side → (4, 3) FL, FR, RL, RR
    fsr_max_n: float
    accelerometer_in_torso_m: Vec3
    gyrometer_in_torso_m: Vec3
    sole: Sole
    gravity_mps2: float = 9.81

    @property
    def joint_index(self) -> dict[str, int]:
        return {j.name: i for i, j in enumerate(self.joints)}

    def joint(self, name: str) -> Joint:
        for j in self.joints:
            if j.name == name:
                return j
        raise ParameterError(f"unknown joint {name!r}; valid: {', '.join(j.name for j in self.joints)}")

    def link(self, name: str) -> Link:
        for link in self.links:
            if link.name == name:
                return link
        raise ParameterError(f"unknown link {name!r}")

    @property
    def total_mass_kg(self) -> float:
        return float(sum(link.mass_kg for link in self.links))

    @property
    def lower_limits_rad(self) -> np.ndarray:
        return np.array([j.lower_rad for j in self.joints])

    @property
    def upper_limits_rad(self) -> np.ndarray:
        return np.array([j.upper_rad for j in self.joints])

    @property
    def max_speeds_radps(self) -> np.ndarray:
        return np.array([j.max_speed_radps for j in self.joints])

    @property
    def thigh_length_m(self) -> float:
        return -self.joint("LKneePitch").offset_m[2]

    @property
    def tibia_length_m(self) -> float:
        return -self.joint("LAnklePitch").offset_m[2]

    @property
    def hip_offset_m(self) -> Vec3:
        """Torso origin → LHipYawPitch [m]."""
        return self.joint("LHipYawPitch").offset_m

    def with_link_masses_scaled(self, factors: dict[str, float]) -> RobotModel:
        """A copy with some link masses (and inertias) scaled, for model-error studies."""
        links = tuple(
            replace(link, mass_kg=link.mass_kg * factors.get(link.name, 1.0),
                    inertia_kgm2=tuple(v * factors.get(link.name, 1.0) for v in link.inertia_kgm2))  # type: ignore[arg-type]
            for link in self.links
        )
        return replace(self, links=links)


# ---------------------------------------------------------------------------
# The numbers. Lengths [m] (parameters §1), limits [rad] and speeds [rad/s] (§2),
# masses, CoMs and inertias about the CoM (§3), FSRs (§4).
# Servo torque = motor stall torque × gear reduction (parameters §2, "Motors"):
MOTOR_1A_NM = 0.0595 * 201.3   # legs: HipYawPitch, HipRoll, AnkleRoll
MOTOR_1B_NM = 0.0595 * 130.85  # legs: HipPitch, KneePitch, AnklePitch
MOTOR_2A_NM = 0.0151 * 150.27  # HeadYaw, ShoulderPitch, ElbowYaw
MOTOR_2B_NM = 0.0151 * 173.22  # HeadPitch, ShoulderRoll, ElbowRoll
MOTOR_3A_NM = 0.00152 * 800.0  # WristYaw
MOTOR_4A_NM = 0.00008 * 372.0  # Hand
HAND_MASS_KG = 1e-5  # V6 fingers are massless in the URDF; MuJoCo needs a positive mass

_X: Vec3 = (1.0, 0.0, 0.0)
_Y: Vec3 = (0.0, 1.0, 0.0)
_Z: Vec3 = (0.0, 0.0, 1.0)
_S = 0.7071067811865476


def _arm(side: Side) -> list[Joint]:
    s = 1.0 if side == "left" else -1.0
    p = "L" if side == "left" else "R"
    roll = (-0.3142, 1.3265) if side == "left" else (-1.3265, 0.3142)
    elbow = (-1.5446, -0.0349) if side == "left" else (0.0349, 1.5446)
    return [
        Joint(f"{p}ShoulderPitch", None, (0.0, s * 0.098, 0.100), _Y, -2.0857, 2.0857, 8.26797, MOTOR_2A_NM),
        Joint(f"{p}ShoulderRoll", f"{p}ShoulderPitch", (0.0, 0.0, 0.0), _Z, *roll, 7.19407, MOTOR_2B_NM),
        Joint(f"{p}ElbowYaw", f"{p}ShoulderRoll", (0.105, s * 0.015, 0.0), _X, -2.0857, 2.0857, 8.26797, MOTOR_2A_NM),
        Joint(f"{p}ElbowRoll", f"{p}ElbowYaw", (0.0, 0.0, 0.0), _Z, *elbow, 7.19407, MOTOR_2B_NM),
        Joint(f"{p}WristYaw", f"{p}ElbowRoll", (0.05595, 0.0, 0.0), _X, -1.8238, 1.8238, 24.6229, MOTOR_3A_NM),
        Joint(f"{p}Hand", f"{p}WristYaw", (0.05775, 0.0, -0.01231), _X, 0.0, 1.0, 8.33, MOTOR_4A_NM),
    ]


def _leg(side: Side) -> list[Joint]:
    s = 1.0 if side == "left" else -1.0
    p = "L" if side == "left" else "R"
    if side == "left":
        hip_roll, knee, ankle_pitch, ankle_roll = (
            (-0.379472, 0.790477), (-0.092346, 2.112528), (-1.189516, 0.922747), (-0.397880, 0.769001))
    else:
        hip_roll, knee, ankle_pitch, ankle_roll = (
            (-0.790477, 0.379472), (-0.103083, 2.120198), (-1.186448, 0.932056), (-0.768992, 0.397935))
    return [
        Joint(f"{p}HipYawPitch", None, (0.0, s * 0.050, -0.085), (0.0, _S, -s * _S),
              -1.145303, 0.740810, 4.16174, MOTOR_1A_NM),
        Joint(f"{p}HipRoll", f"{p}HipYawPitch", (0.0, 0.0, 0.0), _X, *hip_roll, 4.16174, MOTOR_1A_NM),
        Joint(f"{p}HipPitch", f"{p}HipRoll", (0.0, 0.0, 0.0), _Y, -1.535889, 0.484090, 6.40239, MOTOR_1B_NM),
        Joint(f"{p}KneePitch", f"{p}HipPitch", (0.0, 0.0, -0.100), _Y, *knee, 6.40239, MOTOR_1B_NM),
        Joint(f"{p}AnklePitch", f"{p}KneePitch", (0.0, 0.0, -0.1029), _Y, *ankle_pitch, 6.40239, MOTOR_1B_NM),
        Joint(f"{p}AnkleRoll", f"{p}AnklePitch", (0.0, 0.0, 0.0), _X, *ankle_roll, 4.16174, MOTOR_1A_NM),
    ]


def _head() -> list[Joint]:
    return [
        Joint("HeadYaw", None, (0.0, 0.0, 0.1265), _Z, -2.0857, 2.0857, 8.26797, MOTOR_2A_NM),
        Joint("HeadPitch", "HeadYaw", (0.0, 0.0, 0.0), _Y, -0.6720, 0.5149, 7.19407, MOTOR_2B_NM),
    ]


# (mass, CoM, inertia about CoM) per link, parameters §3 (V5 = U5; V6 head = U6).
_LINKS: dict[str, tuple[float, Vec3, Inertia6]] = {
    "Torso": (1.04956, (-0.00413, 0.0, 0.04342),
              (3.083610e-03, 2.883500e-03, 1.592400e-03, 1.431160e-05, -3.302110e-05, -2.707930e-05)),
    "HeadYaw": (0.07842, (-0.00001, 0.0, -0.02742),
                (1.603240e-05, 1.703940e-05, 5.533720e-06, 1.570000e-09, 3.162760e-09, -5.295000e-08)),
    "LShoulderPitch": (0.09304, (-0.00165, -0.02663, 0.00014),
                       (1.830250e-05, 1.390050e-05, 2.018620e-05, 2.060110e-06, 1.887760e-09, -3.665920e-07)),
    "LShoulderRoll": (0.15777, (0.02455, 0.00563, 0.00330),
                      (8.718100e-05, 2.747120e-04, 2.418120e-04, -2.533810e-05, -1.421300e-05, 4.714390e-07)),
    "LElbowYaw": (0.06483, (-0.02744, 0.0, -0.00014),
                  (5.595880e-06, 2.661790e-05, 2.762940e-05, 4.210000e-09, 2.922410e-07, -1.840000e-09)),
    "LElbowRoll": (0.07761, (0.02556, 0.00281, 0.00076),
                   (2.467460e-05, 3.838370e-05, 3.597080e-05, 3.231520e-06, 1.582210e-06, 1.391940e-07)),
    "LWristYaw": (0.18533, (0.03434, -0.00088, 0.00308),
                  (6.864770e-05, 1.357560e-04, 1.332280e-04, 1.154650e-07, -2.872540e-06, 2.675390e-06)),
    "RShoulderPitch": (0.09304, (-0.00165, 0.02663, 0.00014),
                       (1.830250e-05, 1.390050e-05, 2.018620e-05, -2.060110e-06, 1.887760e-09, 3.665920e-07)),
    "RShoulderRoll": (0.15777, (0.02455, -0.00563, 0.00330),
                      (1.034010e-04, 2.707700e-04, 2.545290e-04, 5.488490e-05, -1.326430e-05, 9.167070e-06)),
    "RElbowYaw": (0.06483, (-0.02744, 0.0, -0.00014),
                  (5.595880e-06, 2.661790e-05, 2.762940e-05, 4.210000e-09, 2.922410e-07, -1.840000e-09)),
    "RElbowRoll": (0.07761, (0.02556, -0.00281, 0.00076),
                   (2.473310e-05, 3.847190e-05, 3.593190e-05, -3.241800e-06, 9.064510e-07, -1.388040e-07)),
    "RWristYaw": (0.18533, (0.03434, 0.00088, 0.00308),
                  (6.864770e-05, 1.357560e-04, 1.332280e-04, 1.131650e-05, -2.872540e-06, 3.680030e-06)),
    "LHipYawPitch": (0.06981, (-0.00781, -0.01114, 0.02661),
                     (2.340700e-05, 4.763550e-05, 4.970210e-05, 1.079220e-06, -1.760030e-06, 2.760580e-06)),
    "LHipRoll": (0.14053, (-0.01549, 0.00029, -0.00515),
                 (2.384450e-05, 6.082460e-05, 5.436910e-05, -6.536050e-07, 7.128930e-06, -2.140720e-07)),
    "LHipPitch": (0.38968, (0.00138, 0.00221, -0.05373),
                  (5.098440e-04, 4.653580e-04, 3.010980e-04, 2.112960e-06, 5.641290e-05, -7.910290e-06)),
    "LKneePitch": (0.30142, (0.00453, 0.00225, -0.04936),
                   (4.461710e-04, 3.880840e-04, 1.855160e-04, 3.705840e-06, -3.090080e-05, 6.019530e-06)),
    "LAnklePitch": (0.13416, (0.00045, 0.00029, 0.00685),
                    (3.220340e-05, 6.794300e-05, 5.482690e-05, -8.832120e-09, 4.275490e-06, 2.848490e-07)),
    "LAnkleRoll": (0.17184, (0.02542, 0.00330, -0.03239),
                   (8.729110e-05, 3.530240e-04, 4.128460e-04, 8.719250e-06, -2.105630e-06, 3.734590e-07)),
    "RHipYawPitch": (0.06981, (-0.00781, 0.01114, 0.02661),
                     (3.187660e-05, 5.183610e-05, 5.396570e-05, -1.071520e-06, -1.772950e-06, -7.006640e-06)),
    "RHipRoll": (0.14053, (-0.01549, -0.00029, -0.00515),
                 (2.384750e-05, 6.082400e-05, 5.437270e-05, 6.120850e-07, 7.102350e-06, 2.123920e-07)),
    "RHipPitch": (0.38968, (0.00138, -0.00221, -0.05373),
                  (5.106070e-04, 4.665000e-04, 3.013330e-04, -2.027990e-06, 5.698930e-05, 7.095630e-06)),
    "RKneePitch": (0.30142, (0.00453, -0.00225, -0.04936),
                   (4.469210e-04, 3.877110e-04, 1.837410e-04, -3.968720e-06, -3.940090e-05, -5.000340e-06)),
    "RAnklePitch": (0.13416, (0.00045, -0.00029, 0.00685),
                    (3.220170e-05, 6.798850e-05, 5.487470e-05, 4.683210e-08, 4.288210e-06, -2.710890e-07)),
    "RAnkleRoll": (0.17184, (0.02542, -0.00330, -0.03239),
                   (8.715130e-05, 3.521560e-04, 4.121250e-04, -8.539920e-06, -2.351840e-06, -4.817080e-07)),
}
_HEAD_V5 = (0.60533, (-0.00112, 0.0, 0.05258),
            (9.577660e-04, 8.168360e-04, 9.849760e-04, 8.788140e-06, 5.337020e-06, -2.995790e-05))
_HEAD_V6 = (0.65973, (0.00109, 0.00146, 0.05719),
            (7.70970e-04, 6.80374e-04, 7.14702e-04, 4.76784e-06, 9.62477e-06, -1.85791e-05))
_HAND = (HAND_MASS_KG, (0.0, 0.0, 0.0), (1e-9, 1e-9, 1e-9, 0.0, 0.0, 0.0))

# FSR positions (x, y) in the AnkleRoll frame [m], parameters §4; order FL, FR, RL, RR.
_FSR_XY = {
    "left": ((0.07025, 0.0299), (0.07025, -0.0231), (-0.03025, 0.0299), (-0.02965, -0.0191)),
    "right": ((0.07025, 0.0231), (0.07025, -0.0299), (-0.03025, 0.0191), (-0.02965, -0.0299)),
}
FOOT_HEIGHT_M = 0.04519  # AnkleRoll → sole (parameters §1, BH value)


def nao_h25(version: Literal["V5", "V6"] = "V6") -> RobotModel:
    """The NAO H25 table, V6 by default (V5 differs only in the head)."""
    if version not in ("V5", "V6"):
        raise ParameterError(f"unknown NAO version {version!r}; valid: V5, V6")
    joints = (*_head(), *_arm("left"), *_leg("left"), *_leg("right"), *_arm("right"))
    order = {j.name: i for i, j in enumerate(joints)}
    if tuple(order) != JOINT_NAMES:
        raise ParameterError("joint table is out of NAOqi order")
    table = dict(_LINKS)
    table["HeadPitch"] = _HEAD_V6 if version == "V6" else _HEAD_V5
    table["LHand"] = _HAND
    table["RHand"] = _HAND
    links = (Link("Torso", *table["Torso"]),
             *(Link(j.name, *table[j.name]) for j in joints))
    fsr = {side: np.array([(x, y, -FOOT_HEIGHT_M) for x, y in xy]) for side, xy in _FSR_XY.items()}
    return RobotModel(
        name=f"NAO H25 {version}",
        joints=joints,
        links=links,
        fsr_in_ankle_m=fsr,
        fsr_max_n=25.0,
        accelerometer_in_torso_m=(-0.008, 0.00606, 0.027),
        gyrometer_in_torso_m=(-0.008, 0.006, 0.029),
        # Outline after B-Human's robotDimensions (parameters §4), length trimmed to 155 mm.
        sole=Sole(front_m=0.105, back_m=0.050, inner_m=0.038, outer_m=0.048,
                  foot_height_m=FOOT_HEIGHT_M, thickness_m=0.012),
    )


def mirror_side(side: Side) -> Side:
    return "right" if side == "left" else "left"
