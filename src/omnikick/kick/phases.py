"""The kick as an explicit state machine of named phases (DESIGN §3.5).

Each phase has a duration fixed at planning time; :class:`PhaseTimeline` holds
them in order, and a transition is the move from one phase to the next when its
time is up. ``IDLE`` is before any kick, ``DONE`` after it.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

from omnikick.kick.parameters import KickParameters


class Phase(enum.Enum):
    """Named phases; the value is the name printed in telemetry and JSON."""

    IDLE = "idle"
    SHIFT = "shift"  # weight onto the support foot (double support)
    LIFT = "lift"  # kick foot leaves the floor (single support from here)
    RETRACT = "retract"  # to the retraction point behind the ball
    KICK = "kick"  # the two cubics through the via-point
    RETURN = "return"  # back to the lifted pose
    PUT_DOWN = "put_down"  # kick foot back on the floor (single support ends)
    SHIFT_BACK = "shift_back"  # weight back onto both feet
    STAND = "stand"  # settle before the kick counts as done
    RECOVER = "recover"  # the kick was given up: the kick foot steps to catch a push, then both feet hold
    DONE = "done"

    @property
    def single_support(self) -> bool:
        return self in _SINGLE_SUPPORT


_SINGLE_SUPPORT = frozenset({Phase.LIFT, Phase.RETRACT, Phase.KICK, Phase.RETURN, Phase.PUT_DOWN})
ORDER: tuple[Phase, ...] = (Phase.SHIFT, Phase.LIFT, Phase.RETRACT, Phase.KICK, Phase.RETURN,
                            Phase.PUT_DOWN, Phase.SHIFT_BACK, Phase.STAND)


@dataclass(frozen=True)
class PhaseTimeline:
    """Start times [s] and durations [s] of the phases of one kick, in :data:`ORDER`."""

    durations_s: tuple[float, ...]

    @classmethod
    def from_parameters(cls, p: KickParameters, kick_duration_s: float | None = None) -> PhaseTimeline:
        """The phases of ``p``; ``kick_duration_s`` overrides ``p.kick.duration_s`` (the plan's T)."""
        ph = p.phases
        t = p.kick.duration_s if kick_duration_s is None else kick_duration_s
        return cls((ph.shift_s, ph.lift_s, ph.retract_s, t, ph.return_s,
                    ph.put_down_s, ph.shift_back_s, ph.settle_s))

    @functools.cached_property
    def starts_s(self) -> tuple[float, ...]:
        out, t = [], 0.0
        for d in self.durations_s:
            out.append(t)
            t += d
        return tuple(out)

    @property
    def total_s(self) -> float:
        return float(sum(self.durations_s))

    def start_of(self, phase: Phase) -> float:
        return self.starts_s[ORDER.index(phase)]

    def end_of(self, phase: Phase) -> float:
        return self.start_of(phase) + self.durations_s[ORDER.index(phase)]

    def at(self, t_s: float) -> tuple[Phase, float]:
        """The phase at kick time ``t_s`` and the time since it began [s]."""
        if t_s < 0.0:
            return Phase.IDLE, 0.0
        for phase, start, duration in zip(ORDER, self.starts_s, self.durations_s, strict=True):
            if t_s < start + duration:
                return phase, t_s - start
        return Phase.DONE, t_s - self.total_s
