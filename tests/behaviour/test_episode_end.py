"""The end of an episode: the robot's hold stops once it stands still, a rolling ball is finished alone.

The reference is the episode simulated the old way, robot and ball together until the ball
stops (an ``on_tick`` callback keeps the robot in the simulation to the end): the ball must
end at the same place and the robot's outcome must be the same.
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from omnikick.kick.planner import KickRequest
from omnikick.runs.episode import STAND_AFTER_S, STILL_MARGIN_M, run_kick
from omnikick.sim.ball import BallRollout
from omnikick.sim.simulation import Simulation


@pytest.mark.parametrize("direction", [0.0, 90.0, 180.0])
def test_ball_finished_alone_ends_where_it_ends_with_the_robot(direction: float) -> None:
    """The short hold and the ball-only roll change where the ball stops by less than a micrometre."""
    fast = run_kick(KickRequest(direction)).metrics
    full = run_kick(KickRequest(direction), on_tick=lambda sim: None).metrics  # the robot kept to the end
    assert fast["fell"] is False and full["fell"] is False
    assert fast["hold_s"] < 1.0 < STAND_AFTER_S <= full["hold_s"]  # the hold ended early
    assert abs(fast["ball_distance_m"] - full["ball_distance_m"]) < 1e-6
    assert abs(fast["ball_direction_deg"] - full["ball_direction_deg"]) < 1e-4
    for key in ("zmp_error_max_m", "kick_duration_s", "foot_speed_at_contact_mps", "ground_strike"):
        assert fast[key] == full[key]
    assert fast["energy_j"] <= full["energy_j"]  # a shorter hold, less servo work


def test_ball_rollout_rolls_as_in_the_full_model() -> None:
    """A ball launched across the floor away from the robot: the ball-only model follows the full model's path."""
    sim = Simulation(ball_xy=(0.6, 0.2))
    sim.reset()
    ball_v = sim.model.jnt_dofadr[sim.model.body_jntadr[sim.model.body("ball").id]]
    sim.data.qvel[ball_v:ball_v + 6] = (1.2, 0.5, 0.0, -0.5 / 0.05, 1.2 / 0.05, 0.0)  # rolling, no slip
    for _ in range(5):
        sim.step()
    rollout = BallRollout(sim.model, sim.data, sim.substeps)
    for _ in range(150):
        sim.step()
        rollout.step()
    assert sim.ball_speed_mps() > 0.3  # still rolling: a path, not a resting point, is compared
    np.testing.assert_allclose(rollout.position_m(), sim.ball_position(), atol=1e-9)
    assert abs(rollout.speed_mps() - sim.ball_speed_mps()) < 1e-9


def test_still_robot_is_in_static_equilibrium() -> None:
    """The standing robot's CoM lies well inside its floor contacts; off its feet it has no support."""
    sim = Simulation(ball_xy=None)
    sim.reset()
    for _ in range(30):
        sim.step()
    assert sim.robot_speed_max() < 0.01
    assert sim.support_margin_m() > 3 * STILL_MARGIN_M  # a few centimetres inside the two soles
    root_z = sim.model.jnt_qposadr[sim.model.joint("root").id] + 2
    sim.data.qpos[root_z] += 0.5  # lifted: no floor contact
    sim.data.qvel[:] = 0.0
    mujoco.mj_forward(sim.model, sim.data)
    assert sim.support_margin_m() == float("-inf")
