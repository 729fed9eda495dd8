"""The support ankle's offsets in the command sent: ZMP control and gyro damping."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from omnikick.kick.parameters import BalanceParams
from omnikick.kick.phases import Phase, PhaseTimeline, smoothstep
from omnikick.kick.stages.limits import JointLimits
from omnikick.kinematics.kernels import np_clip
from omnikick.robot.nao import JOINT_INDEX, RobotModel, Side, mirror_side
from omnikick.robot.servos import ServoProfile

ANKLES = {side: (JOINT_INDEX[f"{side[0].upper()}AnklePitch"], JOINT_INDEX[f"{side[0].upper()}AnkleRoll"])
          for side in ("left", "right")}
#: The phases after the strike, in which the support ankle's roll damping is ``balance.gyro_damping_roll_after_s``.
AFTER_STRIKE = frozenset({Phase.RETURN, Phase.PUT_DOWN, Phase.SHIFT_BACK, Phase.STAND})
#: The phases with both feet on the floor after the kick, in which the kick ankle's roll is damped too.
BOTH_FEET_DOWN = frozenset({Phase.SHIFT_BACK, Phase.STAND})
HIP_PITCH = {side: JOINT_INDEX[f"{side[0].upper()}HipPitch"] for side in ("left", "right")}


class RollShares(NamedTuple):
    """How far each ankle's roll damping has gone to its after-strike gain [0..1] (:func:`roll_shares`)."""

    support: float  # from ``balance.gyro_damping_roll_s`` to ``..._roll_after_s``
    kick: float  # from 0 to ``balance.gyro_damping_roll_kick_nms``


#: The shares up to the strike's end: both at their first gains.
BEFORE_STRIKE = RollShares(0.0, 0.0)


def after_strike_share(phase: Phase, t_s: float, timeline: PhaseTimeline | None, blend_s: float) -> float:
    """How far the support ankle's roll gain has gone to its after-strike value at kick time ``t_s`` [0..1].

    0 up to the strike's end; over the first ``blend_s`` of the return (``foot.return_blend_s``) a
    smoothstep, since a step of the gain times the roll rate of that instant is a step of the ankle's
    command (on the ``stiff`` servos it put the ZMP 2.7 cm off at once); 1 in the phases after the return.
    """
    if phase not in AFTER_STRIKE:
        return 0.0
    if phase is not Phase.RETURN or timeline is None:
        return 1.0
    return smoothstep((t_s - timeline.start_of(Phase.RETURN)) / blend_s)


def roll_shares(phase: Phase, t_s: float, timeline: PhaseTimeline | None, blend_s: float,
                after_step: bool = False) -> RollShares:
    """Both ankles' roll-gain shares at kick time ``t_s``.

    The support ankle's is :func:`after_strike_share`. The kick ankle's is 0 until both feet are
    down; over the shift back's first ``blend_s`` a smoothstep (for the same reason), then 1; and 0
    in the stand after a push-recovery step (``after_step``), which comes without a shift back to
    blend it in: at once it cost the defaults' sideways push at the kick phase 1.72 → 1.16 N·s (measured).
    """
    if after_step or phase not in BOTH_FEET_DOWN:
        kick = 0.0
    elif phase is not Phase.SHIFT_BACK or timeline is None:
        kick = 1.0
    else:
        kick = smoothstep((t_s - timeline.start_of(Phase.SHIFT_BACK)) / blend_s)
    return RollShares(after_strike_share(phase, t_s, timeline, blend_s), kick)


def ankle_roll_stiffness(robot: RobotModel, profile: ServoProfile) -> dict[Side, float]:
    """Each ankle roll servo's stiffness k_p [N·m/rad] under ``profile``."""
    return {"left": profile.joint(robot.joint("LAnkleRoll")).kp, "right": profile.joint(robot.joint("RAnkleRoll")).kp}


