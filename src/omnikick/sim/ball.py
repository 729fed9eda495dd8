"""The SPL ball and the calibration of its free-rolling deceleration (DESIGN §4).

The ball is the SPL foam ball: a sphere of radius 0.05 m and mass 0.044 kg,
modelled as a solid sphere (I = 2/5 m r²). Its contact with the floor has
``condim=6``, so MuJoCo adds a rolling-friction constraint: a torque opposing
rolling, bounded by ``μ_roll · N`` [N·m] with ``μ_roll`` [m] the third friction
coefficient. For a ball rolling without slipping this gives a constant deceleration

    a = μ_roll · g · m r / (I + m r²) = μ_roll · g / (1.4 r)        [m/s²]

so ``μ_roll ≈ 1.4 r a / g``. :data:`BALL_ROLLING_FRICTION_M` was calibrated by
:func:`calibrate_rolling_friction` so that the measured deceleration is the
0.35 m/s² that B-Human's ball model uses for the SPL carpet.

Measured with MuJoCo 4.0.1, physics dt 2 ms, launch spin ω = v/r, linear fit of the
speed over the rolling phase, ``BALL_ROLLING_FRICTION_M = 0.0024973`` (the closed form
gives 0.0024975 m): 0.3500 m/s² at a launch speed of 0.5, 1, 2 and 4 m/s, residuals of
the linear fit below 4 mm/s — a constant deceleration, as Coulomb rolling resistance
should give. This needs MuJoCo's elliptic friction cone (:data:`omnikick.sim.mjcf.IMPRATIO`):
with the default pyramidal cone the same coefficient gave a drag roughly proportional to
speed (0.13 m/s² at 0.5 m/s, 0.31 m/s² at 4 m/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from omnikick.errors import ParameterError
from omnikick.kick.planner import BALL_RADIUS_M  # the SPL ball's radius, defined once (the planner's)
from omnikick.robot.nao import nao_h25

BALL_MASS_KG = 0.044
#: Free-rolling deceleration the ball is calibrated to [m/s²] (B-Human, SPL carpet).
TARGET_ROLLING_DECELERATION_MPS2 = 0.35
#: Rolling-friction coefficient of the ball–floor contact [m], from :func:`calibrate_rolling_friction`.
BALL_ROLLING_FRICTION_M = 0.0024973
#: Torsional (spinning) friction of the ball [m]; small, the ball barely spins about the vertical.
BALL_TORSIONAL_FRICTION_M = 0.001


@dataclass(frozen=True)
class RollingMeasurement:
    """One free-rolling run: the fitted deceleration and the samples it came from.

    Attributes:
        deceleration_mps2: minus the slope of the linear fit of speed against time [m/s²].
        times_s: sample times of the fitted rolling phase, shape (n,) [s].
        speeds_mps: ball speed at those times, shape (n,) [m/s].

    """

    deceleration_mps2: float
    times_s: np.ndarray
    speeds_mps: np.ndarray


def roll_ball(speed_mps: float = 1.0, rolling_friction_m: float = BALL_ROLLING_FRICTION_M,
              physics_dt_s: float = 0.002, min_speed_mps: float = 0.1,
              max_time_s: float = 20.0) -> RollingMeasurement:
    """Launch the ball rolling (v = ω r, no slip) on an empty floor and fit its deceleration.

    The ball starts at rest on the floor plane; after a short settling of 0.1 s it is
    given forward speed ``speed_mps`` along x and the matching spin about y. Samples
    are kept while the speed is above ``min_speed_mps`` (the rolling phase); the
    deceleration is minus the slope of a least-squares line through them.
    """
    if speed_mps <= min_speed_mps:
        raise ParameterError(f"launch speed {speed_mps} m/s must exceed min_speed_mps {min_speed_mps} m/s")
    # Imported here: mjcf.py imports this module's constants (one-way at import time).
    from omnikick.sim.mjcf import build_model

    model = build_model(None, ball_xy=(0.0, 0.0), physics_dt_s=physics_dt_s,
                        ball_rolling_friction_m=rolling_friction_m)
    data = mujoco.MjData(model)
    ball = model.body("ball")
    dof = int(model.jnt_dofadr[model.body_jntadr[ball.id]])
    mujoco.mj_forward(model, data)
    for _ in range(int(round(0.1 / physics_dt_s))):
        mujoco.mj_step(model, data)
    data.qvel[dof:dof + 6] = 0.0
    data.qvel[dof] = speed_mps                      # linear velocity x
    data.qvel[dof + 4] = speed_mps / BALL_RADIUS_M  # angular velocity about y: rolls towards +x
    t0 = data.time
    times: list[float] = []
    speeds: list[float] = []
    for _ in range(int(round(max_time_s / physics_dt_s))):
        mujoco.mj_step(model, data)
        v = float(np.hypot(data.qvel[dof], data.qvel[dof + 1]))
        if v < min_speed_mps:
            break
        times.append(data.time - t0)
        speeds.append(v)
    t = np.asarray(times)
    v_arr = np.asarray(speeds)
    if t.size < 10:
        raise ParameterError(f"the ball stopped after {t.size} samples; launch faster than {speed_mps} m/s")
    # Skip the first 50 ms: the launch is a velocity jump the contact settles from.
    keep = t > 0.05
    slope = float(np.polyfit(t[keep], v_arr[keep], 1)[0])
    return RollingMeasurement(-slope, t[keep], v_arr[keep])


def measure_rolling_deceleration(speed_mps: float = 1.0, rolling_friction_m: float = BALL_ROLLING_FRICTION_M,
                                 physics_dt_s: float = 0.002) -> float:
    """Free-rolling deceleration of the ball [m/s²]; see :func:`roll_ball`."""
    return roll_ball(speed_mps, rolling_friction_m, physics_dt_s).deceleration_mps2


def calibrate_rolling_friction(target_mps2: float = TARGET_ROLLING_DECELERATION_MPS2,
                               speed_mps: float = 1.0, physics_dt_s: float = 0.002,
                               iterations: int = 4) -> float:
    """Rolling-friction coefficient [m] that gives ``target_mps2``, by secant steps from the closed form.

    The start is ``μ = 1.4 r a / g`` (module docstring); the measured deceleration
    is nearly linear in μ, so a few secant steps converge.
    """
    g = nao_h25().gravity_mps2  # the ball-only world uses the robot table's gravity too
    mu0 = 1.4 * BALL_RADIUS_M * target_mps2 / g
    mu1 = 1.05 * mu0
    a0 = measure_rolling_deceleration(speed_mps, mu0, physics_dt_s) - target_mps2
    for _ in range(iterations):
        a1 = measure_rolling_deceleration(speed_mps, mu1, physics_dt_s) - target_mps2
        if a1 == a0:
            break
        mu0, mu1, a0 = mu1, mu1 - a1 * (mu1 - mu0) / (a1 - a0), a1
    return mu1
