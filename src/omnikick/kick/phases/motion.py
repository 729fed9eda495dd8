"""The planned phases (DESIGN §3.5): shift, lift, retract, kick, return, put-down, shift back, stand.

Each is a :class:`PlannedPhase` of the :class:`~omnikick.kick.phases.base.PhaseTimeline`: it ends
when its time is up and hands over to the next phase of :data:`~omnikick.kick.phases.base.ORDER`.
After the stand the kick is :class:`Done` (the engine holds the last pose) or, with
``KickEngine.balance_after_kick``, in the :class:`PostKickStand` (the stand's feedback goes on).
"""

from __future__ import annotations

import numpy as np

from omnikick.kick.phases.base import Clock, KickMotion, KickPhase, Phase, smoothstep
from omnikick.kick.timing import StrikeTiming


class PlannedPhase(KickPhase):
    """A phase of the timeline: from ``start_s`` for ``duration_s`` [s] of kick time."""

    planned = True

    def __init__(self, motion: KickMotion) -> None:
        super().__init__(motion)
        self.start_s = motion.timeline.start_of(self.kind)
        self.duration_s = motion.timeline.duration_of(self.kind)

    def ended(self, clock: Clock) -> bool:
        return not clock.t_s < self.start_s + self.duration_s

    def target(self, t_s: float) -> tuple[np.ndarray, float]:
        """At rest, unless a phase moves the foot (:meth:`moving_target`, ``τ`` since the phase began)."""
        return self.moving_target(t_s - self.start_s)

    def moving_target(self, tau: float) -> tuple[np.ndarray, float]:
        """The kick sole at its rest spot, unturned."""
        return self.motion.plan.kick_start_m.copy(), 0.0

    def progress(self, tau: float) -> float:
        """:func:`smoothstep` of the fraction ``τ / duration`` of the phase."""
        return smoothstep(tau / self.duration_s)

    def foot_pitch(self, t_s: float) -> float:
        timing = self.motion.plan.timing
        return 0.0 if timing is None else self.pitch(timing, t_s - self.start_s)

    def pitch(self, timing: StrikeTiming, tau: float) -> float:
        """The foot's pitch [rad] ``tau`` [s] into the phase, the strike's ``timing`` given: flat, unless a phase turns it."""
        return 0.0


class Shift(PlannedPhase):
    """The weight moves onto the support foot; both feet on the floor."""

    kind = Phase.SHIFT

    def next(self) -> Lift:
        return Lift(self.motion)


class Lift(PlannedPhase):
    """The kick foot rises from its rest spot to the lifted pose."""

    kind = Phase.LIFT

    def moving_target(self, tau: float) -> tuple[np.ndarray, float]:
        plan, s = self.motion.plan, self.progress(tau)
        return plan.kick_start_m + s * (plan.lifted_m - plan.kick_start_m), 0.0

    def next(self) -> Retract:
        return Retract(self.motion)


class Retract(PlannedPhase):
    """The kick foot moves to the retraction point behind the ball, turning to the kick's yaw."""

    kind = Phase.RETRACT

    def moving_target(self, tau: float) -> tuple[np.ndarray, float]:
        plan, s = self.motion.plan, self.progress(tau)
        return plan.lifted_m + s * (plan.retraction_m - plan.lifted_m), s * plan.foot_yaw_rad

    def pitch(self, timing: StrikeTiming, tau: float) -> float:
        """Turning to the strike's first pitch, as the foot moves."""
        return self.progress(tau) * timing.start_pitch_rad

    def next(self) -> Strike:
        return Strike(self.motion)


class Strike(PlannedPhase):
    """The kick: the two cubics through the via-point (paper §5), from the retraction point to the end point.

    The plan's :class:`~omnikick.kick.timing.StrikeTiming` says when the foot is where on the
    cubics' path (their own time, or the time-optimal run inside the servos' envelope).
    """

    kind = Phase.KICK

    def moving_target(self, tau: float) -> tuple[np.ndarray, float]:
        return self.motion.spline.position(self.motion.spline_time(tau)), self.motion.plan.foot_yaw_rad

    def pitch(self, timing: StrikeTiming, tau: float) -> float:
        return timing.pitch_at(tau)

    def next(self) -> Return:
        return Return(self.motion)


