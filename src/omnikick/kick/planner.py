"""Omni-directional kick planning (DESIGN §3.6): foot, striking surface, yaw, path, limits.

Frames: the ground frame G has its origin on the floor midway between the soles
of the stand pose, x forward, y left. A sole pose is the sole frame (ankle
orientation, origin on the sole plane below the ankle). The kick foot's path is
planned for the sole origin; the *strike point* is the middle of the striking
surface, fixed in the foot frame.

Kick limits: the set of sole positions (x, y) in G, at the kick height and foot
yaw, that the kick leg reaches (analytic IK within joint limits, the torso placed
with the CoM over the support foot) without the kick sole overlapping the
support sole grown by ``limits.margin_m``. They are computed from the kinematics
on a grid and cached per (side, yaw, height).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from omnikick._jit import jit
from omnikick.errors import OutOfReachError, ParameterError
from omnikick.kick.envelope import (
    EnvelopeReport,
    LegRatings,
    StrikePath,
    TorsoPose,
    envelope,
    joint_motion,
    least_stretch,
    report,
    strike_joints,
)
from omnikick.kick.parameters import KickParameters
from omnikick.kick.timing import (
    ANKLE_PITCH,
    PathDynamics,
    StrikeTiming,
    foot_pitch,
    path_accelerations,
    path_dynamics,
    time_optimal,
)
from omnikick.kinematics.forward import Kinematics, leg_angles
from omnikick.kinematics.leg_ik import LegIK
from omnikick.kinematics.transforms import rot_z
from omnikick.robot.nao import LEG_JOINTS, RobotModel, Side, Sole, mirror_side
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile, servo_profile
from omnikick.trajectory.via_spline import ViaPointTrajectory

BALL_RADIUS_M = 0.05  # SPL ball, 100 mm diameter
Surface = Literal["front", "inner", "outer", "heel"]
FootChoice = Literal["left", "right", "auto"]
_GRID_STEP_M = 0.005
_SURFACES: tuple[Surface, ...] = ("front", "inner", "outer", "heel")
ENVELOPE_STEP_S = 0.005  # the strike's sample period for its envelope check (cubic timing) [s]
TIMING_SAMPLES = 200  # path intervals of the time-optimal strike (envelope timing) [-]
MARGIN_TOLERANCE = 0.005  # a time-optimal strike's margin may fall short of the target by this much (its grid) [-]
FACE_HEIGHT_M = 0.02  # height above the sole of the middle of the foot's striking faces
CLIP_STEPS = 40  # KickLimits.clip_segment samples a segment in this many steps


@dataclass(frozen=True)
class KickRequest:
    """What a user asks: a kick towards ``direction_deg`` (0 ahead, +90 left) with a foot.

    ``ball_xy_m`` is the ball in the ground frame, or None for the planner's natural
    spot for that direction in front of the chosen foot.
    """

    direction_deg: float
    ball_xy_m: tuple[float, float] | None = None
    foot: FootChoice = "auto"

    def __post_init__(self) -> None:
        if not isinstance(self.direction_deg, int | float) or not math.isfinite(self.direction_deg):
            raise ParameterError(f"kick direction must be a finite number of degrees, got {self.direction_deg!r}",
                                 field="direction_deg")
        if self.foot not in ("left", "right", "auto"):
            raise ParameterError(f"foot must be left, right or auto, got {self.foot!r}", field="foot")
        if self.ball_xy_m is not None and not all(math.isfinite(v) for v in self.ball_xy_m):
            raise ParameterError(f"ball position must be finite, got {self.ball_xy_m!r}", field="ball_xy_m")

    @property
    def direction_rad(self) -> float:
        return math.radians(math.remainder(self.direction_deg, 360.0))


@dataclass(frozen=True)
class StandGeometry:
    """The stand pose seen from the ground frame: both soles (3,) and the torso position (3,)."""

    sole_xyz: dict[str, np.ndarray]
    torso_xyz: np.ndarray
    com_in_torso: np.ndarray

    @classmethod
    def from_joints(cls, kin: Kinematics, q: np.ndarray) -> StandGeometry:
        """Place the ground frame midway between the soles of joint vector ``q`` (26,)."""
        soles = {side: kin.sole_in_torso(side, leg_angles(q, side))[1] for side in ("left", "right")}
        mid = (soles["left"] + soles["right"]) / 2.0
        torso = -mid
        return cls({s: p - mid for s, p in soles.items()}, torso, kin.com_in_torso(q))


@jit
def _longest_run(flags: np.ndarray) -> tuple[int, int]:
    """First and last index of the first longest run of True in ``flags`` (n,); (0, −1) if there is none."""
    run_start, run_len, first, last = 0, 0, 0, -1
    for i in range(flags.shape[0]):
        if flags[i]:
            if run_len == 0:
                run_start = i
            run_len += 1
            if run_len > last - first + 1:
                first, last = run_start, i
        else:
            run_len = 0
    return first, last


@dataclass(frozen=True)
class KickLimits:
    """Reachable kick-sole positions in G on a grid: ``xs`` (nx,), ``ys`` (ny,), ``ok`` (nx, ny) bool."""

    side: Side
    xs: np.ndarray
    ys: np.ndarray
    ok: np.ndarray

    def contains(self, xy: np.ndarray) -> bool:
        i = int(round((xy[0] - self.xs[0]) / _GRID_STEP_M))
        j = int(round((xy[1] - self.ys[0]) / _GRID_STEP_M))
        return 0 <= i < len(self.xs) and 0 <= j < len(self.ys) and bool(self.ok[i, j])

    def contains_many(self, xy: np.ndarray) -> np.ndarray:
        """:meth:`contains` for many points (n, 2) at once, (n,) bool."""
        i = np.rint((xy[:, 0] - self.xs[0]) / _GRID_STEP_M).astype(int)
        j = np.rint((xy[:, 1] - self.ys[0]) / _GRID_STEP_M).astype(int)
        inside = (i >= 0) & (i < len(self.xs)) & (j >= 0) & (j < len(self.ys))
        out = np.zeros(len(xy), dtype=bool)
        out[inside] = self.ok[i[inside], j[inside]]
        return out

    def distance_outside(self, xy: np.ndarray) -> float:
        """Distance from ``xy`` to the nearest reachable grid point [m] (0 if inside)."""
        if self.contains(xy):
            return 0.0
        gx, gy = np.meshgrid(self.xs, self.ys, indexing="ij")
        d = np.hypot(gx[self.ok] - xy[0], gy[self.ok] - xy[1])
        return float(d.min()) if d.size else math.inf

    def clip_segment(self, inside: np.ndarray, target: np.ndarray) -> np.ndarray:
        """The point of the segment inside → target farthest towards target that is still reachable.

        The segment is sampled in :data:`CLIP_STEPS` steps, so the point may fall short of the
        boundary by up to one step (a margin the planner relies on: a foot sent to the very edge of
        the reach dips when its leg straightens, measured).
        """
        for f in np.linspace(1.0, 0.0, CLIP_STEPS + 1):
            p = inside + f * (target - inside)
            if self.contains(p):
                return p
        return inside

    def outline(self) -> np.ndarray:
        """Boundary grid points of the reachable region (n, 2), for plots."""
        ok = self.ok
        edge = ok & ~(np.roll(ok, 1, 0) & np.roll(ok, -1, 0) & np.roll(ok, 1, 1) & np.roll(ok, -1, 1))
        i, j = np.nonzero(edge)
        return np.column_stack([self.xs[i], self.ys[j]])


@dataclass(frozen=True)
class KickPlan:
    """Everything the engine needs to execute one kick, in the ground frame."""

    request: KickRequest
    kick_side: Side
    support_side: Side
    surface: Surface
    foot_yaw_rad: float
    ball_xy_m: np.ndarray
    direction_rad: float
    strike_offset_m: np.ndarray  # strike point in the (yawed) sole frame (3,)
    support_sole_m: np.ndarray  # (3,)
    kick_start_m: np.ndarray  # kick sole at rest (3,)
    lifted_m: np.ndarray  # kick sole lifted above its rest position (3,)
    retraction_m: np.ndarray  # spline start p0 (3,)
    contact_m: np.ndarray  # sole position when the strike point reaches the ball (3,)
    end_m: np.ndarray  # spline end p_f (3,)
    zmp_support_m: np.ndarray  # ZMP reference during single support (2,)
    limits: KickLimits
    clipped: tuple[str, ...]
    free_path_m: float = 0.0  # reachable path length along the direction (natural ball placement)
    duration_s: float = 0.0  # T of this kick's two cubics [s]
    aim_error_rad: float = 0.0  # how far the yaw limit leaves the striking surface off the direction [rad]
    envelope: EnvelopeReport | None = None  # the strike in the kick leg's torque-speed envelope
    timing: StrikeTiming | None = None  # when the strike is where on its path; the foot's pitch (None: cubic, flat)

    @property
    def foot_rotation(self) -> np.ndarray:
        return rot_z(self.foot_yaw_rad)


class StrikeDynamics(NamedTuple):
    """The strike's path for its time law (:meth:`KickPlanner.strike_dynamics`).

    Joints and dynamics on the arc-length grid, the drives' ratings, the cubics' parameter s (n,)
    at the grid's points and the foot's pitch there (n,) [rad].
    """

    dynamics: PathDynamics
    ratings: LegRatings
    s: np.ndarray
    pitch_rad: np.ndarray


def torso_yaw(foot_yaw_rad: float) -> float:
    """Torso yaw in G that lets both legs share one HipYawPitch angle [rad].

    HipYawPitch yaws each foot outward by about the same angle relative to the
    torso, so a kick foot at yaw φ and a support foot at yaw 0 need the torso at φ/2.
    """
    return 0.5 * foot_yaw_rad


def plan_score(plan: KickPlan) -> float:
    """Score of a candidate plan; lower is better.

    Aiming error left by the yaw limit beyond 5° (weighted 30/rad), foot yaw (0.05/rad), the foot's travel
    to the contact point (1/m), minus the free path (5/m), plus the sideways
    component of the kick towards the support leg (× 1; a swing across, in front of or behind
    the support foot is cramped; the foot on the side of the kick does better). A heel is the
    other way round: it swings back and inwards, behind the support foot, fastest (measured),
    so for it the sideways component away from the support leg counts.
    """
    aim = plan.aim_error_rad
    travel = float(np.linalg.norm(plan.contact_m[:2] - plan.kick_start_m[:2]))
    outward = 1.0 if plan.kick_side == "left" else -1.0
    if plan.surface == "heel":
        outward = -outward
    across = max(0.0, -outward * math.sin(plan.direction_rad))
    return (30.0 * max(0.0, aim - math.radians(5.0)) + 0.05 * abs(plan.foot_yaw_rad) + travel
            - 5.0 * plan.free_path_m + 1.0 * across)


def _surface_normal(surface: Surface, side: Side) -> float:
    """Heading [rad] of the outward normal of a striking surface for an unyawed foot."""
    inner = -math.pi / 2 if side == "left" else math.pi / 2
    return {"front": 0.0, "heel": math.pi, "inner": inner, "outer": -inner}[surface]


class KickPlanner:
    """Plans kicks for one robot, stand pose and parameter set."""

    def __init__(self, robot: RobotModel, kin: Kinematics, ik: LegIK, stand_q: np.ndarray,
                 params: KickParameters, servo: str | ServoProfile = DEFAULT_SERVO) -> None:
        self.robot = robot
        self.servo = servo if isinstance(servo, ServoProfile) else servo_profile(servo)
        self._ratings = {side: LegRatings.of(robot, self.servo, side) for side in ("left", "right")}
        self.kin = kin
        self.ik = ik
        self.params = params
        self.stand_q = np.array(stand_q, dtype=float)
        self.stand = StandGeometry.from_joints(kin, stand_q)
        self.sole = robot.sole
        self._sole_boxes: dict[float, list[tuple[np.ndarray, np.ndarray]]] = {}  # see ball_clearance

    # -- geometry ---------------------------------------------------------------
    def strike_offset(self, surface: Surface, side: Side) -> np.ndarray:
        """Middle of a striking surface in the sole frame (3,) [m]."""
        s = self.sole
        y_mid = (s.outer_m - s.inner_m) / 2.0 * (1.0 if side == "left" else -1.0)
        inner_y = -s.inner_m if side == "left" else s.inner_m
        outer_y = s.outer_m if side == "left" else -s.outer_m
        x_mid = (s.front_m - s.back_m) / 2.0
        h = FACE_HEIGHT_M
        return {
            "front": np.array([s.front_m, y_mid, h]),
            "heel": np.array([-s.back_m, y_mid, h]),
            "inner": np.array([x_mid + 0.02, inner_y, h]),
            "outer": np.array([x_mid + 0.02, outer_y, h]),
        }[surface]

    def support_zmp(self, support: Side) -> np.ndarray:
        """ZMP reference on the support sole during single support (2,) [m]."""
        b = self.params.balance
        inward = 1.0 if support == "left" else -1.0  # towards the kick foot is −y for a left support
        p = self.stand.sole_xyz[support]
        return np.array([p[0] + b.zmp_offset_x_m, p[1] - inward * b.zmp_offset_y_m])

    def single_support_torso(self, support: Side) -> np.ndarray:
        """Where the kick limits and the envelope check put the torso origin (3,) in G: its CoM over the ZMP."""
        zmp = self.support_zmp(support)
        return np.array([zmp[0] - self.stand.com_in_torso[0], zmp[1] - self.stand.com_in_torso[1],
                         self.stand.torso_xyz[2]])

    def limits(self, side: Side, yaw_rad: float, height_m: float | None = None) -> KickLimits:
        """The kick limits for a kick foot, yaw, sole height (default ``foot.strike_height_m``) and this parameter set.

        They are a pure function of the robot, the stand pose and a few parameters, so
        they are memoised across planners on exactly those (an optimizer builds many).
        """
        p = self.params
        yaw = round(yaw_rad, 3)
        height = round(p.foot.strike_height_m if height_m is None else height_m, 4)
        key = (self.robot.name, self.robot.joints, self.robot.sole, self.stand_q.tobytes(), side, yaw, height, p.limits,
               p.balance.zmp_offset_x_m, p.balance.zmp_offset_y_m)
        limits = _LIMITS_MEMO.get(key)
        if limits is None:
            limits = self.compute_limits(side, yaw, height)
            if len(_LIMITS_MEMO) >= 256:
                _LIMITS_MEMO.clear()
            _LIMITS_MEMO[key] = limits
        return limits

    def compute_limits(self, side: Side, yaw_rad: float, height_m: float) -> KickLimits:
        """Grid test of reachability and clearance for kick-sole positions (see module docstring)."""
        support = mirror_side(side)
        torso = self.single_support_torso(support)
        sup = self.stand.sole_xyz[support]
        xs = np.arange(-0.20, 0.30 + 1e-9, _GRID_STEP_M)
        ys = np.arange(-0.25, 0.25 + 1e-9, _GRID_STEP_M)
        ok = np.zeros((len(xs), len(ys)), dtype=bool)
        r = rot_z(yaw_rad)
        r_torso = rot_z(torso_yaw(yaw_rad))
        support_rect = _rect(self.sole, support, sup, 0.0, self.params.limits.margin_m)
        reach = self.params.limits.reach_margin_m
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        origins = np.stack([gx, gy], axis=-1)  # (nx, ny, 2)
        # 1. the ankle within the leg's reach of the hip (cheap, vectorised)
        hip = torso + r_torso @ self.kin.hip_in_torso(side)
        ankle_z = height_m + self.kin.foot_height_m
        dist = np.sqrt((gx - hip[0]) ** 2 + (gy - hip[1]) ** 2 + (ankle_z - hip[2]) ** 2)
        candidate = dist <= self.ik.max_reach_m - reach
        # 2. the kick sole clear of the support sole (separating axes, vectorised)
        kick_local = _rect(self.sole, side, np.zeros(3), yaw_rad, 0.0)  # corners about the sole origin (4, 2)
        clear = np.zeros_like(candidate)
        for axis in (np.array([1.0, 0.0]), np.array([0.0, 1.0]), r[:2, 0], r[:2, 1]):
            sup_proj = support_rect @ axis
            local_proj = kick_local @ axis
            lo = origins @ axis + local_proj.min()
            hi = origins @ axis + local_proj.max()
            clear |= (hi < sup_proj.min()) | (lo > sup_proj.max())
        candidate &= clear
        # 3. the leg IK within joint limits (an airborne foot may roll: only AnkleRoll may clip)
        r_kick = r_torso.T @ r
        for i, j in np.argwhere(candidate):
            sole = np.array([xs[i], ys[j], height_m])
            res = self.ik.solve_sole(side, r_kick, r_torso.T @ (sole - torso))
            if res.clamped_m == 0.0 and all(name.endswith("AnkleRoll") for name in res.limited_joints):
                ok[i, j] = True
        return KickLimits(side, xs, ys, ok)

    # -- planning -----------------------------------------------------------------
    def plan(self, request: KickRequest) -> KickPlan:
        """Plan a kick; raises :class:`OutOfReachError` if the ball cannot be reached.

        Every foot (or the requested one) and striking surface whose outward normal
        is within its largest yaw plus ``foot.aim_window_deg`` of the direction is planned, and the plan with the
        best :func:`plan_score` wins: small aiming error, small yaw, long free path
        (a longer path lets the torque-limited leg reach a higher speed).
        """
        sides: tuple[Side, ...] = ("left", "right") if request.foot == "auto" else (request.foot,)  # type: ignore[assignment]
        window = math.radians(self.params.foot.aim_window_deg)
        best: KickPlan | None = None
        best_score = math.inf
        nearest: OutOfReachError | None = None
        for side in sides:
            for surface in _SURFACES:
                aim = abs(math.remainder(request.direction_rad - _surface_normal(surface, side), 2 * math.pi))
                if aim > self._max_yaw(surface) + window:
                    continue
                try:
                    plan = self._plan_side(request, side, surface)
                except OutOfReachError as err:
                    if nearest is None or err.distance_m < nearest.distance_m:
                        nearest = err
                    continue
                score = plan_score(plan)
                if score < best_score:
                    best, best_score = plan, score
        if best is None:
            if nearest is None:
                raise OutOfReachError(f"no foot and striking surface can kick towards {request.direction_deg:.0f}°",
                                      distance_m=math.inf)
            raise nearest
        return self.fit_envelope(best)

    def fit_envelope(self, plan: KickPlan) -> KickPlan:
        """``plan`` with its strike's :class:`~omnikick.kick.timing.StrikeTiming` and :class:`EnvelopeReport`.

        The strike's kick-leg joints come from the leg IK along the via-point path with the torso
        where the kick limits put it (:mod:`omnikick.kick.envelope`), the foot pitched by
        ``kick.foot_pitch``. ``kick.timing = "envelope"``: the time-optimal run along the path
        inside the envelope with ``limits.envelope_margin`` (:mod:`omnikick.kick.timing`; the
        cubics' timing, stretched, if there is none; a :class:`ParameterError` if that does not meet the
        margin either), nowhere faster than the cubics over T (set by ``kick.duration_s`` and the side
        and heel factors);
        ``"cubic"``: the cubics over T, stretched in time if below the margin.
        """
        p = self.params
        side = plan.kick_side
        ratings = self._ratings[side]
        if p.kick.timing == "envelope":
            path = self.strike_dynamics(plan)
            grid = path.dynamics.s
            # nowhere faster than the cubics over T: their path speed dσ/dt = (dσ/ds) / T
            ceiling = np.gradient(grid, path.s) / plan.duration_s
            sdot = time_optimal(path.dynamics, ratings, p.limits.envelope_margin, ceiling)
            if sdot is not None:
                fastest = StrikeTiming.of_path_speed(grid, sdot, path.s, path.pitch_rad)
                tau = path.dynamics.torques(sdot, path_accelerations(grid, sdot))
                stretch = fastest.duration_s / plan.duration_s
                rep = report(path.dynamics.speeds(sdot), tau, ratings, stretch, LEG_JOINTS[side], self.servo.name)
                if rep.margin >= p.limits.envelope_margin - MARGIN_TOLERANCE:  # the law's own check of itself
                    return dataclasses.replace(plan, duration_s=fastest.duration_s, envelope=rep, timing=fastest)
        spline, torso = self._strike_frame(plan)
        times = np.linspace(0.0, plan.duration_s, max(int(round(plan.duration_s / ENVELOPE_STEP_S)), 8) + 1)
        q, pitch = self._strike_joints(plan, spline.position(times), torso)
        motion = joint_motion(self.kin, side, q, float(times[1] - times[0]), ratings.armature_kgm2,
                              self.robot.gravity_mps2)
        stretch = least_stretch(motion, ratings, p.limits.envelope_margin, p.limits.envelope_max_stretch)
        rep = envelope(motion, ratings, stretch, LEG_JOINTS[side], self.servo.name)
        if p.kick.timing == "envelope" and rep.margin < p.limits.envelope_margin:
            raise ParameterError(
                f"the strike towards {plan.request.direction_deg:g}° cannot be planned inside the {self.servo.name} "
                f"servos' envelope with a margin of {p.limits.envelope_margin:g} (its path: no time law along it; "
                f"the cubics {stretch:g} × slower reach {rep.margin:.2f}); lower limits.envelope_margin or give "
                f"the strike another path (kick.percent, kick.via_*)", field="limits.envelope_margin")
        duration = plan.duration_s * stretch
        timing = StrikeTiming.of_cubics(duration, times / plan.duration_s, pitch) if p.kick.foot_pitch > 0.0 else None
        return dataclasses.replace(plan, duration_s=duration, envelope=rep, timing=timing)

    def strike_dynamics(self, plan: KickPlan) -> StrikeDynamics:
        """The strike's path by the kick leg's joint-space arc length, the foot pitched, with its dynamics.

        The cubics' own parameter stands still at both ends of the path (the foot starts and stops
        there): the time law is found on the arc length instead, ``TIMING_SAMPLES`` intervals of it.
        """
        side = plan.kick_side
        spline, torso = self._strike_frame(plan)
        fine = np.linspace(0.0, 1.0, 2 * TIMING_SAMPLES + 1)
        q_fine, pitch_fine = self._strike_joints(plan, spline.position(fine * plan.duration_s), torso)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q_fine, axis=0), axis=1))])
        grid = np.linspace(0.0, 1.0, TIMING_SAMPLES + 1)
        s = np.interp(grid * arc[-1], arc, fine) if arc[-1] > 0.0 else grid
        pitch = np.interp(s, fine, pitch_fine)
        q = strike_joints(self.ik, side, StrikePath(spline.position(s * plan.duration_s), plan.foot_yaw_rad),
                          torso)
        q[:, ANKLE_PITCH] += pitch
        ratings = self._ratings[side]
        return StrikeDynamics(path_dynamics(self.kin, side, q, ratings.armature_kgm2, self.robot.gravity_mps2),
                              ratings, s, pitch)

    def _strike_frame(self, plan: KickPlan) -> tuple[ViaPointTrajectory, TorsoPose]:
        """The strike's two cubics over the plan's T, and the torso where the kick limits put it."""
        p = self.params
        spline = ViaPointTrajectory.from_fractions(plan.retraction_m, plan.end_m, plan.duration_s, p.kick.percent,
                                                   p.via_fractions)
        return spline, TorsoPose(self.single_support_torso(plan.support_side), torso_yaw(plan.foot_yaw_rad))

    def _strike_joints(self, plan: KickPlan, positions: np.ndarray,
                       torso: TorsoPose) -> tuple[np.ndarray, np.ndarray]:
        """The kick leg's joints (n, 6) through the sole ``positions`` (n, 3), the foot pitched, and that pitch (n,) [rad]."""
        q = strike_joints(self.ik, plan.kick_side, StrikePath(positions, plan.foot_yaw_rad), torso)
        contact = int(np.argmin(np.linalg.norm(positions - plan.contact_m, axis=1)))
        # a foot turned from the support foot's heading pitches about an axis across the shank's swing: less
        follow = self.params.kick.foot_pitch * max(0.0, math.cos(plan.foot_yaw_rad))
        pitch = foot_pitch(q[:, ANKLE_PITCH], contact, follow)
        q[:, ANKLE_PITCH] += pitch
        return q, pitch

    def _max_yaw(self, surface: Surface) -> float:
        """Largest foot yaw [rad] for a striking surface (``foot.heel_max_yaw_deg`` caps the heel's)."""
        f = self.params.foot
        limit = min(f.max_foot_yaw_deg, f.heel_max_yaw_deg) if surface == "heel" else f.max_foot_yaw_deg
        return math.radians(limit)

    def _surface_yaw(self, direction: float, side: Side, surface: Surface) -> tuple[float, float]:
        """Foot yaw [rad] turning ``surface``'s normal towards ``direction``, and the aim error.

        The yaw is clipped to the yaw limit; the aiming error [rad] is what the clipping
        leaves (the side kicks' deliberate aim towards the front is not an error).
        """
        max_yaw = self._max_yaw(surface)
        yaw = math.remainder(direction - _surface_normal(surface, side), 2 * math.pi)
        if surface in ("inner", "outer"):  # aim towards the front: side kicks drift backwards
            f = self.params.foot
            aim = f.side_aim_deg + f.side_aim_per_deg * (90.0 - abs(math.degrees(direction)))
            yaw -= math.copysign(math.radians(aim), math.sin(direction))
        clipped = max(-max_yaw, min(max_yaw, yaw))
        return clipped, abs(yaw - clipped)

    def _natural_ball(self, start: np.ndarray, strike_offset: np.ndarray, u: np.ndarray,
                      limits: KickLimits, side: Side, fraction: float, surface: Surface,
                      swing: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Ball position (2,) for a request without one, and the length of the foot's free path [m].

        Among lines along the kick direction near the foot's rest position, take the one
        with the longest reachable stretch (the free path) whose ball clears the feet; the
        foot meets the ball ``fraction`` of the way along it (``foot.contact_fraction``, or
        ``foot.heel_contact_fraction`` for the heel), where the planned foot is fast (the
        servos lag the plan), but never closer to either end of it than the ``surface``'s
        ``foot.min_run_up_m`` and :meth:`min_follow` of it. ``swing`` is the foot's path direction (3,)
        when it differs from the kick direction ``u`` (heel kicks).
        """
        # with room to spare for the 5 mm grid and for clip_segment's 1/40 steps of a ≤ 0.2 m segment
        follow = self.min_follow(surface) + 0.006
        run_up = self.params.foot.min_run_up_m
        path = u if swing is None else swing
        normal = np.array([-path[1], path[0]])
        steps = np.arange(-0.25, 0.2501, _GRID_STEP_M)
        best: tuple[float, np.ndarray] | None = None
        offsets = np.arange(-0.08, 0.0801, _GRID_STEP_M)  # the lines' offsets across the path [m]
        lines = start[:2] + offsets[:, None, None] * normal + steps[None, :, None] * path[:2]
        inside = limits.contains_many(lines.reshape(-1, 2)).reshape(len(offsets), len(steps))
        for row, w in enumerate(offsets):
            best_run = _longest_run(inside[row])
            if best_run[1] < best_run[0]:
                continue
            s_min, s_max = steps[best_run[0]], steps[best_run[1]]
            if s_max - s_min < run_up + follow:
                continue
            s = min(max(s_min + fraction * (s_max - s_min), s_min + run_up), s_max - follow)
            ball = start[:2] + w * normal + s * path[:2] + strike_offset[:2] + u[:2] * BALL_RADIUS_M
            overlap = self.ball_clearance(ball, side)
            if overlap > 0.0:  # too close to the feet: slide the ball along the path until it clears them
                ds = min(s_max - s, overlap + 1e-3)
                ball = ball + ds * path[:2]
                s += ds
                if self.ball_clearance(ball, side) > 0.0 or s > s_max - follow:
                    continue
            score = (s_max - s_min) - 0.2 * abs(w)
            if best is None or score > best[0]:
                best = (score, ball)
        if best is None:
            return start[:2] + strike_offset[:2] + u[:2] * BALL_RADIUS_M, 0.0
        return best[1], best[0]

    def min_follow(self, surface: Surface) -> float:
        """The least path the foot needs past the ball with ``surface`` [m] (``foot.min_follow_front_m``, ``_side_m``)."""
        f = self.params.foot
        return f.min_follow_front_m if surface in ("front", "heel") else f.min_follow_side_m

    def _retraction(self, yaw_rad: float) -> float:
        """How far behind its contact position the sole starts the strike [m], for a foot yaw [rad].

        ``foot.retraction_m`` up to a yaw of ``foot.turned_from_deg``, then linearly to
        ``foot.turned_retraction_m`` at ``foot.max_foot_yaw_deg``.
        """
        f = self.params.foot
        span = f.max_foot_yaw_deg - f.turned_from_deg
        if span <= 0.0:
            return f.retraction_m
        share = min(max((abs(math.degrees(yaw_rad)) - f.turned_from_deg) / span, 0.0), 1.0)
        return f.retraction_m + share * (f.turned_retraction_m - f.retraction_m)

    def _kick_duration(self, surface: Surface, path_m: float) -> float:
        """T of a kick [s].

        ``kick.duration_s`` for the front; side kicks take ``kick.side_duration_factor``
        of it and heel kicks ``kick.heel_duration_factor``, scaled by
        √(path / ``kick.side_path_ref_m``): a torque-limited swing covers a path in a time that
        grows with its square root.
        """
        p = self.params.kick
        if surface == "front":
            return p.duration_s
        scale = min(max(math.sqrt(max(path_m, 1e-6) / p.side_path_ref_m), 0.6), 1.2)
        factor = p.heel_duration_factor if surface == "heel" else p.side_duration_factor
        return p.duration_s * factor * scale

    def ball_clearance(self, ball: np.ndarray, side: Side) -> float:
        """How far the ball (2,) overlaps either sole at rest, grown by the margin [m] (0 if clear)."""
        worst = 0.0
        margin = self.params.limits.margin_m
        boxes = self._sole_boxes.get(margin)
        if boxes is None:  # the soles at rest do not move: their boxes are kept per margin
            boxes = []
            for s in ("left", "right"):
                rect = _rect(self.sole, s, self.stand.sole_xyz[s], 0.0, margin)  # type: ignore[arg-type]
                boxes.append((rect.min(axis=0), rect.max(axis=0)))
            self._sole_boxes[margin] = boxes
        for lo, hi in boxes:
            nearest = np.clip(ball, lo, hi)
            worst = max(worst, BALL_RADIUS_M - float(np.linalg.norm(ball - nearest)))
        return max(0.0, worst)

    def _plan_side(self, request: KickRequest, side: Side, surface: Surface) -> KickPlan:
        p = self.params
        d = request.direction_rad
        u = np.array([math.cos(d), math.sin(d), 0.0])
        yaw, aim_error = self._surface_yaw(d, side, surface)
        # the foot's path: along the kick, except that a heel swings inwards (behind the support
        # foot) while its back face stays square to the kick; the face sets the ball's direction
        # (fading out as the foot turns: a turned foot swinging across tips the robot, measured)
        inward = 1.0 if side == "left" else -1.0  # a backward path turns inwards with +angle for the left foot
        fade = max(0.0, 1.0 - abs(yaw) / math.radians(45.0))
        swing_angle = d + inward * math.radians(p.foot.heel_swing_deg) * fade if surface == "heel" else d
        v = np.array([math.cos(swing_angle), math.sin(swing_angle), 0.0])
        r = rot_z(yaw)
        offset = self.strike_offset(surface, side)
        start = self.stand.sole_xyz[side].copy()
        heel = surface == "heel"
        h = p.foot.heel_strike_height_m if heel else p.foot.strike_height_m
        limits = self.limits(side, yaw, h)
        if request.ball_xy_m is None:
            fraction = p.foot.heel_contact_fraction if heel else p.foot.contact_fraction
            ball, free_path = self._natural_ball(start, r @ offset, u, limits, side, fraction, surface, v)
        else:
            ball, free_path = np.array(request.ball_xy_m, dtype=float), 0.0
        overlap = self.ball_clearance(ball, side)
        if overlap > 0.0:
            raise OutOfReachError(
                f"ball at ({ball[0]:.2f}, {ball[1]:.2f}) m is {overlap:.3f} m too close to the feet"
                f" (it must clear the soles by {self.params.limits.margin_m:.3f} m)", distance_m=overlap)
        ball3 = np.array([ball[0], ball[1], 0.0])
        # the strike point touches the ball on the side facing away from the direction
        contact_strike = ball3 - u * BALL_RADIUS_M
        contact = contact_strike - r @ offset
        contact[2] = 0.0
        outside = limits.distance_outside(contact[:2])
        if outside > 0.0:
            raise OutOfReachError(
                f"ball at ({ball[0]:.2f}, {ball[1]:.2f}) m is {outside:.2f} m outside the {side} foot's kick limits"
                f" for a kick towards {request.direction_deg:.0f}°", distance_m=outside)
        clipped: list[str] = []
        retraction = contact - v * self._retraction(yaw)
        end = contact + v * (BALL_RADIUS_M + p.foot.follow_through_m)
        r_clip = limits.clip_segment(contact[:2], retraction[:2])
        if np.linalg.norm(r_clip - retraction[:2]) > 1e-9:
            clipped.append("retraction")
        e_clip = limits.clip_segment(contact[:2], end[:2])
        if np.linalg.norm(e_clip - end[:2]) > 1e-9:
            clipped.append("end")
        run_up = float(np.linalg.norm(r_clip - contact[:2]))
        follow = float(np.linalg.norm(e_clip - contact[:2]))
        min_follow, min_run_up = self.min_follow(surface), p.foot.min_run_up_m
        # clip_segment falls short of the boundary by up to one of its steps: a room short by less
        # than that is its sampling (a natural ball leaves foot.min_run_up_m on the 5 mm grid)
        run_up_tol = p.foot.retraction_m / CLIP_STEPS
        follow_tol = (BALL_RADIUS_M + p.foot.follow_through_m) / CLIP_STEPS
        if run_up < min_run_up - run_up_tol or follow < min_follow - follow_tol:
            short = max(min_run_up - run_up_tol - run_up, min_follow - follow_tol - follow)
            raise OutOfReachError(
                f"ball at ({ball[0]:.2f}, {ball[1]:.2f}) m leaves the {side} foot's {surface} kick towards "
                f"{request.direction_deg:.0f}° {short:.3f} m too little room to swing inside the kick limits",
                distance_m=short)
        retraction = np.array([r_clip[0], r_clip[1], p.foot.lift_height_m])
        end = np.array([e_clip[0], e_clip[1], h])
        contact[2] = h
        lifted = start + np.array([0.0, 0.0, p.foot.lift_height_m])
        return KickPlan(
            request=request, kick_side=side, support_side=mirror_side(side), surface=surface,
            foot_yaw_rad=yaw, ball_xy_m=ball, direction_rad=d, strike_offset_m=offset,
            support_sole_m=self.stand.sole_xyz[mirror_side(side)].copy(), kick_start_m=start,
            lifted_m=lifted, retraction_m=retraction, contact_m=contact, end_m=end,
            zmp_support_m=self.support_zmp(mirror_side(side)), limits=limits, clipped=tuple(clipped),
            free_path_m=free_path, aim_error_rad=aim_error,
            duration_s=self._kick_duration(surface, float(np.linalg.norm(end[:2] - retraction[:2]))))


_LIMITS_MEMO: dict[tuple[object, ...], KickLimits] = {}


def _rect(s: Sole, side: Side, origin: np.ndarray, yaw: float, grow: float) -> np.ndarray:
    """Corners (4, 2) of a sole outline at ``origin`` (3,) with heading ``yaw``, grown by ``grow``."""
    front, back = s.front_m + grow, s.back_m + grow
    left = (s.outer_m if side == "left" else s.inner_m) + grow
    right = (s.inner_m if side == "left" else s.outer_m) + grow
    local = np.array([[front, left], [front, -right], [-back, -right], [-back, left]])
    c, sn = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -sn], [sn, c]])
    return local @ rot.T + origin[:2]
