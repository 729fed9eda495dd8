"""The kick as an explicit state machine of named phases, one small class per phase (DESIGN §3.5)."""

from omnikick.kick.phases.base import ORDER, Clock, KickMotion, KickPhase, Phase, PhaseTimeline, smoothstep
from omnikick.kick.phases.motion import (
    Done,
    Lift,
    PlannedPhase,
    PostKickStand,
    PutDown,
    Retract,
    Return,
    Shift,
    ShiftBack,
    Stand,
    Strike,
    planned_phase_at,
    return_path,
)

__all__ = [
    "ORDER", "Clock", "Done", "KickMotion", "KickPhase", "Lift", "Phase", "PhaseTimeline", "PlannedPhase",
    "PostKickStand", "PutDown", "Retract", "Return", "Shift", "ShiftBack", "Stand", "Strike", "planned_phase_at",
    "return_path", "smoothstep",
]
