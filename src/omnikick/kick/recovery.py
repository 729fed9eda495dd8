"""Stepping out of a push: the kick is given up and the kick foot catches the robot.

A push that puts the capture point beyond the support sole cannot be caught on
that foot: the ankle can move the ZMP only to the sole's edge, and the foot then
rolls onto it. The engine watches for exactly that, in single support, with two
signals that the kick's own motion leaves small:

- the **capture-point error** against the plan, ``ξ̂ − ξ_plan`` with ``ξ = c + ċ / ω``:
  the observer's CoM error, plus the error of the measured CoM's velocity (finite
  differences over ``recovery.watch_ticks`` ticks of forward kinematics of the encoders and
  the inertial unit's tilt; the Kalman filter's own velocity lags a push by about
  0.1 s);
- the **tilt of the support sole** in the world, from the inertial unit's tilt and
  the support leg's encoders: it stays within about 1° while the sole is flat, and
  grows once the foot rolls onto an edge.

When both pass their thresholds towards the back (the foot rolling onto its heel),
or towards the kick foot's side (onto its inner edge), with the sole still rolling further
onto that edge (its tilt grew since the tick before by more than ``recovery.roll_rate_radps`` × dt:
the strike's reaction rocks the support foot onto its heel and edge for a tick or two and back,
which needs no step), the kick is given up and the
kick foot steps behind, or out to the side, of its rest spot
(:func:`landing_spot`); the engine then shifts the weight onto both feet. Steps are
taken in the phases of :data:`STEP_PHASES`. Forward
pushes are left to the ankle and the gyro damping (the kick's swing carries the foot
forward anyway), and a backward step is taken only while the kick foot is behind its
rest spot (by ``recovery.behind_m``): from beside or in front of the support foot it could not
get behind in time, and a robot rocking back after a forward push, which the ankle
holds, would only be thrown.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np

from omnikick.kick.phases.base import Phase

if TYPE_CHECKING:
    from omnikick.kick.parameters import RecoveryParams
    from omnikick.kick.planner import KickPlan

#: The phases in which a push may give the kick up. Not ``return``: the kick foot swings
#: back from the end point, turned and fast, and a step from there threw the robot in
#: stress runs at twice the perturbations (2 of 200 kicks, with no push).
STEP_PHASES = frozenset({Phase.LIFT, Phase.RETRACT, Phase.KICK, Phase.PUT_DOWN})

StepDirection = Literal["back", "out"]
CaptureError = tuple[float, float] | np.ndarray  # fore-aft and sideways, G [m]


@dataclass(frozen=True)
class RecoveryStep:
    """A step that catches a push: the kick foot goes from ``start`` to ``land`` (G, (3,)) [m].

    It starts at tick ``tick0``, takes ``land_ticks`` ticks to reach the floor, and the
    kick is over at ``end_tick``. ``direction`` is where the push sent the robot.
    """

    direction: StepDirection
    tick0: int
    start: np.ndarray
    start_yaw: float
    land: np.ndarray
    land_ticks: int
    end_tick: int


class PushWatch:
    """The capture-point error against the plan, with the measured CoM's velocity.

    Args:
        dt: control period [s].
        omega: ``√(g / z_c)`` of the cart-table model [1/s].
        watch_ticks: the measured CoM's velocity is differenced over this many ticks (``recovery.watch_ticks``).

    """

    def __init__(self, dt: float, omega: float, watch_ticks: int) -> None:
        self.dt = dt
        self.omega = omega
        self.watch_ticks = watch_ticks
        self._errors: deque[tuple[float, float]] = deque(maxlen=watch_ticks + 1)  # measured − planned CoM

    def reset(self) -> None:
        self._errors.clear()

    def observe(self, com_measured_xy: np.ndarray | None, planned_com_xy: np.ndarray) -> None:
        """Add one tick's measured CoM (None: no usable measurement) and the plan's CoM, G (2,) [m]."""
        if com_measured_xy is None:
            self._errors.clear()  # a gap: the differences would span it
            return
        ex = float(com_measured_xy[0]) - float(planned_com_xy[0])
        ey = float(com_measured_xy[1]) - float(planned_com_xy[1])
        if not (math.isfinite(ex) and math.isfinite(ey)):
            self._errors.clear()
            return
        self._errors.append((ex, ey))

    def capture_point_error(self, observer_com_xy: np.ndarray, planned_com_xy: np.ndarray) -> CaptureError | None:
        """``ξ̂ − ξ_plan`` (2,) [m]: the observer's CoM error plus the measured velocity error over ω.

        None until ``watch_ticks`` + 1 measurements in a row were observed.
        """
        if len(self._errors) <= self.watch_ticks:
            return None
        (x0, y0), (x1, y1) = self._errors[0], self._errors[-1]
        scale = 1.0 / (self.watch_ticks * self.dt * self.omega)
        return (float(observer_com_xy[0]) - float(planned_com_xy[0]) + (x1 - x0) * scale,
                float(observer_com_xy[1]) - float(planned_com_xy[1]) + (y1 - y0) * scale)


def sole_tilt(sole_in_torso_rot: np.ndarray, roll: float, pitch: float) -> tuple[float, float]:
    """How far the support sole's x and y axes point up in the world, ``(toe_up, left_up)`` [-] (≈ rad).

    ``sole_in_torso_rot`` (3, 3) is the sole's rotation in the torso frame (forward
    kinematics of the leg); ``roll``, ``pitch`` [rad] the torso's tilt from the inertial
    unit. The torso's yaw does not change these vertical components. Positive
    ``toe_up``: the foot rolls back onto its heel; positive ``left_up``: onto its right edge.
    """
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    world_z = np.array([-sp, cp * sr, cp * cr])  # the world's z axis seen in the torso frame
    up = world_z @ np.asarray(sole_in_torso_rot)
    return float(up[0]), float(up[1])


def _back_capture(capture_error: CaptureError, kick_foot_behind: bool, params: RecoveryParams) -> bool:
    return bool(kick_foot_behind and -capture_error[0] > params.capture_back_m)


def _out_capture(capture_error: CaptureError, towards_kick: float, params: RecoveryParams) -> bool:
    return bool(towards_kick * capture_error[1] > params.capture_out_m)


def beyond_capture(capture_error: CaptureError, towards_kick: float, kick_foot_behind: bool,
                   params: RecoveryParams, share: float = 1.0) -> bool:
    """Whether the capture-point half of :func:`push_direction` allows a step (only then is the tilt needed).

    ``share``: the capture point past this share of its thresholds (:class:`PushDetector` watches the tilt from half).
    """
    error = (float(capture_error[0]) / share, float(capture_error[1]) / share)
    return _back_capture(error, kick_foot_behind, params) or _out_capture(error, towards_kick, params)


def push_direction(capture_error: CaptureError | None, tilt: tuple[float, float] | None, towards_kick: float,
                   kick_foot_behind: bool, params: RecoveryParams,
                   previous_tilt: tuple[float, float] | None = None, growth: float = 0.0) -> StepDirection | None:
    """Where a push sends the robot beyond the support foot's reach, or None.

    Args:
        capture_error: :meth:`PushWatch.capture_point_error` (None: not known).
        tilt: :func:`sole_tilt` of the support sole (None: not known).
        towards_kick: +1 if the kick foot is the left one, −1 if the right one.
        kick_foot_behind: the kick foot is behind its rest spot (by ``params.behind_m``).
        params: the thresholds (``recovery`` section).
        previous_tilt: the sole's tilt one tick before; if given, the sole must also still be rolling
            onto that edge: its tilt grew since by more than ``growth``. A sole coming back down, or
            resting on its edge, needs no step: the strike's reaction rocks the support foot onto its
            heel and edge for a tick or two, and back.
        growth: the least growth of the tilt since ``previous_tilt`` [rad] (``recovery.roll_rate_radps`` × dt).

    """
    if params.step != "on" or capture_error is None or tilt is None:
        return None
    toe_up, left_up = tilt
    if _back_capture(capture_error, kick_foot_behind, params) and toe_up > params.tilt_back_rad \
            and (previous_tilt is None or toe_up > previous_tilt[0] + growth):
        return "back"
    # the support foot rolls onto its inner edge: the left edge goes down under a right
    # support foot (kick foot left), the right edge under a left one
    inner = -towards_kick * left_up
    if _out_capture(capture_error, towards_kick, params) and inner > params.tilt_out_rad \
            and (previous_tilt is None or inner > -towards_kick * previous_tilt[1] + growth):
        return "out"
    return None


def landing_spot(rest_m: np.ndarray, direction: StepDirection, towards_kick: float,
                 params: RecoveryParams) -> np.ndarray:
    """Where the kick foot lands, G (3,) [m]: ``step_back_m`` behind, or ``step_out_m`` outside, its rest spot."""
    land = np.array([float(rest_m[0]), float(rest_m[1]), 0.0])
    if direction == "back":
        land[0] -= params.step_back_m
    else:
        land[1] += towards_kick * params.step_out_m
    return land


def landing_ticks(start_m: np.ndarray, land_m: np.ndarray, dt: float, params: RecoveryParams) -> int:
    """Ticks the kick foot takes from ``start_m`` to ``land_m``: at ``step_speed_mps``, within ``land_min_s``…``land_max_s``."""
    way = float(np.linalg.norm(np.asarray(land_m) - np.asarray(start_m)))
    seconds = min(max(way / params.step_speed_mps, params.land_min_s), params.land_max_s)
    return max(1, int(round(seconds / dt)))


class PushInputs(NamedTuple):
    """One tick's view of a possible push, G [m]."""

    observer_com: np.ndarray  # (2,): the observer's CoM
    planned_com: np.ndarray  # (2,): the preview's
    kick_sole: np.ndarray  # (3,): the kick sole's target
    plan: KickPlan
    sole_tilt: Callable[[], tuple[float, float] | None]  # :func:`sole_tilt` of the support sole, asked only if needed


