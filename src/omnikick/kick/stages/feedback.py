"""Balance feedback on the CoM target: the CoM–ZMP law and the capture-point (DCM) feedback."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from omnikick.kick.parameters import BalanceParams
from omnikick.kinematics.kernels import np_clip


class FeedbackInputs(NamedTuple):
    """One tick's inputs of :class:`ComZmpFeedback`, G (2,) [m]."""

    com_planned: np.ndarray  # the preview's CoM at the instant the observer estimates
    com_estimate: np.ndarray  # the observer's CoM
    zmp_desired: np.ndarray  # the plan's ZMP
    zmp_measured: np.ndarray | None  # the FSR ZMP, None without one


class ComZmpFeedback:
    """Offset δ (2,) [m] of the CoM target from the balance feedback (``balance.zmp_feedback_gain``).

    The CoM–ZMP law for position-controlled humanoids (Choi et al., IEEE T-RO 2007),
    ``ċ_cmd = ċ_plan + k_c (c_plan − ĉ) + k_p (p − p_des)`` with ``0 < k_p < ω < k_c``
    (ω = √(g / z_c)), integrated as an offset δ of the planned CoM: a ZMP ahead of
    its desired place moves the CoM target towards it (which pulls the ZMP back), and
    the CoM error term keeps δ from running away. ĉ is the observer's CoM estimate
    (FK of the encoders fused with the FSR ZMP; the model alone when the sensors are
    unusable, so the CoM term vanishes); p the FSR ZMP, and without one the ZMP term
    is left out. k_c is ``balance.com_feedback_gain`` · ω. δ leaks away over ``balance.feedback_leak_s``
    and is bounded by ``balance.feedback_max_offset_m``.

    Args:
        balance: the gains (``balance`` section).
        omega: ω [1/s].
        dt: control period [s].

    """

    def __init__(self, balance: BalanceParams, omega: float, dt: float) -> None:
        self.balance = balance
        self.dt = dt
        self.com_gain = balance.com_feedback_gain * omega  # k_c [1/s]
        self.zmp_gain = balance.zmp_feedback_gain * omega  # k_p [1/s]
        self.offset = np.zeros(2)  # δ, the state [m]

    def reset(self) -> None:
        self.offset = np.zeros(2)

    def step(self, inputs: FeedbackInputs) -> np.ndarray:
        """δ after this tick (2,) [m]."""
        b = self.balance
        if b.zmp_feedback_gain <= 0.0:
            return self.offset
        # per axis in scalars (the same operations as on (2,) arrays, without NumPy's per-call
        # cost), in the order of omnikick.kick.control.control_tick
        ex, ey = np.asarray(inputs.com_estimate, dtype=float).tolist()
        px, py = np.asarray(inputs.com_planned, dtype=float).tolist()
        dx, dy = self.offset.tolist()
        rx, ry = self.com_gain * (px - ex) * b.com_feedback_x_fraction, self.com_gain * (py - ey)
        # forget old corrections: a biased sensor cannot wind δ up
        rx, ry = rx - dx / b.feedback_leak_s, ry - dy / b.feedback_leak_s
        if inputs.zmp_measured is not None:
            mx, my = np.asarray(inputs.zmp_measured, dtype=float).tolist()
            zx, zy = np.asarray(inputs.zmp_desired, dtype=float).tolist()
            rx, ry = rx + self.zmp_gain * (mx - zx) * b.zmp_feedback_x_fraction, ry + self.zmp_gain * (my - zy)
        dt, bound = self.dt, b.feedback_max_offset_m
        self.offset = np.array([np_clip(dx + dt * rx, -bound, bound), np_clip(dy + dt * ry, -bound, bound)])
        return self.offset


class CapturePointFeedback:
    """Offset (2,) [m] of the CoM target against the capture-point error (``balance.dcm_feedback_x/_y``).

    The divergent component of motion ``ξ = c + ċ / ω`` of the observer's estimate
    (FK of the encoders fused with the FSR ZMP) is compared with the plan's; a
    capture point ahead of the plan (a push forwards) moves the CoM target back by
    ``K`` times the part of ``ξ̂ − ξ_plan`` beyond ``balance.dcm_deadband_m`` (the kick's
    own motion leaves errors up to about 2 cm), which tilts the support ankle's servo target
    against the fall and so puts the ZMP where the capture point needs it (the ankle strategy).
    Bounded by ``balance.feedback_max_offset_m``; zero when the sensors are unusable. No state.
    """

    def __init__(self, balance: BalanceParams, omega: float) -> None:
        self.balance = balance
        self.omega = omega

    @property
    def active(self) -> bool:
        return self.balance.dcm_feedback_x > 0.0 or self.balance.dcm_feedback_y > 0.0

    def step(self, planned_state: np.ndarray, estimated_state: np.ndarray, sensors_usable: bool) -> np.ndarray:
        """The offset for the plan's and the observer's ``[c, ċ, c̈]`` (3, 2)."""
        b = self.balance
        if not self.active or not sensors_usable:
            return np.zeros(2)
        omega = self.omega
        est = estimated_state
        error = (est[0] + est[1] / omega) - (planned_state[0] + planned_state[1] / omega)
        excess = np.sign(error) * np.maximum(np.abs(error) - b.dcm_deadband_m, 0.0)
        offset = -np.array([b.dcm_feedback_x, b.dcm_feedback_y]) * excess
        return np.clip(offset, -b.feedback_max_offset_m, b.feedback_max_offset_m)