def return_path(p0: np.ndarray, a0: np.ndarray, p1: np.ndarray, duration_s: float, blend_s: float,
                tau: float) -> np.ndarray:
    """The return from the end point ``p0`` to the lifted pose ``p1`` (3,) at ``tau`` [s] into it.

    A rest-to-rest quintic smoothstep from ``p0`` to ``p1``, plus a blend that starts with the
    acceleration ``a0`` the kick ends with and fades out within ``blend_s`` (``foot.return_blend_s``;
    the whole return, if shorter): ``½ a0 τ² (1 − τ/τ_b)³``, whose value, velocity and acceleration
    vanish at ``τ_b``. The foot's path is C² at the end point, and the kick's deceleration, which can
    be tens of m/s², moves the foot by at most ``0.0173 |a0| τ_b²`` off the rest-to-rest quintic.
    With ``τ_b`` the whole return this is the quintic of the six boundary conditions (rest at
    ``p0`` with ``a0``, rest at ``p1``); carried over a long return, ``a0`` would throw the foot
    far behind ``p1``.
    """
    s = min(1.0, max(0.0, tau / duration_s))
    blend_s = min(blend_s, duration_s)
    out = p0 + smoothstep(s) * (p1 - p0)
    if 0.0 <= tau < blend_s:
        out = out + (0.5 * tau * tau * (1.0 - tau / blend_s) ** 3) * a0
    return out


class Return(PlannedPhase):
    """The kick foot swings back from the end point to the lifted pose (:func:`return_path`), turning back."""

    kind = Phase.RETURN

    def moving_target(self, tau: float) -> tuple[np.ndarray, float]:
        m, s = self.motion, self.progress(tau)
        plan = m.plan
        return (return_path(plan.end_m, m.end_acceleration, plan.lifted_m, self.duration_s, m.return_blend_s, tau),
                (1.0 - s) * plan.foot_yaw_rad)

    def pitch(self, timing: StrikeTiming, tau: float) -> float:
        """Turning back flat from the strike's last pitch, as the foot swings back."""
        return (1.0 - self.progress(tau)) * timing.end_pitch_rad

    def next(self) -> PutDown:
        return PutDown(self.motion)


class PutDown(PlannedPhase):
    """The kick foot goes down from the lifted pose to its rest spot; single support ends."""

    kind = Phase.PUT_DOWN

    def moving_target(self, tau: float) -> tuple[np.ndarray, float]:
        plan, s = self.motion.plan, self.progress(tau)
        return plan.lifted_m + s * (plan.kick_start_m - plan.lifted_m), 0.0

    def next(self) -> ShiftBack:
        return ShiftBack(self.motion)


class ShiftBack(PlannedPhase):
    """The weight moves back onto both feet."""

    kind = Phase.SHIFT_BACK

    def next(self) -> Stand:
        return Stand(self.motion)


class Stand(PlannedPhase):
    """Both feet hold while the robot settles, before the kick counts as done."""

    kind = Phase.STAND

    def next(self) -> Done:
        return Done(self.motion)


class Done(KickPhase):
    """The kick is over: the engine holds the last pose open loop (or, if asked, balances: :class:`PostKickStand`)."""

    kind = Phase.DONE
    holds = True

    def target(self, t_s: float) -> tuple[np.ndarray, float]:
        return self.motion.plan.kick_start_m.copy(), 0.0

    def ended(self, clock: Clock) -> bool:
        return clock.balance_after_kick

    def next(self) -> PostKickStand:
        return PostKickStand(self.motion)


class PostKickStand(KickPhase):
    """After the kick, the stand's feedback goes on with both feet where they landed (``balance_after_kick``).

    Telemetry names it ``stand``; its commands say ``done``.
    """

    kind = Phase.STAND
    reported = Phase.DONE

    def target(self, t_s: float) -> tuple[np.ndarray, float]:
        return self.motion.plan.kick_start_m.copy(), 0.0

    def ended(self, clock: Clock) -> bool:
        return not clock.balance_after_kick

    def next(self) -> Done:
        return Done(self.motion)


PLANNED: dict[Phase, type[PlannedPhase]] = {cls.kind: cls for cls in (Shift, Lift, Retract, Strike, Return, PutDown,
                                                                      ShiftBack, Stand)}


def planned_phase_at(motion: KickMotion, t_s: float) -> tuple[Phase, KickPhase]:
    """The phase of the timeline at kick time ``t_s`` (a :class:`Done` after it; ``IDLE`` and Done before it)."""
    phase, _ = motion.timeline.at(t_s)
    cls = PLANNED.get(phase)
    return phase, (cls(motion) if cls is not None else Done(motion))
