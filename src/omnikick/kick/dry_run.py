"""The planning dry run: the plan executed open loop on the model, tick by tick (DESIGN §3.2, §3.3).

Per tick: the preview controller on the reference, the torso yaw that lets both legs share
one HipYawPitch angle (:meth:`omnikick.kick.stages.placement.ComPlacement.torso_yaw`), CoM
placement and IK, the limits, and the link CoMs in G. From the links' motion the dry run
predicts the whole-body ZMP's deviation from the cart-table ZMP, which the plan's reference
is corrected by (``balance.multibody_compensation``), and the torso yaw of every tick.

:func:`dry_run_loop` runs the tick loop as one compiled kernel with the same kernels and the
same arithmetic as :meth:`DryRun.stepwise`, which stays as its readable version (and runs where the
kernel does not apply: the two-link CoM method, a reference that is not finite, arms or head
that leave their posture). The inputs that do not depend on the loop's state (kick-foot targets,
the preview's feedforward terms) are computed before, by the same Python code.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from scipy.signal import bilinear, lfilter, lfilter_zi, medfilt

from omnikick._jit import jit
from omnikick.balance.preview import PreviewController, PreviewGains, advance_state
from omnikick.kick.model import LegModel
from omnikick.kick.parameters import BalanceParams
from omnikick.kick.phases import Phase
from omnikick.kick.planner import KickPlan, StandGeometry, torso_yaw
from omnikick.kick.references import finite_reference
from omnikick.kick.stages.limits import JointLimits
from omnikick.kick.stages.measurement import SIDE_CODE
from omnikick.kick.stages.placement import ComPlacement, PlacementInputs
from omnikick.kinematics import tick
from omnikick.kinematics.forward import Kinematics

Targets = list[tuple[Phase, np.ndarray, float]]  # per tick: phase, kick-sole position (3,) in G [m], its yaw [rad]


@functools.lru_cache(maxsize=16)
def _servo_filter(omega: float, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The servo lag's discrete filter (``b``, ``a``) and its unit-step initial state (see :meth:`DryRun.servo_lag`)."""
    b, a = bilinear([omega * omega], [1.0, 2.0 * omega, omega * omega], fs=1.0 / dt)
    return b, a, lfilter_zi(b, a)


