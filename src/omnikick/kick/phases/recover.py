"""The push-recovery step as a phase: the kick is given up and the kick foot steps to catch the robot.

:mod:`omnikick.kick.recovery` decides when and where; :class:`Recover` moves the foot there and,
once it should be down, lowers it until its force sensors feel the floor; :class:`RecoveredStand`
then balances on both feet (:class:`Recovered` holds them, if ``balance_after_kick`` is off).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from omnikick.interface import SensorReadings
from omnikick.kick import recovery
from omnikick.kick.phases.base import Clock, KickMotion, KickPhase, Phase, smoothstep

if TYPE_CHECKING:
    from omnikick.kick.parameters import RecoveryParams


class Recover(KickPhase):
    """The kick foot steps from where it was to :attr:`RecoveryStep.land <omnikick.kick.recovery.RecoveryStep>`.

    Args:
        motion: the kick that was given up.
        step: the step (:func:`omnikick.kick.recovery.landing_spot`, ticks).
        dt: control period [s].
        params: the ``recovery`` section (the floor seek's contact load, speed and depth).

    """

    kind = Phase.RECOVER

    def __init__(self, motion: KickMotion, step: recovery.RecoveryStep, dt: float, params: RecoveryParams) -> None:
        super().__init__(motion)
        self.step = step
        self.params = params
        self.recovery = step
        self.dt = dt
        self.seek_m = 0.0  # how far the stepping foot went below the model's floor [m]
        self.seek_done = False

    def target(self, t_s: float) -> tuple[np.ndarray, float]:
        """A smoothstep from the start to the landing spot over ``land_ticks``, less the floor seek's depth."""
        r = self.step
        s = smoothstep((round(t_s / self.dt) - r.tick0) / r.land_ticks)
        sole = r.start + s * (r.land - r.start)
        sole[2] -= self.seek_m
        return sole, (1.0 - s) * r.start_yaw

    def ended(self, clock: Clock) -> bool:
        return clock.tick >= self.step.end_tick

    def next(self) -> Recovered:
        return Recovered(self)

    def sense(self, clock: Clock, sensors: SensorReadings) -> None:
        """Once the stepping foot should be down, lower it further until its FSRs feel the floor.

        A pushed robot is tilted, so the model's floor may lie above the real one; the foot
        goes on down at ``recovery.seek_mps`` (at most ``recovery.seek_depth_m``) while
        its FSRs read less than ``recovery.contact_n`` in all, and stays where it met the floor.
        """
        r = self.step
        if clock.tick < r.tick0 + r.land_ticks or self.seek_done:
            return
        kick_left = self.motion.plan.kick_side == "left"
        forces = np.asarray(sensors.fsr_left_n if kick_left else sensors.fsr_right_n, dtype=float)
        load = float(np.nansum(forces)) if forces.shape == (4,) else 0.0
        p = self.params
        if load >= p.contact_n:
            self.seek_done = True
            return
        self.seek_m = min(self.seek_m + p.seek_mps * self.dt, p.seek_depth_m)


class AfterTheStep(KickPhase):
    """A phase after the recovery step: the kick foot's target stays where the step ended."""

    def __init__(self, stepped: Recover) -> None:
        super().__init__(stepped.motion)
        self.stepped = stepped
        self.recovery = stepped.step

    def target(self, t_s: float) -> tuple[np.ndarray, float]:
        return self.stepped.target(t_s)


class Recovered(AfterTheStep):
    """After the recovery step, with ``balance_after_kick`` off: the kick is over and the engine holds the last pose.

    With it on (the default) :class:`RecoveredStand` follows at once: the robot goes on balancing.
    """

    kind = Phase.DONE
    holds = True

    def ended(self, clock: Clock) -> bool:
        return clock.balance_after_kick

    def next(self) -> RecoveredStand:
        return RecoveredStand(self.stepped)


class RecoveredStand(AfterTheStep):
    """After the recovery step: the stand's feedback goes on, both feet where the step put them.

    The kick foot's target stays where the step ended (on the floor its FSRs found); the ZMP
    reference stays between the feet (:meth:`omnikick.kick.references.ZmpReferences.hold_for_step`).
    Telemetry names it ``stand``; its commands say ``done``. No pose is ever held open loop after a
    push unless ``balance_after_kick`` is turned off.
    """

    kind = Phase.STAND
    reported = Phase.DONE

    def ended(self, clock: Clock) -> bool:
        return not clock.balance_after_kick

    def next(self) -> Recovered:
        return Recovered(self.stepped)
