"""Servo sag compensation: the support leg's joints brought to their commands against the load.

A position servo holds a load only with an error: a NAO joint with a soft position
loop (or a low stiffness) sags by τ_load / kp, and on one foot the support hip roll
and ankle carry the whole body, so the torso tilts by that sag and the CoM the
engine placed is not where it is. The joint encoders measure the sag (on the NAO they
sit at the joint's output). This stage integrates, per support-leg joint, the error
between the command it meant to send and the angle measured, and adds the integral
to the command:

    offset ← offset + (dt / τ) · (q_meant − q_measured),  |offset| ≤ max_offset,

τ = ``balance.sag_compensation_s`` (0: off), ``max_offset`` =
``balance.sag_max_offset_rad``. On a stiff servo the error, and so the offset, stays
small; on a soft one the offset grows until the joint is where it was meant to be.
The kick leg is left alone (its errors are the swing's lag, which an integral would
turn into overshoot). The hip yaw-pitch is one motor for both legs: its error and offset
are LHipYawPitch's, whichever leg supports. A tick without usable joint angles (NaN from the sensor guard)
leaves the offsets as they are, and so does an error beyond ``plausible_factor`` × ``max_offset``
(``balance.sag_plausible_factor``, 2 by default): that is no sag but a joint that does not follow (blocked,
unpowered, still ramping up its stiffness), which an integral would only wind up on.
The support side changes only with a new plan, when the offsets start from 0.
"""

from __future__ import annotations

import math

import numpy as np

from omnikick._jit import jit
from omnikick.kinematics.kernels import np_clip
from omnikick.robot.nao import COUPLED_JOINTS, JOINT_INDEX, LEG_JOINTS, Side


@jit
def integrate(offsets: np.ndarray, meant: np.ndarray, measured: np.ndarray, joints: np.ndarray,
              bounds: tuple[float, float, float]) -> None:
    """One tick of the integral on ``offsets[joints]``, in place (module doc).

    ``bounds`` = (gain dt/τ, the largest offset, the largest plausible error) [-, rad, rad].
    Nothing changes if any of the joints' errors is not finite; an error beyond the plausible
    one adds nothing.
    """
    gain, max_offset, plausible = bounds
    for i in range(joints.shape[0]):
        if not math.isfinite(meant[joints[i]] - measured[joints[i]]):
            return
    for i in range(joints.shape[0]):
        j = joints[i]
        error = meant[j] - measured[j]
        if abs(error) > plausible:
            error = 0.0
        offsets[j] = np_clip(offsets[j] + gain * error, -max_offset, max_offset)


class SagCompensation:
    """The support leg's sag offsets (26,) [rad], integrated tick by tick (module doc).

    Args:
        dt: control period [s].
        time_constant_s: ``balance.sag_compensation_s`` (0 = off).
        max_offset_rad: ``balance.sag_max_offset_rad``.
        plausible_factor: ``balance.sag_plausible_factor``: errors above it × ``max_offset_rad`` are not integrated.

    """

    def __init__(self, dt: float, time_constant_s: float, max_offset_rad: float, plausible_factor: float) -> None:
        self.gain = dt / time_constant_s if time_constant_s > 0.0 else 0.0
        self.max_offset_rad = max_offset_rad
        self.plausible_rad = plausible_factor * max_offset_rad
        self.offsets = np.zeros(len(JOINT_INDEX))
        self._legs = {side: np.array([JOINT_INDEX[COUPLED_JOINTS.get(n, n)] for n in names], dtype=np.int64)
                      for side, names in LEG_JOINTS.items()}

    def reset(self) -> None:
        self.offsets[:] = 0.0

    def step(self, meant: np.ndarray, measured: np.ndarray, support: Side) -> np.ndarray:
        """The offsets after this tick's reading: ``meant`` is the command last sent without them (26,) [rad]."""
        if self.gain == 0.0:
            return self.offsets
        integrate(self.offsets, meant, measured, self._legs[support],
                  (self.gain, self.max_offset_rad, self.plausible_rad))
        return self.offsets