class DryRun:
    """The dry run of a plan on the model.

    Args:
        kin: forward kinematics of the controller's model.
        model: the legs' tables.
        placement: the CoM placement stage, configured for the plan.
        limits: the joint limits.
        gains: the preview's gains.
        balance: the ``balance`` parameters (CoM height, servo bandwidth).
        stand: the stand pose in G and its joints ``stand_q`` (26,).

    """

    def __init__(self, kin: Kinematics, model: LegModel, placement: ComPlacement, limits: JointLimits,
                 gains: PreviewGains, balance: BalanceParams, stand: tuple[StandGeometry, np.ndarray]) -> None:
        self.kin = kin
        self.model = model
        self.placement = placement
        self.limits = limits
        self.gains = gains
        self.balance = balance
        self.stand, self.stand_q = stand

    def run(self, plan: KickPlan, zref: np.ndarray, targets: Targets, dt: float,
            gravity_mps2: float) -> tuple[np.ndarray, np.ndarray]:
        """Whole-body ZMP deviation (n, 2) [m] and torso yaw (n,) [rad] of the n = ``len(targets)`` ticks.

        The deviation is the whole-body ZMP minus the cart-table ZMP; the whole-body ZMP of the
        link CoMs is ``p = Σ m_i (x_i (z̈_i + g) − z_i ẍ_i) / Σ m_i (z̈_i + g)`` (rotational
        inertia neglected), accelerations by central differences.
        """
        g, n = gravity_mps2, len(targets)
        # point masses: each leg link, and the torso with head and arms as one rigid body
        leg_links = np.concatenate([self.kin.leg_indices("left"), self.kin.leg_indices("right")]) + 1
        m_legs = self.kin.mass[leg_links]
        m_upper = self.kin.total_mass_kg - float(m_legs.sum())
        links = np.zeros((n, len(leg_links) + 1, 3))
        psi = np.zeros(n)
        if not self.compiled(plan, zref, targets, m_upper, (links, psi)):
            self.stepwise(zref, targets, m_upper, (links, psi))
        links = self.servo_lag(links, dt)
        acc = np.zeros_like(links)
        acc[1:-1] = (links[2:] - 2.0 * links[1:-1] + links[:-2]) / (dt * dt)
        m = np.append(m_legs, m_upper)
        weight = m[None, :] * (acc[:, :, 2] + g)  # (n, links)
        p = np.einsum("nl,nld->nd", weight, links[:, :, :2]) - np.einsum(
            "nl,nl,nld->nd", m[None, :] * np.ones_like(weight), links[:, :, 2], acc[:, :, :2])
        p /= weight.sum(axis=1)[:, None]
        com = np.einsum("l,nld->nd", m, links) / m.sum()
        com_acc = np.einsum("l,nld->nd", m, acc) / m.sum()
        cart = com[:, :2] - (self.balance.com_height_m / g) * com_acc[:, :2]
        deviation = p - cart
        deviation[0] = deviation[-1] = 0.0
        # Single-tick spikes (an IK branch or a clamp switching) are no motion the servos
        # could follow: a running median removes them, a Hann window smooths over ~50 ms,
        # and the correction is bounded so that a bad prediction cannot throw the CoM.
        despiked = medfilt(deviation, kernel_size=(7, 1))
        kernel = np.hanning(7)
        kernel /= kernel.sum()
        smooth = np.column_stack([np.convolve(despiked[:, i], kernel, mode="same") for i in range(2)])
        bound = self.balance.feedback_max_offset_m
        return np.clip(smooth, -bound, bound), psi

    def servo_lag(self, links: np.ndarray, dt: float) -> np.ndarray:
        """Link positions (n, links, 3) as the servos would follow them: a critically damped lag.

        Position servos follow their commands through a second-order response of natural
        frequency ω = ``balance.servo_bandwidth_radps`` (0 = no lag): ``ẍ = ω² (u − x) − 2 ω ẋ``,
        discretized with the bilinear transform and run forwards in time from rest at the
        first sample. The whole-body ZMP of the followed motion is smoother and later than
        that of the commands, which jump wherever a speed limit starts or stops clamping.
        """
        omega = self.balance.servo_bandwidth_radps
        if omega <= 0.0 or len(links) < 3:
            return links
        b, a, zi0 = _servo_filter(float(omega), float(dt))
        flat = links.reshape(len(links), -1)
        zi = zi0[:, None] * flat[0][None, :]
        out, _ = lfilter(b, a, flat, axis=0, zi=zi)
        return np.asarray(out).reshape(links.shape)

    def compiled(self, plan: KickPlan, zref: np.ndarray, targets: Targets, upper_mass: float,
                 out: tuple[np.ndarray, np.ndarray]) -> bool:
        """The tick loop in one kernel (:func:`dry_run_loop`) into ``out`` (links, psi); False if it cannot.

        It covers a finite reference with the exact CoM method while the arms and head hold
        their posture; otherwise :meth:`stepwise` runs (the same arithmetic).
        """
        if not finite_reference(zref) or not self.placement.exact:
            return False
        links, psi = out
        n = len(targets)
        m = self.model
        preview = PreviewController(self.gains, (self.stand.torso_xyz + self.stand.com_in_torso)[:2])
        n_prev = self.gains.n_preview
        advances = np.array([k + 1 < len(zref) for k in range(n)])
        feedforward = np.zeros((n, 2))
        for k in np.flatnonzero(advances):
            feedforward[k] = preview.feedforward(zref[k + 1: k + 1 + n_prev])
        soles = np.array([np.asarray(target[1], dtype=float) for target in targets]).reshape(n, 3)
        yaws = np.array([float(target[2]) for target in targets])
        q = self.stand_q.copy()
        gains = self.gains
        run = PreviewRun(feedforward, advances, gains.A, gains.b, gains.K, preview.state)
        stance = tick.Stance(self.stand.sole_xyz[plan.support_side], True, self.placement.com_iterations,
                             SIDE_CODE[plan.kick_side])
        posture = DryPosture(q, np.asarray(self.stand.com_in_torso, dtype=float), self.stand.torso_xyz.copy(),
                             self.kin.upper_body_moment(q), upper_mass)
        return bool(dry_run_loop(run, (soles, yaws), stance, posture, m.packed, (psi, links)))

    def stepwise(self, zref: np.ndarray, targets: Targets, upper_mass: float,
                 out: tuple[np.ndarray, np.ndarray]) -> None:
        """The tick loop in Python, one kernel call per step, into ``out`` (links, psi)."""
        links, psi = out
        m = self.model
        preview = PreviewController(self.gains, (self.stand.torso_xyz + self.stand.com_in_torso)[:2])
        # checked once here rather than every slice (a non-finite reference raises in preview.step)
        advance = preview.advance_checked if finite_reference(zref) else preview.step
        q, c_t = self.stand_q.copy(), self.stand.com_in_torso
        torso = self.stand.torso_xyz.copy()
        for k, (_, sole, yaw) in enumerate(targets):
            if k + 1 < len(zref):
                advance(zref[k + 1: k + 1 + self.gains.n_preview])
            psi[k] = self.placement.torso_yaw(torso, sole, yaw, psi[k - 1] if k else torso_yaw(yaw))
            q_new, torso, _ = self.placement.step(PlacementInputs(preview.com_xy, sole, yaw, q, c_t, psi[k]))
            q = self.limits.limited(q_new, q)
            c_t = np.empty(3)  # FK of q: the link CoMs in G and the CoM in the torso frame, one kernel call
            tick.dry_run_links(q, torso, float(psi[k]), (self.kin.upper_body_moment(q), upper_mass), m.packed,
                               links[k], c_t)


