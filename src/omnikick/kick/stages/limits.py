"""The joint-limits stage: every joint target within its range and its speed limit, HipYawPitch shared."""

from __future__ import annotations

import numpy as np

from omnikick.kick.model import HYP_LEFT, HYP_RIGHT, LegModel
from omnikick.kinematics import tick


class JointLimits:
    """Clamp joint targets (26,) [rad] to the speed limits from the last ones and to the joint limits.

    RHipYawPitch takes LHipYawPitch's value: one motor (DESIGN §1). No state.
    """

    def __init__(self, model: LegModel) -> None:
        self.model = model

    def step(self, q: np.ndarray, q_prev: np.ndarray) -> bool:
        """Clamp ``q`` in place from ``q_prev``; returns whether the result is all finite."""
        m = self.model
        return bool(tick.limit(q, q_prev, m.max_step, m.lower, m.upper, HYP_LEFT, HYP_RIGHT))

    def limited(self, q: np.ndarray, q_prev: np.ndarray) -> np.ndarray:
        """A clamped copy of ``q``."""
        q = np.array(q, dtype=float)
        self.step(q, np.asarray(q_prev, dtype=float))
        return q
