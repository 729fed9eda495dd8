"""Trajectories of the kick foot: the paper's two cubics joined at a via-point (§5)."""

from omnikick.trajectory.via_spline import ViaPointTrajectory, lowest_point

__all__ = ["ViaPointTrajectory", "lowest_point"]
