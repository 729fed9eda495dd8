"""The MuJoCo adapter: sensors in, joint targets out, ground truth kept apart (DESIGN §4, §5).

Frames: the world frame of the simulation is the robot's ground frame at
:meth:`Simulation.reset` — origin on the floor midway between the soles, x forward,
y left, z up. Ground-truth quantities are in that frame.

The controller sees only :meth:`Simulation.read_sensors` (what the real NAO
reports); :meth:`Simulation.truth` is for metrics and tests.

FSR model. The real NAO has 4 force sensors at the corners of a quadrilateral
under each sole. Here each foot's floor contacts (``mj_contactForce``) are reduced
to the total normal force ``F`` [N] and the centre of pressure ``c`` in the ankle
frame. ``c`` is written in bilinear coordinates (u, v) ∈ [0, 1]² of the FSR
quadrilateral, ``c = (1−u)(1−v) p_RR + (1−u) v p_RL + u (1−v) p_FR + u v p_FL``
(inverse map by Newton steps; clamping (u, v) to [0, 1]² clips ``c`` to the
quadrilateral), and each FSR reads ``F`` times its bilinear weight. So the four
readings sum to ``F`` and their force-weighted centre is ``c`` — the same ZMP an
ideal FSR array would give — before the 0–25 N clip of the real sensors.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from omnikick._jit import jit
from omnikick.errors import ParameterError, SimulationError
from omnikick.interface import JointCommand, SensorReadings
from omnikick.kinematics.kernels import np_clip
from omnikick.robot.nao import COUPLED_JOINTS, JOINT_NAMES, RobotModel, Side, nao_h25
from omnikick.robot.posture import bent_knee_stand
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile, servo_profile
from omnikick.sim.mjcf import build_model, foot_geom_names

_SIDES: tuple[Side, Side] = ("left", "right")
_NEWTON_STEPS = 6
#: Ball centre to sole frame distance beyond which the ball cannot touch that foot [m]
#: (ball radius + the farthest point of the foot geoms from the sole frame, with margin).
_BALL_NEAR_FOOT_M = 0.25


#: The simulator's integration step [s]; a control period is a whole number of them.
PHYSICS_DT_S = 0.002
#: The most integration steps in one control period (50 ms, the engine's longest period).
MAX_CONTROL_STEPS = 25


def is_control_period(dt_s: float) -> bool:
    """Whether ``dt_s`` [s] is a control period the command line and the studies accept.

    That is 1 to :data:`MAX_CONTROL_STEPS` whole integration steps of :data:`PHYSICS_DT_S`.
    """
    steps = dt_s / PHYSICS_DT_S
    return math.isfinite(steps) and 1 <= round(steps) <= MAX_CONTROL_STEPS and abs(steps - round(steps)) <= 1e-6


@dataclass(frozen=True)
class GroundTruth:
    """What the simulator knows and the controller must not, in the ground frame at reset.

    Attributes:
        time_s: simulation time [s].
        torso_pos_m: torso origin, shape (3,) [m].
        torso_rot: torso orientation (columns = torso axes in the ground frame), shape (3, 3).
        com_m: whole-body centre of mass, shape (3,) [m].
        sole_pos_m: side → sole frame origin (on the sole plane below the ankle), shape (3,) [m].
        sole_rot: side → sole (= ankle) orientation, shape (3, 3).
        cop_m: centre of pressure of all robot–floor contact forces on the floor, shape (3,) [m], or None.
        contact_force_z_n: total vertical floor contact force on the robot [N].
        ball_pos_m, ball_vel_mps: ball centre and linear velocity, shape (3,) [m], [m/s], or None (no ball).
        joint_positions_rad, joint_velocities_radps, joint_torques_nm: shape (26,), JOINT_NAMES order;
            the torque is the servo's (actuator) torque, 0 for RHipYawPitch (driven by the L motor).
        ball_foot_contact: a foot geom of the robot touches the ball.

    """

    time_s: float
    torso_pos_m: np.ndarray
    torso_rot: np.ndarray
    com_m: np.ndarray
    sole_pos_m: dict[str, np.ndarray]
    sole_rot: dict[str, np.ndarray]
    cop_m: np.ndarray | None
    contact_force_z_n: float
    ball_pos_m: np.ndarray | None
    ball_vel_mps: np.ndarray | None
    joint_positions_rad: np.ndarray
    joint_velocities_radps: np.ndarray
    joint_torques_nm: np.ndarray
    ball_foot_contact: bool


@dataclass(frozen=True)
class FootContact:
    """One foot's floor contact wrench reduced to what FSRs can see, in the ankle frame.

    Attributes:
        normal_force_n: total force along the sole normal (ankle z) [N], ≥ 0.
        cop_in_ankle_m: centre of pressure (x, y) in the ankle frame, shape (2,) [m]; zeros if no force.

    """

    normal_force_n: float
    cop_in_ankle_m: np.ndarray


@dataclass(frozen=True)
class StandResult:
    """Outcome of :func:`run_stand`: ``fell`` at any time, torso height [m] and CoM xy [m] at the end."""

    fell: bool
    torso_height_m: float
    com_xy_m: np.ndarray
    sim_seconds_per_wall_second: float


def bilinear_fsr_weights(quad_xy: np.ndarray, point_xy: np.ndarray) -> np.ndarray:
    """Weights (4,) in FL, FR, RL, RR order with Σ w = 1 and Σ w_i p_i = point, clipped to the quad.

    ``quad_xy`` are the FSR positions, shape (4, 2) [m], order FL, FR, RL, RR;
    ``point_xy`` shape (2,) [m]. Bilinear coordinates: u from rear (0) to front (1),
    v from right (0) to left (1); ``p(u, v)`` is inverted by Newton steps from the
    centre (the compiled :func:`_bilinear_into`, which the sensor readings use too).
    """
    quad = tuple(float(c) for c in np.asarray(quad_xy, dtype=float).ravel())
    return _bilinear_weights(quad, float(point_xy[0]), float(point_xy[1]))


def _bilinear_weights(quad: tuple[float, ...], px: float, py: float) -> np.ndarray:
    """:func:`bilinear_fsr_weights` with the quad as 8 floats (FL x, y, FR x, y, RL x, y, RR x, y)."""
    out = np.empty(4)
    _bilinear_into(np.asarray(quad, dtype=float), px, py, 1.0, out)
    return out


@jit
def _slew(setpoint: np.ndarray, target: np.ndarray, max_step: np.ndarray, out: np.ndarray) -> None:
    """The servo setpoints of one control period's substeps into ``out`` (substeps, nu); ``setpoint`` ends there.

    Per substep ``setpoint += clip(target − setpoint, −max_step, max_step)`` (NaN propagates as in np.clip).
    """
    for s in range(out.shape[0]):
        for i in range(setpoint.shape[0]):
            setpoint[i] += np_clip(target[i] - setpoint[i], -max_step[i], max_step[i])
            out[s, i] = setpoint[i]


@jit
def _clip_into(values: np.ndarray, index: np.ndarray, lower: np.ndarray, upper: np.ndarray,
               out: np.ndarray) -> None:
    """``out[:] = np.clip(values[index], lower, upper)`` (NaN propagates)."""
    for i in range(index.shape[0]):
        out[i] = np_clip(values[index[i]], lower[i], upper[i])


@jit
def _equal(a: np.ndarray, b: np.ndarray) -> bool:
    for i in range(a.shape[0]):
        if not a[i] == b[i]:
            return False
    return True


def _same_values(a: npt.ArrayLike, b: np.ndarray) -> bool:
    """``np.array_equal(a, b)`` for a float vector ``b``, compiled for the usual float-vector ``a``."""
    if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.shape == b.shape and a.ndim == 1:
        return bool(_equal(a, b))
    return bool(np.array_equal(a, b))


@jit
def _ball_touches_foot(xpos: np.ndarray, site_xpos: np.ndarray, ball_body: int, sole_sites: np.ndarray,
                       near_m2: float, geom: np.ndarray, ball_geom: int, is_foot_geom: np.ndarray) -> bool:
    """A foot geom touches the ball: contact pairs ``geom`` (ncon, 2); none if both soles are farther than √near_m2."""
    nearest = math.inf
    for k in range(sole_sites.shape[0]):
        acc = 0.0
        for a in range(3):
            d = site_xpos[sole_sites[k], a] - xpos[ball_body, a]
            acc += d * d
        if not math.isnan(nearest) and (math.isnan(acc) or acc < nearest):  # NaN wins, as in np.min
            nearest = acc
    if nearest > near_m2:
        return False
    for c in range(geom.shape[0]):
        g1, g2 = geom[c, 0], geom[c, 1]
        if (g1 == ball_geom and is_foot_geom[g2]) or (g2 == ball_geom and is_foot_geom[g1]):
            return True
    return False


@jit
def _robot_floor_sign(g1: int, g2: int, efc_address: int, floor: int, is_robot_geom: np.ndarray) -> tuple[int, float]:
    """The robot geom of a contact and the sign that makes its force the floor's push on the robot.

    ``(other, ±1.0)`` for a robot–floor contact with a force in ``efc_force``, ``(-1, 0.0)`` for any
    other. With the model's elliptic cones, ``efc_force[efc_address:+3]`` holds the contact's force in
    its frame (normal, tangent 1, tangent 2), which is what ``mj_contactForce`` returns; the normal
    points from geom1 to geom2.
    """
    floor1 = g1 == floor
    other = g2 if floor1 else g1
    if not ((floor1 or g2 == floor) and is_robot_geom[other] and efc_address >= 0):
        return -1, 0.0
    return other, 1.0 if floor1 else -1.0


@jit
def _foot_loads(contacts: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], efc_force: np.ndarray, floor: int,
                is_robot_geom: np.ndarray, feet: tuple[np.ndarray, np.ndarray], bodies: tuple[np.ndarray, np.ndarray],
                out: np.ndarray) -> None:
    """Per foot (columns left, right) the floor contacts' total sole-normal force and its moments into ``out`` (3, 2).

    Rows: Σ f_n [N], Σ f_n · x and Σ f_n · y [N m] with x, y the contact point in the ankle frame (the
    robot–floor contacts of :func:`_robot_floor_sign`). ``contacts``: MuJoCo's contact fields
    ``(geom, efc_address, frame, pos)``; ``feet``: each geom's foot (0 left, 1 right, −1 none) and each
    foot's ankle body; ``bodies``: the bodies' ``(xmat, xpos)``.
    """
    geom, efc_address, frame, pos = contacts
    side_code, foot_body = feet
    xmat, xpos = bodies
    out[:] = 0.0
    fw = np.empty(3)
    for k in range(geom.shape[0]):
        adr = efc_address[k]
        other, sign = _robot_floor_sign(geom[k, 0], geom[k, 1], adr, floor, is_robot_geom)
        if other < 0:
            continue
        side = side_code[other]
        if side < 0:
            continue
        for j in range(3):  # the floor's force on the robot in the world frame
            acc = 0.0
            for i in range(3):
                acc += frame[k, 3 * i + j] * efc_force[adr + i]
            fw[j] = acc * sign
        body = foot_body[side]
        f_n = 0.0
        for j in range(3):
            f_n += fw[j] * xmat[body, 3 * j + 2]
        px = 0.0
        py = 0.0
        for j in range(3):
            r = pos[k, j] - xpos[body, j]
            px += r * xmat[body, 3 * j]
            py += r * xmat[body, 3 * j + 1]
        out[0, side] += f_n
        out[1, side] += f_n * px
        out[2, side] += f_n * py


@jit
def _floor_pressure(geom: np.ndarray, efc_address: np.ndarray, frame: np.ndarray, pos: np.ndarray,
                    efc_force: np.ndarray, floor: int, is_robot_geom: np.ndarray, out: np.ndarray) -> None:
    """All robot–floor contacts' Σ f_z [N], Σ f_z · x and Σ f_z · y [N m] in the world frame into ``out`` (3,).

    The contacts are those of :func:`_robot_floor_sign`, the force the floor's push on the robot.
    """
    out[:] = 0.0
    for k in range(geom.shape[0]):
        adr = efc_address[k]
        other, sign = _robot_floor_sign(geom[k, 0], geom[k, 1], adr, floor, is_robot_geom)
        if other < 0:
            continue
        fz = 0.0
        for i in range(3):
            fz += frame[k, 3 * i + 2] * efc_force[adr + i]
        fz *= sign
        out[0] += fz
        out[1] += fz * pos[k, 0]
        out[2] += fz * pos[k, 1]


@jit
def _bilinear_into(quad: np.ndarray, px: float, py: float, force: float, out: np.ndarray) -> None:
    """``force`` × the bilinear FSR weights of the point (``quad``: the 8 floats of :func:`_bilinear_weights`) into ``out`` (4,).

    Newton steps on ``p(u, v)`` from the centre (see :func:`bilinear_fsr_weights`), then
    (u, v) clamped to [0, 1]² as Python's ``min(max(u, 0.0), 1.0)`` does, NaN included.
    """
    flx, fly, frx, fry, rlx, rly, rrx, rry = quad[0], quad[1], quad[2], quad[3], quad[4], quad[5], quad[6], quad[7]
    u = v = 0.5
    for _ in range(_NEWTON_STEPS):
        a, b, c, e = (1 - u) * (1 - v), (1 - u) * v, u * (1 - v), u * v  # RR, RL, FR, FL
        rx = px - (a * rrx + b * rlx + c * frx + e * flx)
        ry = py - (a * rry + b * rly + c * fry + e * fly)
        if rx * rx + ry * ry < 1e-24:
            break
        dux, duy = (1 - v) * (frx - rrx) + v * (flx - rlx), (1 - v) * (fry - rry) + v * (fly - rly)
        dvx, dvy = (1 - u) * (rlx - rrx) + u * (flx - frx), (1 - u) * (rly - rry) + u * (fly - fry)
        det = dux * dvy - duy * dvx
        u += (rx * dvy - ry * dvx) / det
        v += (dux * ry - duy * rx) / det
    if 0.0 > u:
        u = 0.0
    if 1.0 < u:
        u = 1.0
    if 0.0 > v:
        v = 0.0
    if 1.0 < v:
        v = 1.0
    out[0] = force * (u * v)
    out[1] = force * (u * (1 - v))
    out[2] = force * ((1 - u) * v)
    out[3] = force * ((1 - u) * (1 - v))


@jit
def _fsr_readings(loads: np.ndarray, quads: np.ndarray, fsr_max_n: float, clip: bool, out: np.ndarray) -> None:
    """Both feet's FSR readings (2, 4) [N] from :func:`_foot_loads` (``clip``: to the sensors' 0..fsr_max_n).

    :meth:`Simulation.foot_contacts` then :meth:`Simulation.fsr_forces`, operation by operation:
    the CoP is the moment over the force above 1e-9 N (else the centre), the force is clipped at 0.
    """
    for side in range(2):
        f = loads[0, side]
        force = 0.0 if 0.0 > f else f  # Python's max(f, 0.0)
        if force <= 0.0:
            for i in range(4):
                out[side, i] = 0.0
        elif f > 1e-9:
            _bilinear_into(quads[side], loads[1, side] / f, loads[2, side] / f, force, out[side])
        else:
            _bilinear_into(quads[side], 0.0, 0.0, force, out[side])
        if clip:
            for i in range(4):
                out[side, i] = np_clip(out[side, i], 0.0, fsr_max_n)


@jit
def _joint_power(force: np.ndarray, qvel: np.ndarray, dof: np.ndarray) -> float:
    """``np.abs(force * qvel[dof]).sum()`` for 8 ≤ n ≤ 128 servos, summed in NumPy's order.

    NumPy's float sum of a contiguous array of 8 to 128 entries runs eight strided
    accumulators, adds them pairwise and the leftover entries one by one.
    """
    n = force.shape[0]
    r = np.empty(8)
    for j in range(8):
        r[j] = abs(force[j] * qvel[dof[j]])
    i = 8
    while i < n - n % 8:
        for j in range(8):
            r[j] += abs(force[i + j] * qvel[dof[i + j]])
        i += 8
    res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    while i < n:
        res += abs(force[i] * qvel[dof[i]])
        i += 1
    return 0.0 + res


class Simulation:
    """The NAO in MuJoCo, stepped at the control period with servo-like position actuators.

    Args:
        robot: the parameter table the model is generated from (the simulator's copy).
        physics_dt_s: MuJoCo time step [s].
        control_dt_s: period of :meth:`step` [s], an integer multiple of ``physics_dt_s``.
        ball_xy: ball position on the floor in the ground frame [m], or None for no ball.
        seed: seed of the simulator's random generator (for noise and perturbations).
        servo: the servo profile (:mod:`omnikick.robot.servos`), or its name.

    """

    def __init__(self, robot: RobotModel | None = None, physics_dt_s: float = PHYSICS_DT_S,
                 control_dt_s: float = 0.01,
                 ball_xy: tuple[float, float] | None = (0.15, 0.05), seed: int = 0,
                 servo: str | ServoProfile = DEFAULT_SERVO) -> None:
        self.robot = robot if robot is not None else nao_h25()
        self.servo = servo_profile(servo)
        ratio = control_dt_s / physics_dt_s
        if physics_dt_s <= 0 or ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ParameterError(f"control_dt_s {control_dt_s} s must be a positive integer multiple of "
                                 f"physics_dt_s {physics_dt_s} s", field="control_dt_s")
        self.physics_dt_s = physics_dt_s
        self.control_dt_s = control_dt_s
        self.substeps = int(round(ratio))
        self.ball_xy = ball_xy
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.model = build_model(self.robot, ball_xy=ball_xy, physics_dt_s=physics_dt_s, servo=self.servo)
        self.data = mujoco.MjData(self.model)
        self._cache_indices()
        self._target = np.zeros(self.model.nu)
        self._setpoint = np.zeros(self.model.nu)
        self._max_step = self._act_speed * physics_dt_s
        self._substep_setpoints = np.zeros((self.substeps, self.model.nu))
        self._loads = np.zeros((3, 2))
        self._pressure = np.zeros(3)  # work array of _floor_pressure
        self.reset()

    # -- construction -------------------------------------------------------------------------
    def _cache_indices(self) -> None:
        m = self.model
        names = tuple(j.name for j in self.robot.joints)
        if names != JOINT_NAMES:
            raise ParameterError("the robot table's joints are not in JOINT_NAMES order")
        self._qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in names])
        self._dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in names])
        act_names = [n for n in names if n not in COUPLED_JOINTS]
        self._act_joint = np.array([names.index(n) for n in act_names])  # actuator → joint index
        if [m.actuator(i).name for i in range(m.nu)] != act_names:
            raise ParameterError("actuator order differs from the joint table")
        ratings = [self.servo.joint(self.robot.joints[i]) for i in self._act_joint]
        self._act_speed = np.array([r.no_load_speed_radps for r in ratings])  # the setpoints' speed limit
        #: Per actuator: the profile's stall torque [N·m], no-load speed [rad/s] and continuous rating [N·m].
        self.stall_torque_nm = np.array([r.stall_torque_nm for r in ratings])
        self.no_load_speed_radps = np.array([r.no_load_speed_radps for r in ratings])
        self.continuous_torque_nm = np.array([r.continuous_torque_nm for r in ratings])
        #: The actuator names, in actuator order (JOINT_NAMES without RHipYawPitch).
        self.actuator_names: tuple[str, ...] = tuple(act_names)
        self._act_dadr = self._dadr[self._act_joint]
        self._act_force_range = m.actuator_forcerange.copy()
        self._torso = m.body("Torso").id
        root = m.joint("root")
        self._root_q = int(m.jnt_qposadr[root.id])
        self._root_v = int(m.jnt_dofadr[root.id])
        self._floor = m.geom("floor").id
        self._foot_body = {s: m.body(f"{s[0].upper()}AnkleRoll").id for s in _SIDES}
        self._foot_body_ids = np.array([self._foot_body[s] for s in _SIDES])
        self._sole_site = {s: m.site(f"{s[0].upper()}Sole").id for s in _SIDES}
        self._sole_site_ids = np.array([self._sole_site[s] for s in _SIDES])
        self._foot_geoms = {s: frozenset(m.geom(g).id for g in foot_geom_names(s)) for s in _SIDES}
        self._geom_side_code = np.full(m.ngeom, -1)
        for code, s in enumerate(_SIDES):
            self._geom_side_code[list(self._foot_geoms[s])] = code
        self._is_foot_geom = self._geom_side_code >= 0
        self._is_robot_geom = m.body_rootid[m.geom_bodyid] == self._torso
        if m.opt.cone != mujoco.mjtCone.mjCONE_ELLIPTIC:
            raise SimulationError("the contact reading assumes elliptic friction cones (see mjcf.IMPRATIO)")
        self._fsr_quad: dict[str, tuple[float, ...]] = {s: tuple(float(c) for c in self.robot.fsr_in_ankle_m[s][:, :2].ravel()) for s in _SIDES}
        self._fsr_quads = np.array([self._fsr_quad[s] for s in _SIDES])
        sens = {n: int(m.sensor_adr[m.sensor(n).id]) for n in ("accelerometer", "gyrometer")}
        self._acc_adr, self._gyro_adr = sens["accelerometer"], sens["gyrometer"]
        if self.ball_xy is not None:
            ball = m.body("ball").id
            self._ball_body: int | None = ball
            self._ball_geom: int | None = m.geom("ball").id
            self._ball_v = int(m.jnt_dofadr[m.body_jntadr[ball]])
        else:
            self._ball_body = self._ball_geom = None
            self._ball_v = -1

    # -- episode ------------------------------------------------------------------------------
    def reset(self, q_stand: np.ndarray | None = None) -> None:
        """Set the joints to ``q_stand`` (26,) [rad] and put both soles flat on the floor, at rest.

        The torso is oriented so that the left sole is level and the soles' mean heading is
        +x, then placed so that the point midway between the sole frames is at the
        origin and the lower sole touches the floor (z = 0). Nothing is settled here.
        """
        q = bent_knee_stand() if q_stand is None else np.asarray(q_stand, dtype=float)
        if q.shape != (len(JOINT_NAMES),):
            raise ParameterError(f"q_stand must have shape ({len(JOINT_NAMES)},), got {q.shape}")
        q = q.copy()
        for follower, leader in COUPLED_JOINTS.items():
            q[JOINT_NAMES.index(follower)] = q[JOINT_NAMES.index(leader)]
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._qadr] = q
        d.qpos[self._root_q:self._root_q + 3] = 0.0
        d.qpos[self._root_q + 3:self._root_q + 7] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(m, d)
        # Sole orientations relative to the torso (the torso is at the identity now).
        rot_l = d.site_xmat[self._sole_site["left"]].reshape(3, 3).copy()
        torso_rot = rot_l.T  # left sole level
        rot_r = torso_rot @ d.site_xmat[self._sole_site["right"]].reshape(3, 3)
        yaw = 0.5 * np.arctan2(rot_r[1, 0], rot_r[0, 0])  # mean heading of the two soles
        cz, sz = np.cos(-yaw), np.sin(-yaw)
        torso_rot = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]]) @ torso_rot
        soles = np.array([torso_rot @ d.site_xpos[self._sole_site[s]] for s in _SIDES])
        pos = -np.array([soles[:, 0].mean(), soles[:, 1].mean(), soles[:, 2].min()])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, torso_rot.ravel())
        d.qpos[self._root_q:self._root_q + 3] = pos
        d.qpos[self._root_q + 3:self._root_q + 7] = quat
        if self._ball_body is not None and self.ball_xy is not None:
            ball_q = int(m.jnt_qposadr[m.body_jntadr[self._ball_body]])
            d.qpos[ball_q:ball_q + 7] = (self.ball_xy[0], self.ball_xy[1], m.geom_size[self._ball_geom, 0],
                                         1.0, 0.0, 0.0, 0.0)
        self._target[:] = q[self._act_joint]
        self._setpoint[:] = self._target
        d.ctrl[:] = self._setpoint
        m.actuator_forcerange[:] = self._act_force_range
        self._stiffness: np.ndarray | None = None
        self._ball_foot_latched = False
        self.watch_ball_contact = True
        mujoco.mj_forward(m, d)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def apply(self, command: JointCommand) -> None:
        """Store the targets of ``command`` (RHipYawPitch ignored: it follows L via the equality).

        ``stiffness`` (0..1 per joint) scales each servo's torque limit, as the NAO's
        stiffness scales the motor's maximum current.
        """
        q = np.asarray(command.positions_rad, dtype=float)
        ctrl_range = self.model.actuator_ctrlrange
        if q.ndim == 1 and q.shape[0] == len(JOINT_NAMES):
            _clip_into(q, self._act_joint, ctrl_range[:, 0], ctrl_range[:, 1], self._target)
        else:  # let NumPy raise (or broadcast) as it always did
            self._target[:] = np.clip(q[self._act_joint], ctrl_range[:, 0], ctrl_range[:, 1])
        stiffness = command.stiffness
        if self._stiffness is None or not _same_values(stiffness, self._stiffness):
            self._stiffness = np.array(stiffness, dtype=float)
            scale = np.clip(self._stiffness[self._act_joint], 0.0, 1.0)
            self.model.actuator_forcerange[:] = self._act_force_range * scale[:, None]

    def step(self) -> None:
        """Advance one control period; each servo setpoint moves towards its target at ≤ max speed.

        A foot–ball contact at any physics substep is latched for :meth:`truth` (a
        bouncy ball may touch the foot for less than one control period) while
        ``watch_ball_contact`` is set; a caller that only needs the first touch clears
        it afterwards, which saves the per-substep contact scan.
        """
        m, d = self.model, self.data
        setpoints = self._substep_setpoints
        _slew(self._setpoint, self._target, self._max_step, setpoints)
        watch = self.watch_ball_contact and self._ball_geom is not None
        latch = False
        ctrl, step = d.ctrl, mujoco.mj_step
        for k in range(self.substeps):
            ctrl[:] = setpoints[k]
            step(m, d)
            if watch and not latch:
                latch = self._ball_foot_now()
        self._ball_foot_latched = latch

    def _ball_foot_now(self) -> bool:
        """A foot geom touches the ball in the current MuJoCo state."""
        d = self.data
        if self._ball_geom is None or self._ball_body is None or not d.ncon:
            return False
        # too far from both feet to touch either: a cheap test before the contact list
        return bool(_ball_touches_foot(d.xpos, d.site_xpos, self._ball_body, self._sole_site_ids,
                                       _BALL_NEAR_FOOT_M ** 2, d.contact.geom, self._ball_geom, self._is_foot_geom))

    # -- sensors ------------------------------------------------------------------------------
    def _centre_of_pressure_and_load(self) -> tuple[np.ndarray | None, float]:
        """The floor contacts' centre of pressure (3,) in G (None without load) and their total normal force [N]."""
        d = self.data
        con = d.contact
        sums = self._pressure
        _floor_pressure(con.geom, con.efc_address, con.frame, con.pos, d.efc_force, self._floor, self._is_robot_geom,
                        sums)
        fz_sum = float(sums[0])
        cop = np.array([sums[1] / fz_sum, sums[2] / fz_sum, 0.0]) if fz_sum > 1e-9 else None
        return cop, fz_sum

    def centre_of_pressure(self) -> np.ndarray | None:
        """Ground truth: the centre of pressure (3,) [m] of all robot–floor contacts, None without load.

        ``truth().cop_m`` without the rest of the ground truth. Unlike the FSR ZMP it is
        not limited by the sensors' range: 25 N per FSR is less than the NAO's weight on
        two of them, which it is when the ZMP sits near an edge of the support foot.
        """
        return self._centre_of_pressure_and_load()[0]

    def foot_contacts(self) -> dict[str, FootContact]:
        """Each foot's floor contact reduced to normal force and CoP in its ankle frame."""
        loads = self._foot_loads()
        out: dict[str, FootContact] = {}
        for code, s in enumerate(_SIDES):
            f = float(loads[0, code])
            cop = np.array([loads[1, code] / f, loads[2, code] / f]) if f > 1e-9 else np.zeros(2)
            out[s] = FootContact(max(f, 0.0), cop)
        return out

    def foot_normal_force_n(self, side: Side) -> float:
        """``foot_contacts()[side].normal_force_n`` alone [N]."""
        return max(float(self._foot_loads()[0, _SIDES.index(side)]), 0.0)

    def _foot_loads(self) -> np.ndarray:
        """Per foot (columns left, right): Σ f_n, Σ f_n x, Σ f_n y of its floor contacts (3, 2), ankle frame.

        One compiled pass over the contact list (:func:`_foot_loads`); the array is reused.
        """
        d = self.data
        con = d.contact
        loads = self._loads
        _foot_loads((con.geom, con.efc_address, con.frame, con.pos), d.efc_force, self._floor, self._is_robot_geom,
                    (self._geom_side_code, self._foot_body_ids), (d.xmat, d.xpos), loads)
        return loads

    def fsr_forces(self) -> dict[str, np.ndarray]:
        """Ideal FSR readings per foot, shape (4,) [N] in FL, FR, RL, RR order, before clipping."""
        out = {}
        for s, c in self.foot_contacts().items():
            if c.normal_force_n <= 0.0:
                out[s] = np.zeros(4)
            else:
                cop = c.cop_in_ankle_m
                out[s] = c.normal_force_n * _bilinear_weights(self._fsr_quad[s], float(cop[0]), float(cop[1]))
        return out

    def read_sensors(self) -> SensorReadings:
        """What the NAO would report now: encoders, FSRs (0..fsr_max_n), gyro, accelerometer, torso tilt."""
        d = self.data
        fsr = np.empty((2, 4))
        _fsr_readings(self._foot_loads(), self._fsr_quads, self.robot.fsr_max_n, True, fsr)
        rot = d.xmat[self._torso]  # row-major 3x3: the third row is [6:9]
        r20, r21, r22 = float(rot[6]), float(rot[7]), float(rot[8])
        roll = math.atan2(r21, r22)
        pitch = math.atan2(-r20, math.hypot(r21, r22))
        return SensorReadings(
            time_s=float(d.time),
            joint_positions_rad=d.qpos[self._qadr],  # fancy indexing copies
            fsr_left_n=fsr[0],
            fsr_right_n=fsr[1],
            gyro_radps=d.sensordata[self._gyro_adr:self._gyro_adr + 3].copy(),
            accel_mps2=d.sensordata[self._acc_adr:self._acc_adr + 3].copy(),
            torso_roll_pitch_rad=np.array([roll, pitch]),
        )

    # -- ground truth -------------------------------------------------------------------------
    def truth(self) -> GroundTruth:
        """Ground truth for metrics and tests (never given to the controller)."""
        d = self.data
        cop, fz_sum = self._centre_of_pressure_and_load()
        ball_foot = self._ball_foot_latched or self._ball_foot_now()
        torque = np.zeros(len(JOINT_NAMES))
        torque[self._act_joint] = d.actuator_force
        ball_pos = ball_vel = None
        if self._ball_body is not None:
            ball_pos = d.xpos[self._ball_body].copy()
            ball_vel = d.qvel[self._ball_v:self._ball_v + 3].copy()
        return GroundTruth(
            time_s=float(d.time),
            torso_pos_m=d.xpos[self._torso].copy(),
            torso_rot=d.xmat[self._torso].reshape(3, 3).copy(),
            com_m=d.subtree_com[self._torso].copy(),
            sole_pos_m={s: d.site_xpos[self._sole_site[s]].copy() for s in _SIDES},
            sole_rot={s: d.site_xmat[self._sole_site[s]].reshape(3, 3).copy() for s in _SIDES},
            cop_m=cop,
            contact_force_z_n=fz_sum,
            ball_pos_m=ball_pos,
            ball_vel_mps=ball_vel,
            joint_positions_rad=d.qpos[self._qadr].copy(),
            joint_velocities_radps=d.qvel[self._dadr].copy(),
            joint_torques_nm=torque,
            ball_foot_contact=ball_foot,
        )

    def sole_position(self, side: Side) -> np.ndarray:
        """The ground truth's ``sole_pos_m[side]`` alone (3,) [m], without building a :class:`GroundTruth`."""
        return self.data.site_xpos[self._sole_site[side]].copy()

    def com_position(self) -> np.ndarray:
        """The ground truth's ``com_m`` alone (3,) [m]."""
        return self.data.subtree_com[self._torso].copy()

    def robot_speed_max(self) -> float:
        """The largest speed of the robot's free joint and its joints now: max |q̇| [m/s, rad/s]."""
        return max(self.robot_speeds_max())

    def robot_speeds_max(self) -> tuple[float, float]:
        """The largest speed of the robot's free joint [m/s, rad/s] and of its joints [rad/s] now."""
        v = self.data.qvel
        return float(np.abs(v[self._root_v:self._root_v + 6]).max()), float(np.abs(v[self._dadr]).max())

    def support_margin_m(self) -> float:
        """How far the CoM's ground projection lies inside the convex hull of the robot's floor contacts [m].

        Negative outside the hull; −inf with fewer than three contact points not on one line
        (no support area). A robot at rest with a positive margin is in static equilibrium.
        """
        from scipy.spatial import ConvexHull, QhullError

        d = self.data
        con = d.contact
        points = [con.pos[i, :2] for i in range(d.ncon)
                  if self._floor in (con.geom1[i], con.geom2[i])
                  and (self._is_robot_geom[con.geom1[i]] or self._is_robot_geom[con.geom2[i]])]
        if len(points) < 3:
            return float("-inf")
        try:
            hull = ConvexHull(np.array(points))
        except QhullError:  # all points on a line
            return float("-inf")
        com = d.subtree_com[self._torso, :2]
        # hull.equations: outward unit normal n and offset c with n·p + c <= 0 inside
        return float(-(hull.equations[:, :2] @ com + hull.equations[:, 2]).max())

    def ball_foot_contact(self) -> bool:
        """The ground truth's ``ball_foot_contact`` alone."""
        return self._ball_foot_latched or self._ball_foot_now()

    def actuator_torques(self) -> np.ndarray:
        """Each servo's torque now (actuator order, :attr:`actuator_names`) [N·m]; a view, do not keep it."""
        return self.data.actuator_force

    def actuator_speeds(self) -> np.ndarray:
        """Each servo's joint speed now (actuator order) [rad/s]."""
        return self.data.qvel[self._act_dadr]

    def joint_power_w(self) -> float:
        """Σ |τ · q̇| over the servos now [W] (for the energy metric; cheaper than :meth:`truth`)."""
        d = self.data
        if 8 <= self.model.nu <= 128:
            return float(_joint_power(d.actuator_force, d.qvel, self._act_dadr))
        return float(np.abs(d.actuator_force * d.qvel[self._act_dadr]).sum())

    def ball_speed_mps(self) -> float:
        """Horizontal speed of the ball [m/s] (0 without a ball)."""
        if self._ball_body is None:
            return 0.0
        return float(np.hypot(self.data.qvel[self._ball_v], self.data.qvel[self._ball_v + 1]))

    def ball_position(self) -> np.ndarray:
        """Position of the ball's centre (3,) [m] (the ground truth's ``ball_pos_m``); NaN without a ball."""
        if self._ball_body is None:
            return np.full(3, np.nan)
        return self.data.xpos[self._ball_body].copy()

    def ball_velocity(self) -> np.ndarray:
        """Linear velocity of the ball (3,) [m/s] (the ground truth's ``ball_vel_mps``); zeros without a ball."""
        if self._ball_body is None:
            return np.zeros(3)
        return self.data.qvel[self._ball_v:self._ball_v + 3].copy()

    def torso_tilt_rad(self) -> float:
        """Angle between the torso's z axis and the vertical [rad]."""
        z = float(self.data.xmat[self._torso, 8])
        return float(np.arccos(min(max(z, -1.0), 1.0)))  # np.clip's result, NaN included, without its overhead

    def fell(self, max_tilt_rad: float = np.pi / 4, min_height_m: float = 0.20) -> bool:
        """DESIGN §5: torso tilt > 45° or torso height < 0.20 m."""
        return self.torso_tilt_rad() > max_tilt_rad or float(self.data.xpos[self._torso, 2]) < min_height_m


def run_stand(seconds: float, robot: RobotModel | None = None, seed: int = 0,
              servo: str | ServoProfile = DEFAULT_SERVO) -> StandResult:
    """Reset to :func:`bent_knee_stand`, hold it with constant commands for ``seconds`` [s] on ``servo``."""
    if seconds < 0:
        raise ParameterError(f"seconds must be ≥ 0, got {seconds}", field="seconds")
    sim = Simulation(robot, ball_xy=None, seed=seed, servo=servo)
    q = bent_knee_stand()
    sim.reset(q)
    command = JointCommand(positions_rad=q, stiffness=np.ones(len(JOINT_NAMES)), phase="stand")
    sim.apply(command)
    fell = False
    steps = int(round(seconds / sim.control_dt_s))
    start = time.perf_counter()
    for _ in range(steps):
        sim.step()
        fell = fell or sim.fell()
    wall = time.perf_counter() - start
    truth = sim.truth()
    return StandResult(fell=fell, torso_height_m=float(truth.torso_pos_m[2]), com_xy_m=truth.com_m[:2].copy(),
                       sim_seconds_per_wall_second=sim.time_s / wall if wall > 0 else float("inf"))
