"""The names of the simulated servo profiles (``--servo NAME``).

``legacy``: a position servo per joint with kp = τmax / 0.1 rad, a torque ceiling of
the motor's stall torque through its gear and damping standing in for back-EMF
(:mod:`omnikick.sim.mjcf`).
"""

from __future__ import annotations

SERVO_PROFILES: tuple[str, ...] = ("legacy",)
