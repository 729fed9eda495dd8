"""The kick's phases: their names, their timeline and the small base class each phase derives from.

A kick is an explicit state machine (DESIGN §3.5, STYLE §4): one small class per phase
(:mod:`omnikick.kick.phases.motion` for the planned ones, :mod:`omnikick.kick.phases.recover`
for the push-recovery step), each with the kick foot's target and a typed :meth:`KickPhase.next`.
The planned phases have durations fixed at planning time; :class:`PhaseTimeline` holds them by
phase, and a phase gives way to its successor when its time is up. ``IDLE`` is before any kick,
``DONE`` after it.
"""

from __future__ import annotations

import abc
import enum
import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np

from omnikick.kick.parameters import KickParameters

if TYPE_CHECKING:
    from omnikick.interface import SensorReadings
    from omnikick.kick.planner import KickPlan
    from omnikick.kick.recovery import RecoveryStep
    from omnikick.trajectory.via_spline import ViaPointTrajectory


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
#: The planned phases, in the order they run.
ORDER: tuple[Phase, ...] = (Phase.SHIFT, Phase.LIFT, Phase.RETRACT, Phase.KICK, Phase.RETURN,
                            Phase.PUT_DOWN, Phase.SHIFT_BACK, Phase.STAND)


def smoothstep(s: float) -> float:
    """Quintic smoothstep on [0, 1], ``10 s³ − 15 s⁴ + 6 s⁵``: zero velocity and acceleration at both ends."""
    s = min(1.0, max(0.0, s))
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s))


@dataclass(frozen=True)
class PhaseTimeline:
    """Durations [s] of the planned phases of one kick, by phase (the keys are :data:`ORDER`)."""

    durations_s: Mapping[Phase, float]

    @classmethod
    def from_parameters(cls, p: KickParameters, kick_duration_s: float | None = None) -> PhaseTimeline:
        """The phases of ``p``; ``kick_duration_s`` overrides ``p.kick.duration_s`` (the plan's T)."""
        ph = p.phases
        t = p.kick.duration_s if kick_duration_s is None else kick_duration_s
        return cls({Phase.SHIFT: ph.shift_s, Phase.LIFT: ph.lift_s, Phase.RETRACT: ph.retract_s, Phase.KICK: t,
                    Phase.RETURN: ph.return_s, Phase.PUT_DOWN: ph.put_down_s, Phase.SHIFT_BACK: ph.shift_back_s,
                    Phase.STAND: ph.settle_s})

    @functools.cached_property
    def starts_s(self) -> Mapping[Phase, float]:
        """Start time [s] of each planned phase: the sum of the durations before it."""
        out, t = {}, 0.0
        for phase in ORDER:
            out[phase] = t
            t += self.durations_s[phase]
        return out

    @functools.cached_property
    def total_s(self) -> float:
        return float(sum(self.durations_s[phase] for phase in ORDER))

    @functools.cached_property
    def _spans(self) -> tuple[tuple[Phase, float, float], ...]:
        """(phase, start [s], duration [s]) in :data:`ORDER`."""
        return tuple((phase, self.starts_s[phase], self.durations_s[phase]) for phase in ORDER)

    def duration_of(self, phase: Phase) -> float:
        return self.durations_s[phase]

    def start_of(self, phase: Phase) -> float:
        return self.starts_s[phase]

    def end_of(self, phase: Phase) -> float:
        return self.start_of(phase) + self.durations_s[phase]

    def at(self, t_s: float) -> tuple[Phase, float]:
        """The phase at kick time ``t_s`` and the time since it began [s]."""
        if t_s < 0.0:
            return Phase.IDLE, 0.0
        for phase, start, duration in self._spans:
            if t_s < start + duration:
                return phase, t_s - start
        return Phase.DONE, t_s - self.total_s


