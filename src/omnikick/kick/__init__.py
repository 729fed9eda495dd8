"""The kick: parameters, planning, the phase machine and the engine.

The names below are imported on first use, so that ``omnikick.kick.parameters`` (a parameter
file checked by the command line) loads without the engine, its compiled kernels and SciPy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from omnikick.kick.engine import KickCommand, KickEngine, Telemetry
    from omnikick.kick.parameters import KickParameters, default_parameters, load_parameters, save_parameters
    from omnikick.kick.phases import Phase, PhaseTimeline
    from omnikick.kick.planner import KickPlan, KickPlanner, KickRequest

#: Each public name → the module that defines it.
_HOMES = {
    "KickCommand": "engine", "KickEngine": "engine", "Telemetry": "engine",
    "KickParameters": "parameters", "default_parameters": "parameters", "load_parameters": "parameters",
    "save_parameters": "parameters",
    "Phase": "phases", "PhaseTimeline": "phases",
    "KickPlan": "planner", "KickPlanner": "planner", "KickRequest": "planner",
}

__all__ = [
    "KickCommand", "KickEngine", "KickParameters", "KickPlan", "KickPlanner", "KickRequest", "Phase", "PhaseTimeline",
    "Telemetry", "default_parameters", "load_parameters", "save_parameters",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'omnikick.kick' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"omnikick.kick.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOMES))
