"""The foot aids: the kick-sole target adjusted to what the feet feel, before and after single support.

The planning dry run knows neither (a few millimetres each).
"""

from __future__ import annotations

import math

import numpy as np

from omnikick.interface import SensorReadings
from omnikick.kick.model import LegModel
from omnikick.kick.parameters import FootParams
from omnikick.kick.phases import Phase, PhaseTimeline, smoothstep
from omnikick.kick.planner import KickPlan, StandGeometry
from omnikick.kick.stages.tracking import measured_kick_sole

_LANDED_PHASES = (Phase.SHIFT_BACK, Phase.STAND)


def shift_progress(t: float, duration_s: float) -> float:
    """How far a weight shift of ``duration_s`` has moved the ZMP reference at ``t`` [0..1]."""
    return smoothstep((t - 0.1 * duration_s) / (0.5 * duration_s))


class UnloadAid:
    """The kick-sole target raised until the kick foot bears nothing before it lifts (``foot.unload_gain``).

    With both feet on the floor the legs form a closed chain: how the weight splits
    between the feet depends on the servos' sag as much as on the CoM, and at the end
    of the shift the kick foot still bears a third of it with a CoM above the support
    foot (measured). Lifting it then throws that load onto the support foot at once.
    While the ZMP reference moves onto the support foot, the sole's height target
    rises at ``unload_gain`` times the kick foot's FSR load and that progress, up to
    ``unload_max_m``; the lift starts from there. Without usable FSRs it holds.
    """

    def __init__(self, foot: FootParams, dt: float) -> None:
        self.foot = foot
        self.dt = dt
        self.plan: KickPlan | None = None
        self.timeline: PhaseTimeline | None = None
        self.rise_m = 0.0  # how far the target rose [m]: the state

    def configure(self, plan: KickPlan, timeline: PhaseTimeline) -> None:
        """Start afresh for ``plan``."""
        self.plan, self.timeline, self.rise_m = plan, timeline, 0.0

    def step(self, phase: Phase, t: float, kick_sole: np.ndarray, sensors: SensorReadings) -> np.ndarray:
        """The kick-sole target (3,) [m] in ``phase`` at kick time ``t`` [s] for the planned ``kick_sole`` (3,)."""
        f, tl, plan = self.foot, self.timeline, self.plan
        if (self.rise_m <= 0.0 and f.unload_gain <= 0.0) or tl is None or plan is None:
            return kick_sole
        if phase is Phase.SHIFT and f.unload_gain > 0.0:
            s = sensors
            load = float(np.sum(s.fsr_left_n if plan.kick_side == "left" else s.fsr_right_n))
            if math.isfinite(load):
                rise = self.dt * f.unload_gain * shift_progress(t, tl.duration_of(Phase.SHIFT)) * load
                self.rise_m = min(f.unload_max_m, self.rise_m + rise)
            lift = self.rise_m
        elif phase is Phase.LIFT:
            lift = self.rise_m * (1.0 - smoothstep((t - tl.start_of(Phase.LIFT)) / tl.duration_of(Phase.LIFT)))
        else:
            return kick_sole
        out = kick_sole.copy()
        out[2] += lift
        return out


class LandingAid:
    """The kick-sole target moved to where the foot landed, early in the shift back (``foot.hold_landing``).

    At the first tick of the shift back the foot is down and bears weight: the encoders'
    forward kinematics of both legs give its place relative to the support sole, which
    friction then holds. The horizontal offset from the planned spot (bounded by
    ``foot.landing_max_offset_m``; none without finite encoders) blends in over the first
    ``foot.landing_blend_s`` of the shift back and stays.
    """

    def __init__(self, foot: FootParams, model: LegModel, stand: StandGeometry) -> None:
        self.foot = foot
        self.model = model
        self.stand = stand
        self.plan: KickPlan | None = None
        self.timeline: PhaseTimeline | None = None
        self.offset_m: np.ndarray | None = None  # where the kick foot landed less its planned spot, G (2,) [m]

    def configure(self, plan: KickPlan, timeline: PhaseTimeline) -> None:
        """Start afresh for ``plan``."""
        self.plan, self.timeline, self.offset_m = plan, timeline, None

    def step(self, phase: Phase, t: float, kick_sole: np.ndarray, sensors: SensorReadings) -> np.ndarray:
        """The kick-sole target (3,) [m] in ``phase`` at kick time ``t`` [s] for the planned ``kick_sole`` (3,)."""
        tl, plan = self.timeline, self.plan
        if self.foot.hold_landing != "on" or tl is None or plan is None or phase not in _LANDED_PHASES:
            return kick_sole
        if self.offset_m is None:
            self.offset_m = self._measured(plan, sensors)
        blend = min(self.foot.landing_blend_s, tl.duration_of(Phase.SHIFT_BACK))
        s = smoothstep((t - tl.start_of(Phase.SHIFT_BACK)) / blend) if phase is Phase.SHIFT_BACK and blend > 0.0 else 1.0
        out = kick_sole.copy()
        out[:2] += s * self.offset_m
        return out

    def _measured(self, plan: KickPlan, sensors: SensorReadings) -> np.ndarray:
        """The kick sole's measured place less its planned rest spot, in G (2,) [m] (zeros without encoders)."""
        q = np.asarray(sensors.joint_positions_rad, dtype=float)
        if q.shape != self.model.lower.shape or not np.all(np.isfinite(q)):
            return np.zeros(2)
        offset = measured_kick_sole(self.model, self.stand, plan, q)[:2] - plan.kick_start_m[:2]
        size = float(np.linalg.norm(offset))
        bound = self.foot.landing_max_offset_m
        return offset if size <= bound else offset * (bound / size)