@dataclass(frozen=True)
class KickMotion:
    """What the planned phases' kick-foot targets are made of: the plan, its timeline and its spline."""

    plan: KickPlan
    timeline: PhaseTimeline
    spline: ViaPointTrajectory  # the kick phase's two cubics (DESIGN §3.4), local time [0, T]
    return_blend_s: float  # foot.return_blend_s [s]

    @functools.cached_property
    def end_acceleration(self) -> np.ndarray:
        """The kick foot's acceleration at the end point [m/s²] (3,), where the return starts from.

        The cubics' own timing: the spline's at T. Another time law (:mod:`omnikick.kick.timing`):
        the second backward difference of the timed path over its last 0.2 ms (the law is a cubic
        curve there).
        """
        timing, duration = self.plan.timing, self.plan.duration_s
        if timing is None or timing.uniform:
            return self.spline.acceleration(duration)
        h = 1e-4
        x0, x1, x2 = (self.spline.position(timing.spline_time(duration - k * h)) for k in (0, 1, 2))
        return np.asarray((x0 - 2.0 * x1 + x2) / (h * h))

    def spline_time(self, tau: float) -> float:
        """The cubics' time [s] at ``tau`` [s] into the strike (the same, in the cubics' own timing)."""
        timing = self.plan.timing
        return tau if timing is None else timing.spline_time(tau)


class Clock(NamedTuple):
    """When a phase is asked whether it is over: the engine's tick, its kick time and the stand mode."""

    tick: int
    t_s: float  # tick · dt [s]
    balance_after_kick: bool  # KickEngine.balance_after_kick


class KickPhase(abc.ABC):
    """One phase of the kick: where the kick sole goes, when the phase ends, what comes next.

    ``kind`` names the phase in telemetry; a command reports ``reported`` (``done`` once the
    kick counts as finished), class attributes set when a phase class is defined. ``holds``: the engine holds the last pose open loop instead of
    balancing. ``recovery``: the push-recovery step that gave the kick up, if this phase is it
    or comes after it.
    """

    kind: ClassVar[Phase]
    reported: ClassVar[Phase]  # the phase a command names: ``kind`` unless a phase says otherwise
    command_phase: ClassVar[str]  # ``reported.value``
    done: ClassVar[bool]  # whether the kick counts as finished: ``reported`` is ``DONE``
    single_support: ClassVar[bool]  # ``kind.single_support``
    holds: ClassVar[bool] = False
    planned: ClassVar[bool] = False  # a phase of the timeline, whose targets the dry run knows
    recovery: RecoveryStep | None = None

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        if "kind" in cls.__dict__ and "reported" not in cls.__dict__:
            cls.reported = cls.kind
        if hasattr(cls, "reported"):
            cls.command_phase = cls.reported.value
            cls.done = cls.reported is Phase.DONE
            cls.single_support = cls.kind.single_support

    def __init__(self, motion: KickMotion) -> None:
        self.motion = motion

    @abc.abstractmethod
    def target(self, t_s: float) -> tuple[np.ndarray, float]:
        """Kick-sole position in G (3,) [m] and its yaw [rad] at kick time ``t_s`` [s]."""

    @abc.abstractmethod
    def ended(self, clock: Clock) -> bool:
        """Whether the phase is over at ``clock`` (then :meth:`next` takes over)."""

    @abc.abstractmethod
    def next(self) -> KickPhase:
        """The phase that follows this one."""

    def foot_pitch(self, t_s: float) -> float:
        """The kick foot's pitch about its ankle at kick time ``t_s`` [rad] (:mod:`omnikick.kick.timing`); 0: flat."""
        return 0.0

    def sense(self, clock: Clock, sensors: SensorReadings) -> None:  # noqa: B027 - most phases need nothing
        """Take this tick's (checked) sensor readings; a phase whose target follows them overrides it."""

    def advanced(self, clock: Clock) -> KickPhase:
        """The phase running at ``clock``: this one, or the first successor that is not over."""
        phase: KickPhase = self
        while phase.ended(clock):
            phase = phase.next()
        return phase
