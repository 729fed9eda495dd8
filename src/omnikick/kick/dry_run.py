"""The planning dry run's tick loop as one compiled kernel (see :meth:`KickEngine._dry_run`).

:meth:`omnikick.kick.engine.KickEngine._dry_run` executes the plan open loop on the
model, tick by tick: preview controller, torso yaw (secant on the legs' HipYawPitch
mismatch), CoM placement, leg IK, limits and the link CoMs in G. :func:`dry_run_loop`
runs that loop with the same kernels and the same arithmetic, so its results are the
same bit for bit; the inputs that do not depend on the loop's state (kick-foot targets,
the preview's feedforward terms) are computed before, by the same Python code.

It covers the exact CoM method with the arms and head holding their posture (their
moment is then one constant); the engine runs its step-by-step loop otherwise.
"""

from __future__ import annotations

import numpy as np

from omnikick._jit import jit
from omnikick.balance.preview import advance_state
from omnikick.kinematics import tick


@jit
def _torso_yaw(kick_yaw: float, guess: float, kick_sole: np.ndarray, sup_sole: np.ndarray, torso: np.ndarray,
               kick: int, hip: np.ndarray, l1: float, l2: float, min_reach: float, max_reach: float,
               lower: np.ndarray, upper: np.ndarray, foot_height: float) -> float:
    """:meth:`omnikick.kick.engine.KickEngine._torso_yaw_for`, the same secant iterations."""
    if abs(kick_yaw) < 1e-9:
        return 0.0
    half = 0.5 * kick_yaw  # omnikick.kick.planner.torso_yaw
    x0, x1 = guess, guess + 0.02
    f0 = tick.hip_yaw_pitch_mismatch(x0, kick_yaw, kick_sole, sup_sole, torso, kick, hip, l1, l2, min_reach,
                                     max_reach, lower, upper, foot_height)
    f1 = tick.hip_yaw_pitch_mismatch(x1, kick_yaw, kick_sole, sup_sole, torso, kick, hip, l1, l2, min_reach,
                                     max_reach, lower, upper, foot_height)
    for _ in range(4):
        if abs(f1) < 1e-6 or abs(f1 - f0) < 1e-12:
            break
        x0, x1 = x1, x1 - f1 * (x1 - x0) / (f1 - f0)
        f0 = f1
        f1 = tick.hip_yaw_pitch_mismatch(x1, kick_yaw, kick_sole, sup_sole, torso, kick, hip, l1, l2, min_reach,
                                         max_reach, lower, upper, foot_height)
    return x1 if abs(x1 - half) < abs(kick_yaw) else half


@jit
def dry_run_loop(feedforward: np.ndarray, advances: np.ndarray, a: np.ndarray, b: np.ndarray, gain: np.ndarray,
                 x: np.ndarray, soles: np.ndarray, yaws: np.ndarray, sup_sole: np.ndarray, z: float,
                 iterations: int, kick: int, q: np.ndarray, com_in_torso: np.ndarray, torso: np.ndarray,
                 upper_joints: np.ndarray, upper_moment: np.ndarray, upper_mass: float, leg_idx: np.ndarray,
                 hip: np.ndarray, l1: float, l2: float, min_reach: float, max_reach: float, lower: np.ndarray,
                 upper: np.ndarray, foot_height: float, offsets: np.ndarray, k: np.ndarray, k2: np.ndarray,
                 leg_mass: np.ndarray, leg_com: np.ndarray, total_mass: float, max_step: np.ndarray,
                 joint_lower: np.ndarray, joint_upper: np.ndarray, hyp_left: int, hyp_right: int,
                 psi: np.ndarray, links: np.ndarray) -> bool:
    """The dry run's ticks 0..n−1 into ``psi`` (n,) and ``links`` (n, 13, 3).

    Per tick k: the preview state ``x`` (3, 2) advances with ``feedforward[k]`` where
    ``advances[k]``; the kick sole ``soles[k]`` at yaw ``yaws[k]``; ``q`` (26,),
    ``com_in_torso`` (3,) and ``torso`` (3,) carry the joints, their CoM and the torso
    position from tick to tick. Returns False, with the outputs incomplete, as soon as an
    arm or head joint (``upper_joints``) leaves the posture whose moment ``upper_moment`` is.
    """
    n = psi.shape[0]
    held = np.empty(upper_joints.shape[0])
    for i in range(upper_joints.shape[0]):
        held[i] = q[upper_joints[i]]
    u = np.empty(2)
    com_xy = np.empty(2)
    q_new = np.empty_like(q)
    pos = np.empty((2, 6, 3))
    rot = np.empty((2, 6, 3, 3))
    c_t = com_in_torso.copy()
    for tk in range(n):
        if advances[tk]:
            advance_state(a, b, gain, feedforward[tk], x, u)
        guess = psi[tk - 1] if tk else 0.5 * yaws[tk]
        psi[tk] = _torso_yaw(yaws[tk], guess, soles[tk], sup_sole, torso, kick, hip, l1, l2, min_reach,
                             max_reach, lower, upper, foot_height)
        com_xy[0] = x[0, 0]
        com_xy[1] = x[0, 1]
        new_torso = np.empty(3)
        new_torso[0] = 0.0
        new_torso[1] = 0.0
        new_torso[2] = z
        tick.whole_body(psi[tk], yaws[tk], com_xy, soles[tk], sup_sole, new_torso, True, iterations, kick, q, c_t,
                        leg_idx, hip, l1, l2, min_reach, max_reach, lower, upper, foot_height, offsets, k, k2,
                        leg_mass, leg_com, total_mass, upper_moment, pos, rot, q_new)
        torso = new_torso
        tick.limit(q_new, q, max_step, joint_lower, joint_upper, hyp_left, hyp_right)
        for i in range(q.shape[0]):
            q[i] = q_new[i]
        for i in range(upper_joints.shape[0]):
            if not q[upper_joints[i]] == held[i]:
                return False
        tick.dry_run_links(q, torso, psi[tk], leg_idx, offsets, k, k2, leg_mass, leg_com, total_mass,
                           upper_moment, upper_mass, pos, rot, links[tk], c_t)
    return True
