"""CoM placement and leg IK: the joints that put the CoM at its target with the kick sole at its target.

The torso stays upright at the stand height; its horizontal position puts the CoM at the
target, by the paper's two-link model of the support leg (``balance.com_method = "two-link"``,
paper §4) or exactly, from forward kinematics and the mass table (``"exact"``, DESIGN §3.3).
Then analytic IK of the kick leg (which sets the shared HipYawPitch) and of the support leg
(HipYawPitch fixed): :func:`omnikick.kinematics.tick.whole_body`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from omnikick.errors import ParameterError
from omnikick.kick.model import LegModel
from omnikick.kick.planner import KickPlan, StandGeometry, torso_yaw
from omnikick.kick.stages.measurement import SIDE_CODE
from omnikick.kinematics import tick
from omnikick.kinematics.com_ik import TwoLinkModel
from omnikick.kinematics.forward import Kinematics, leg_angles


class PlacementInputs(NamedTuple):
    """One tick's targets (G) and the previous command that warm-starts the exact method."""

    com_target: np.ndarray  # (2,) [m]
    kick_sole: np.ndarray  # (3,) [m]
    kick_yaw: float  # [rad]
    q_prev: np.ndarray  # (26,) [rad]
    com_prev_in_torso: np.ndarray  # (3,) [m]: the CoM of q_prev in the torso frame
    psi: float  # torso yaw in G [rad]


class Placement(NamedTuple):
    """Joints (26,) [rad] and torso position in G (3,) [m]; whether both legs reached their targets."""

    q: np.ndarray
    torso: np.ndarray
    reachable: bool


class ComPlacement:
    """The CoM placement stage (exact or two-link) with both legs' IK.

    Args:
        kin: forward kinematics of the controller's model.
        model: the legs' tables.
        stand: the stand pose in G.
        stand_q: the stand pose's joints (26,).
        com_iterations: torso corrections per tick of the exact method.

    Call :meth:`configure` with each plan.
    """

    def __init__(self, kin: Kinematics, model: LegModel, stand: StandGeometry, stand_q: np.ndarray,
                 com_iterations: int) -> None:
        self.kin = kin
        self.model = model
        self.stand = stand
        self.stand_q = stand_q
        self.com_iterations = com_iterations
        self.plan: KickPlan | None = None
        self.two_link: TwoLinkModel | None = None  # the paper's model of the support leg, if that method is on
        self._no_upper = np.zeros(3)  # stands in for the arms' moment where the kernel does not use it

    def configure(self, plan: KickPlan, com_method: str) -> None:
        """Place for ``plan`` from now on, by ``com_method`` (``balance.com_method``)."""
        self.plan = plan
        self.two_link = None
        if com_method == "two-link":  # measured at the stand pose
            support = plan.support_side
            _, ankle = self.kin.ankle_in_torso(support, leg_angles(self.stand_q, support))
            self.two_link = TwoLinkModel.from_pose(ankle, self.kin.hip_in_torso(support), self.stand.com_in_torso)

    @property
    def exact(self) -> bool:
        return self.two_link is None

    def _plan(self) -> KickPlan:
        if self.plan is None:
            raise ParameterError("no kick planned: call start() first")
        return self.plan

    def step(self, inputs: PlacementInputs) -> Placement:
        """The joints and torso position putting the CoM at ``inputs.com_target``."""
        plan, m = self._plan(), self.model
        z = self.stand.torso_xyz[2]
        sup_sole = self.stand.sole_xyz[plan.support_side]
        com_target = inputs.com_target
        if self.two_link is not None:
            ankle_g = sup_sole + np.array([0.0, 0.0, m.foot_height_m])
            com_rel = np.array([com_target[0] - ankle_g[0], com_target[1] - ankle_g[1],
                                self.stand.torso_xyz[2] + self.stand.com_in_torso[2] - ankle_g[2]])
            hip_xy = ankle_g[:2] + self.two_link.hip_for_com(com_rel)
            torso = np.array([*(hip_xy - self.kin.hip_in_torso(plan.support_side)[:2]), z])
            exact, iterations = False, 1
        else:
            torso = np.array([0.0, 0.0, z])
            exact, iterations = True, self.com_iterations
        upper = self.kin.upper_body_moment(inputs.q_prev) if iterations > 1 else self._no_upper
        q = np.empty_like(m.lower)
        target = tick.SoleTargets(float(inputs.psi), float(inputs.kick_yaw), np.asarray(com_target, dtype=float),
                                  np.asarray(inputs.kick_sole, dtype=float))
        previous = tick.Warmstart(np.asarray(inputs.q_prev, dtype=float),
                                  np.asarray(inputs.com_prev_in_torso, dtype=float), upper)
        stance = tick.Stance(sup_sole, exact, iterations, SIDE_CODE[plan.kick_side])
        reachable = tick.whole_body(target, previous, stance, m.packed, torso, q)
        return Placement(q, torso, bool(reachable))

    def torso_yaw(self, torso: np.ndarray, kick_sole: np.ndarray, kick_yaw: float, guess: float) -> float:
        """Torso yaw ψ [rad] at which the free IK of both legs asks for the same HipYawPitch.

        Secant iterations on f(ψ) = q0_kick(ψ) − q0_support(ψ), started at ``guess``
        (about half the kick foot's yaw, :func:`omnikick.kick.planner.torso_yaw`).
        """
        if abs(kick_yaw) < 1e-9:
            return 0.0
        plan, m = self._plan(), self.model
        sup_sole = self.stand.sole_xyz[plan.support_side]
        kick = SIDE_CODE[plan.kick_side]
        kick_sole = np.asarray(kick_sole, dtype=float)
        torso = np.asarray(torso, dtype=float)

        def f(psi: float) -> float:  # both legs' free IK at torso yaw psi (tick.hip_yaw_pitch_mismatch)
            return float(tick.hip_yaw_pitch_mismatch(float(psi), float(kick_yaw), kick_sole, sup_sole, torso, kick,
                                                     m.packed))

        x0, x1 = guess, guess + 0.02
        f0, f1 = f(x0), f(x1)
        for _ in range(4):
            if abs(f1) < 1e-6 or abs(f1 - f0) < 1e-12:
                break
            x0, x1 = x1, x1 - f1 * (x1 - x0) / (f1 - f0)
            f0, f1 = f1, f(x1)
        return x1 if abs(x1 - torso_yaw(kick_yaw)) < abs(kick_yaw) else torso_yaw(kick_yaw)


class Posture:
    """The command's joints (26,) [rad], the arms' and head's moment (3,) [kg m] and the CoM in the torso frame (3,) [m].

    What the next tick's placement warm-starts from and the measurement takes the arms' share from.
    """

    def __init__(self, kin: Kinematics, model: LegModel, q: np.ndarray) -> None:
        self.kin = kin
        self.model = model
        self.q = q
        self.upper_moment = np.zeros(3)
        self.com_in_torso = np.zeros(3)
        self.set(q)

    def set(self, q: np.ndarray) -> None:
        """Take ``q`` as the command, with its moment and CoM (:func:`omnikick.kinematics.tick.command_com`)."""
        m = self.model
        self.q = q
        self.upper_moment = self.kin.upper_body_moment(q)
        out = np.empty(3)
        tick.command_com(np.asarray(q, dtype=float), self.upper_moment, m.packed, out)
        self.com_in_torso = out