class PushDetector:
    """The stage that gives the kick up: where a push sends the robot beyond the support foot's reach.

    Args:
        dt: control period [s].
        omega: ``√(g / z_c)`` [1/s].
        params: the ``recovery`` section.

    """

    def __init__(self, dt: float, omega: float, params: RecoveryParams) -> None:
        self.params = params
        self.watch = PushWatch(dt, omega, params.watch_ticks)
        self._tilt: tuple[float, float] | None = None  # the support sole's tilt the tick before, if it was asked

    def step(self, inputs: PushInputs) -> StepDirection | None:
        """:func:`push_direction` of this tick, the sole still rolling since the tick before, or None.

        The sole's tilt is asked from the tick the capture point passes half its thresholds, so that the tick
        it passes them has the tilt of the tick before; a tick without it (the first) takes no step.
        """
        tilt, self._tilt = self._tilt, None
        if self.params.step != "on":
            return None
        error = self.watch.capture_point_error(inputs.observer_com, inputs.planned_com)
        if error is None:
            return None
        plan = inputs.plan
        towards_kick = 1.0 if plan.kick_side == "left" else -1.0
        behind = float(inputs.kick_sole[0]) <= float(plan.kick_start_m[0]) - self.params.behind_m
        if not beyond_capture(error, towards_kick, behind, self.params, share=0.5):
            return None  # the usual tick: no need for the sole's tilt
        self._tilt = inputs.sole_tilt()
        if tilt is None or self._tilt is None:
            return None
        return push_direction(error, self._tilt, towards_kick, behind, self.params, tilt,
                              self.params.roll_rate_radps * self.watch.dt)

    def pause(self) -> None:
        """A tick without :meth:`step` (a phase that takes no step): the sole's last tilt is forgotten."""
        self._tilt = None

    def plan_step(self, plan: KickPlan, tick: int, direction: StepDirection, target: tuple[np.ndarray, float],
                  dt: float) -> RecoveryStep:
        """The step from the kick-sole ``target`` (position (3,), yaw) at ``tick`` to :func:`landing_spot`."""
        towards_kick = 1.0 if plan.kick_side == "left" else -1.0
        start = np.asarray(target[0], dtype=float).copy()
        land = landing_spot(plan.kick_start_m, direction, towards_kick, self.params)
        land_ticks = landing_ticks(start, land, dt, self.params)
        end_tick = tick + land_ticks + int(round((self.params.shift_s + self.params.hold_s) / dt))
        return RecoveryStep(direction, tick, start, float(target[1]), land, land_ticks, end_tick)
