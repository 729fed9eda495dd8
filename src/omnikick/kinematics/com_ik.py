"""Placing the whole-body CoM: the paper's two-link approximation and an exact method.

Both answer one question for the kick engine: where must the torso be (upright,
at a fixed height) so that the CoM lands at the preview controller's target?

* ``two-link`` (paper §4, eqs. 8–11 with the squares of eq. 8 restored): in each
  plane the CoM is the tip of a two-link arm, ankle → hip (length l1) → CoM
  (length l2). For a CoM target (y, z) relative to the support ankle,
  ``r = sqrt(y² + z²)``, ``α = acos((l1² + l2² − r²)/(2 l1 l2))``,
  ``θ2 = α − π`` (right kick) or ``α + π`` (left kick),
  ``β = acos((r² + l1² − l2²)/(2 l1 r))``, ``θ1 = atan2(z, y) − β`` (right) or ``+ β``.
  θ1 fixes the hip: ``hip = ankle + l1 (cos θ1, sin θ1)`` in that plane; the full
  leg IK then realizes the hip position with an upright torso.
* ``exact``: the CoM from forward kinematics and the mass table; the torso
  position is corrected, ``t ← t + (c* − c(t))``, until the CoM is at the target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnikick.errors import ParameterError


def two_link_angles(y: float, z: float, l1: float, l2: float, right_kick: bool) -> tuple[float, float]:
    """Paper eqs. 8–11: the two-link arm angles (θ1 at the ankle, θ2 at the hip) [rad].

    ``(y, z)`` is the CoM target relative to the ankle in one plane [m]. A target
    beyond the arm's reach is clamped to it (acos arguments clipped to [−1, 1]).
    """
    if l1 <= 0 or l2 <= 0:
        raise ParameterError(f"two-link lengths must be positive, got l1={l1}, l2={l2}")
    r = math.sqrt(y * y + z * z)  # eq. 8 (squares restored)
    alpha = math.acos(_clip((l1 * l1 + l2 * l2 - r * r) / (2.0 * l1 * l2)))  # eq. 9
    theta2 = alpha - math.pi if right_kick else alpha + math.pi
    beta = math.acos(_clip((r * r + l1 * l1 - l2 * l2) / (2.0 * l1 * max(r, 1e-12))))  # eq. 10
    bearing = math.atan2(z, y)
    theta1 = bearing - beta if right_kick else bearing + beta  # eq. 11
    return theta1, theta2


def two_link_tip(theta1: float, theta2: float, l1: float, l2: float, right_kick: bool) -> tuple[float, float]:
    """Forward kinematics of the two-link arm: the tip (y, z) for angles θ1, θ2 [m].

    The paper's eqs. 9–11 are consistent when the hip angle is counted in each
    leg's mirrored sense: link 2 points along θ1 − θ2 for a right kick (left
    support leg) and along θ1 + θ2 for a left kick.
    """
    y1, z1 = l1 * math.cos(theta1), l1 * math.sin(theta1)
    a = theta1 - theta2 if right_kick else theta1 + theta2
    return y1 + l2 * math.cos(a), z1 + l2 * math.sin(a)


def _clip(x: float) -> float:
    return min(1.0, max(-1.0, x))


@dataclass(frozen=True)
class TwoLinkModel:
    """The paper's approximation for one support leg, lengths measured at the stand pose.

    ``l1`` ankle → hip and ``l2`` hip → CoM [m] in the frontal (y, z) and sagittal
    (x, z) planes. ``*_minus_beta`` picks eq. 11's branch per plane (the paper's
    "right kick" branch puts the hip on the +y side of the ankle → CoM line); it
    is read off the stand pose so the arm bends the way the robot does.
    """

    l1_frontal: float
    l2_frontal: float
    l1_sagittal: float
    l2_sagittal: float
    frontal_minus_beta: bool
    sagittal_minus_beta: bool

    def hip_for_com(self, com_rel_ankle: np.ndarray) -> np.ndarray:
        """Hip position relative to the support ankle (x, y) [m] that puts the CoM at ``com_rel_ankle`` (3,)."""
        x, y, z = float(com_rel_ankle[0]), float(com_rel_ankle[1]), float(com_rel_ankle[2])
        t1f, _ = two_link_angles(y, z, self.l1_frontal, self.l2_frontal, self.frontal_minus_beta)
        t1s, _ = two_link_angles(x, z, self.l1_sagittal, self.l2_sagittal, self.sagittal_minus_beta)
        return np.array([self.l1_sagittal * math.cos(t1s), self.l1_frontal * math.cos(t1f)])

    @classmethod
    def from_pose(cls, ankle: np.ndarray, hip: np.ndarray, com: np.ndarray) -> TwoLinkModel:
        """Measure lengths and branches from one pose: ankle, hip and CoM positions (3,) each [m]."""
        h = hip - ankle
        c = com - ankle
        l1f, l2f = math.hypot(h[1], h[2]), math.hypot(com[1] - hip[1], com[2] - hip[2])
        l1s, l2s = math.hypot(h[0], h[2]), math.hypot(com[0] - hip[0], com[2] - hip[2])

        def minus_beta(u: float, l1: float, l2: float, hip_u: float) -> bool:
            # the branch whose hip lies where the measured hip is
            t_minus, _ = two_link_angles(u, float(c[2]), l1, l2, True)
            t_plus, _ = two_link_angles(u, float(c[2]), l1, l2, False)
            return abs(l1 * math.cos(t_minus) - hip_u) <= abs(l1 * math.cos(t_plus) - hip_u)

        return cls(l1f, l2f, l1s, l2s,
                   minus_beta(float(c[1]), l1f, l2f, float(h[1])),
                   minus_beta(float(c[0]), l1s, l2s, float(h[0])))
