"""The MuJoCo simulator adapter: model generation from the robot table, sensors, ground truth, ball."""

from omnikick.sim.ball import BALL_ROLLING_FRICTION_M, measure_rolling_deceleration
from omnikick.sim.mjcf import build_mjcf, build_model
from omnikick.sim.simulation import GroundTruth, Simulation, StandResult, run_stand

__all__ = [
    "BALL_ROLLING_FRICTION_M",
    "GroundTruth",
    "Simulation",
    "StandResult",
    "build_mjcf",
    "build_model",
    "measure_rolling_deceleration",
    "run_stand",
]
