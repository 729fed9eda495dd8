"""When the kick is over: the robot balanced and still, not a point on the timetable.

After the kick foot is down the engine balances on both feet (the stand phase, then
:class:`~omnikick.kick.phases.PostKickStand`); it says ``done`` only once the robot
is still: the observer's CoM speed under ``balance.still_com_speed_mps`` and the
measured ZMP within ``balance.still_zmp_error_m`` of the reference, both for
``balance.still_for_s`` in a row. A robot that does not come to rest within
``balance.still_wait_max_s`` of the timetable's end is reported done all the same
(the engine goes on balancing it either way; :attr:`Stillness.waited_out` tells).
A tick without a ZMP measurement counts as not still.
"""

from __future__ import annotations

import math

import numpy as np

from omnikick.kick.parameters import BalanceParams


class Stillness:
    """Counts the still ticks since the timetable's end (module doc)."""

    def __init__(self, balance: BalanceParams, dt: float) -> None:
        self.speed = balance.still_com_speed_mps
        self.zmp = balance.still_zmp_error_m
        self.need = max(1, int(math.ceil(balance.still_for_s / dt - 1e-9)))
        self.max_ticks = int(math.ceil(balance.still_wait_max_s / dt - 1e-9))
        self.reset()

    def reset(self) -> None:
        self.still_ticks = 0
        self.waited = 0
        self.settled = False
        self.waited_out = False

    def step(self, com_vel_xy: np.ndarray, zmp_measured: np.ndarray | None, zmp_ref: np.ndarray) -> bool:
        """One tick after the timetable's end; True once the robot counts as settled (and from then on)."""
        if self.settled:
            return True
        self.waited += 1
        still = (zmp_measured is not None and float(np.hypot(*(zmp_measured - zmp_ref))) <= self.zmp
                 and float(np.hypot(*com_vel_xy)) <= self.speed)
        self.still_ticks = self.still_ticks + 1 if still else 0
        if self.still_ticks >= self.need:
            self.settled = True
        elif self.waited >= self.max_ticks:
            self.settled = self.waited_out = True
        return self.settled