class PreviewRun(NamedTuple):
    """The preview's part of :func:`dry_run_loop`: per tick the feedforward (n, 2) where ``advances`` (n,), its gains."""

    feedforward: np.ndarray
    advances: np.ndarray
    a: np.ndarray  # A (3, 3)
    b: np.ndarray  # b (3,)
    gain: np.ndarray  # K (3,)
    x: np.ndarray  # the state (3, 2), advanced in place


class DryPosture(NamedTuple):
    """The dry run's joints (26,), their CoM in the torso frame (3,) and torso position (3,), carried from tick to tick.

    ``upper_moment`` (3,) [kg m] and ``upper_mass`` [kg]: the arms', head's and torso's, while they hold their posture.
    """

    q: np.ndarray
    com_in_torso: np.ndarray
    torso: np.ndarray
    upper_moment: np.ndarray
    upper_mass: float


@jit
def _torso_yaw(kick_yaw: float, guess: float, kick_sole: np.ndarray, sup_sole: np.ndarray, torso: np.ndarray,
               kick: int, model: np.ndarray) -> float:
    """:meth:`omnikick.kick.stages.placement.ComPlacement.torso_yaw`, the same secant iterations."""
    if abs(kick_yaw) < 1e-9:
        return 0.0
    half = 0.5 * kick_yaw  # omnikick.kick.planner.torso_yaw
    x0, x1 = guess, guess + 0.02
    f0 = tick.hip_yaw_pitch_mismatch(x0, kick_yaw, kick_sole, sup_sole, torso, kick, model)
    f1 = tick.hip_yaw_pitch_mismatch(x1, kick_yaw, kick_sole, sup_sole, torso, kick, model)
    for _ in range(4):
        if abs(f1) < 1e-6 or abs(f1 - f0) < 1e-12:
            break
        x0, x1 = x1, x1 - f1 * (x1 - x0) / (f1 - f0)
        f0 = f1
        f1 = tick.hip_yaw_pitch_mismatch(x1, kick_yaw, kick_sole, sup_sole, torso, kick, model)
    return x1 if abs(x1 - half) < abs(kick_yaw) else half


@jit
def dry_run_loop(preview: PreviewRun, targets: tuple[np.ndarray, np.ndarray], stance: tick.Stance,
                 posture: DryPosture, model: np.ndarray, out: tuple[np.ndarray, np.ndarray]) -> bool:
    """The dry run's ticks 0..n−1 into ``out``: torso yaw ``psi`` (n,) and ``links`` (n, 13, 3).

    Per tick k: the preview state advances with ``feedforward[k]`` where ``advances[k]``; the kick
    sole ``soles[k]`` at yaw ``yaws[k]`` (``targets``); the posture's joints, their CoM and the
    torso position carry from tick to tick (the torso's height stays). Returns False, with the
    outputs incomplete, as soon as an arm or head joint leaves the posture whose moment
    ``posture.upper_moment`` is.
    """
    feedforward, advances, a, b, gain, x = preview
    soles, yaws = targets
    sup_sole, _, iterations, kick = stance
    q, com_in_torso, torso, upper_moment, upper_mass = posture
    psi, links = out
    m = model[0]
    upper_joints = m.upper_joints
    z = torso[2]
    n = psi.shape[0]
    held = np.empty(upper_joints.shape[0])
    for i in range(upper_joints.shape[0]):
        held[i] = q[upper_joints[i]]
    u = np.empty(2)
    com_xy = np.empty(2)
    q_new = np.empty_like(q)
    c_t = com_in_torso.copy()
    for tk in range(n):
        if advances[tk]:
            advance_state(a, b, gain, feedforward[tk], x, u)
        guess = psi[tk - 1] if tk else 0.5 * yaws[tk]
        psi[tk] = _torso_yaw(yaws[tk], guess, soles[tk], sup_sole, torso, kick, model)
        com_xy[0] = x[0, 0]
        com_xy[1] = x[0, 1]
        new_torso = np.empty(3)
        new_torso[0] = 0.0
        new_torso[1] = 0.0
        new_torso[2] = z
        tick.whole_body(tick.SoleTargets(psi[tk], yaws[tk], com_xy, soles[tk]),
                        tick.Warmstart(q, c_t, upper_moment), tick.Stance(sup_sole, True, iterations, kick),
                        model, new_torso, q_new)
        torso = new_torso
        tick.limit(q_new, q, m.max_step, m.lower, m.upper, m.hyp_left, m.hyp_right)
        for i in range(q.shape[0]):
            q[i] = q_new[i]
        for i in range(upper_joints.shape[0]):
            if not q[upper_joints[i]] == held[i]:
                return False
        tick.dry_run_links(q, torso, psi[tk], (upper_moment, upper_mass), model, links[tk], c_t)
    return True