class AnkleZmpControl:
    """The support ankle's pitch and roll offsets [rad] that steer the measured ZMP to the desired one.

    In single support the ZMP of the support foot is set by its ankle torque, and a
    position servo's torque by its command: an offset Δq of the ankle pitch moves the
    ZMP by about k Δq / (m g) (k the servo stiffness), some 2.6 cm per degree on the NAO.
    A ZMP ahead of the desired one (too much pressure on the toes) turns the ankle
    pitch command back, one outside of it turns the roll command in:
    ``Δq̇ = ∓ balance.ankle_zmp_gain · (p − p_des) − Δq / balance.ankle_leak_s``, bounded by
    ``balance.ankle_max_offset_rad``. Outside single support, or without an FSR ZMP, the
    offsets only leak away.
    """

    def __init__(self, balance: BalanceParams, dt: float) -> None:
        self.balance = balance
        self.dt = dt
        self.offsets = (0.0, 0.0)  # pitch, roll [rad]: the state

    def reset(self) -> None:
        self.offsets = (0.0, 0.0)

    def step(self, single_support: bool, zmp_measured: np.ndarray | None,
             zmp_desired: np.ndarray) -> tuple[float, float]:
        """The offsets after this tick."""
        gain = self.balance.ankle_zmp_gain
        a_pitch, a_roll = self.offsets
        if gain <= 0.0 and a_pitch == 0.0 and a_roll == 0.0:
            return self.offsets
        leak = self.balance.ankle_leak_s
        r_pitch, r_roll = -a_pitch / leak, -a_roll / leak
        if gain > 0.0 and single_support and zmp_measured is not None:
            r_pitch -= gain * (float(zmp_measured[0]) - float(zmp_desired[0]))
            r_roll += gain * (float(zmp_measured[1]) - float(zmp_desired[1]))
        bound = self.balance.ankle_max_offset_rad
        self.offsets = (np_clip(a_pitch + self.dt * r_pitch, -bound, bound),
                        np_clip(a_roll + self.dt * r_roll, -bound, bound))
        return self.offsets


class GyroDamping:
    """The command sent: the joint targets with the ankle offsets and the gyro damping on the support leg.

    The gyrometer's torso rates, turned into G by the torso yaw ψ, offset the
    support ankle's pitch and roll commands (``balance.gyro_damping_pitch_s``,
    ``..._roll_s``): a body rocking forwards (positive pitch rate) gets a larger ankle
    pitch command, whose servo torque tilts the shank back, and likewise for roll. A
    position servo of stiffness k so gains a damping k · gain [N m s/rad]. The
    result stays within the joint limits and the speed limits from the last command
    sent. Without a usable gyrometer (NaN from the sensor guard) there is no offset.

    The support hip's pitch command gets ``balance.gyro_damping_hip_pitch_s`` times the
    torso's pitch rate about its own y axis (the hip pitch axis when the leg's
    HipYawPitch is small), against the torso's ringing on that servo. Once both feet are
    down, the kick ankle's roll command gets ``balance.gyro_damping_roll_kick_nms`` ÷ that servo's
    stiffness (``roll_stiffness``, of the profile the engine plans for) times the same roll rate: the
    robot may rock onto either foot's outer edge there. A damping rather than a gain, since both ankles
    then act on one rocking body: a gain of 0.12 s on top of the support ankle's set the ``stiff``
    servos (204 N·m/rad) ringing at 12.5 Hz, where the ``hulks`` ones (21 N·m/rad) needed 0.3 s. No state.
    """

    def __init__(self, balance: BalanceParams, limits: JointLimits, roll_stiffness: dict[Side, float]) -> None:
        self.balance = balance
        self.limits = limits
        self.roll_stiffness = roll_stiffness  # each ankle roll servo's kp [N·m/rad]

    def step(self, q: np.ndarray, ankle_offsets: tuple[float, float], gyro_radps: np.ndarray, support: Side,
             psi: float, last_sent: np.ndarray, shares: RollShares = BEFORE_STRIKE) -> np.ndarray:
        """The command (26,) [rad] for joint targets ``q``, the torso yaw ``psi`` [rad] and the command ``last_sent``.

        ``shares``: :func:`roll_shares`, how far the support ankle's roll gain has gone from
        ``balance.gyro_damping_roll_s`` to ``balance.gyro_damping_roll_after_s``, and the kick
        ankle's from 0 to ``balance.gyro_damping_roll_kick_nms`` [0..1].
        """
        b = self.balance
        out = q.copy()
        pitch, roll = ANKLES[support]
        d_pitch, d_roll = ankle_offsets
        roll_gain = b.gyro_damping_roll_s + shares.support * (b.gyro_damping_roll_after_s - b.gyro_damping_roll_s)
        kick_side = mirror_side(support)
        kick_gain = shares.kick * b.gyro_damping_roll_kick_nms / self.roll_stiffness[kick_side]
        if b.gyro_damping_pitch_s > 0.0 or roll_gain > 0.0 or kick_gain > 0.0 or b.gyro_damping_hip_pitch_s != 0.0:
            gx, gy = float(gyro_radps[0]), float(gyro_radps[1])  # the sensor guard made it (3,), NaN if unusable
            if math.isfinite(gx) and math.isfinite(gy):
                c, s_ = math.cos(psi), math.sin(psi)
                roll_rate = c * gx - s_ * gy  # the torso's rate about G's x
                d_pitch += b.gyro_damping_pitch_s * (s_ * gx + c * gy)  # ... and about G's y
                d_roll += roll_gain * roll_rate
                out[HIP_PITCH[support]] += b.gyro_damping_hip_pitch_s * gy
                if kick_gain > 0.0:
                    out[ANKLES[kick_side][1]] += kick_gain * roll_rate
        out[pitch] += d_pitch
        out[roll] += d_roll
        self.limits.step(out, last_sent)
        return out
