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


class BallRollout:
    """The ball alone on the floor, handed the state of a simulator's ball: the end of a roll without the robot.

    Once the robot stands still and the ball has rolled clear of it, the rest of the
    roll involves only the ball and the floor. This model holds just those two, with the
    ball–floor contact pair, the ball's mass and inertia and the solver options copied
    from the full model, and starts from the full model's ball position, orientation,
    velocity and solver warm start. Stepping it costs a small fraction of stepping the
    robot too; the ball's path is the same as in the full model (the tests measure it).

    Args:
        model: the full MuJoCo model (robot, floor, ball).
        data: its state at the hand-over.
        substeps: physics steps per :meth:`step` (the control period ÷ the physics step).

    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, substeps: int) -> None:
        from omnikick.sim.mjcf import build_model  # mjcf imports this module's constants

        ball = model.body("ball").id
        q0, v0 = int(model.jnt_qposadr[model.body_jntadr[ball]]), int(model.jnt_dofadr[model.body_jntadr[ball]])
        self.model = build_model(None, ball_xy=(0.0, 0.0), physics_dt_s=float(model.opt.timestep))
        m = self.model
        own = m.body("ball").id
        m.body_mass[own] = model.body_mass[ball]
        m.body_inertia[own] = model.body_inertia[ball]
        m.body_ipos[own] = model.body_ipos[ball]
        theirs, mine = _ball_floor_pair(model), _ball_floor_pair(m)
        for name in ("pair_friction", "pair_solref", "pair_solreffriction", "pair_solimp", "pair_margin", "pair_gap"):
            getattr(m, name)[mine] = getattr(model, name)[theirs]
        for name in ("timestep", "impratio", "tolerance", "iterations", "ls_iterations", "noslip_iterations",
                     "cone", "solver", "integrator", "gravity", "disableflags", "enableflags"):
            setattr(m.opt, name, getattr(model.opt, name))
        self.data = mujoco.MjData(m)
        self._body = own
        self._q0, self._v0 = int(m.jnt_qposadr[m.body_jntadr[own]]), int(m.jnt_dofadr[m.body_jntadr[own]])
        d = self.data
        d.time = data.time
        d.qpos[self._q0:self._q0 + 7] = data.qpos[q0:q0 + 7]
        d.qvel[self._v0:self._v0 + 6] = data.qvel[v0:v0 + 6]
        d.qacc_warmstart[self._v0:self._v0 + 6] = data.qacc_warmstart[v0:v0 + 6]
        self.substeps = substeps
        mujoco.mj_forward(m, d)

    def step(self) -> None:
        """Advance one control period (``substeps`` physics steps)."""
        m, d = self.model, self.data
        for _ in range(self.substeps):
            mujoco.mj_step(m, d)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def speed_mps(self) -> float:
        """Horizontal speed of the ball [m/s]."""
        v = self.data.qvel
        return float(np.hypot(v[self._v0], v[self._v0 + 1]))

    def position_m(self) -> np.ndarray:
        """Position of the ball's centre (3,) [m], as the full simulator reports it (``xpos``: of the last step's start)."""
        return self.data.xpos[self._body].copy()


def _ball_floor_pair(model: mujoco.MjModel) -> int:
    """Index of the ball–floor contact pair of ``model``."""
    ball, floor = model.geom("ball").id, model.geom("floor").id
    for i in range(model.npair):
        if {int(model.pair_geom1[i]), int(model.pair_geom2[i])} == {ball, floor}:
            return i
    raise ParameterError("the model has no ball–floor contact pair")
