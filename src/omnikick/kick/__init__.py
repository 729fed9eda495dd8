"""The kick: parameters, planning, the phase machine and the engine."""

from omnikick.kick.engine import KickCommand, KickEngine, Telemetry
from omnikick.kick.parameters import KickParameters, default_parameters, load_parameters, save_parameters
from omnikick.kick.phases import Phase, PhaseTimeline
from omnikick.kick.planner import KickPlan, KickPlanner, KickRequest

__all__ = [
    "KickCommand", "KickEngine", "KickParameters", "KickPlan", "KickPlanner", "KickRequest", "Phase", "PhaseTimeline",
    "Telemetry", "default_parameters", "load_parameters", "save_parameters",
]
