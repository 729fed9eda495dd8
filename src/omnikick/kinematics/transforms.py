"""Small rigid-body helpers: rotations about fixed axes, poses as (R, p) pairs."""

from __future__ import annotations

import math

import numpy as np


def skew(axis: np.ndarray) -> np.ndarray:
    """The cross-product matrix [a]× of a 3-vector, shape (3, 3)."""
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) · Ry(pitch) · Rx(roll), shape (3, 3) (the product written out)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rotation_angle_rad(r: np.ndarray) -> float:
    """Angle of a rotation matrix [rad] (geodesic distance to the identity)."""
    c = (float(np.trace(r)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def yaw_of(r: np.ndarray) -> float:
    """Heading of a rotation: the angle of its x axis projected on the ground [rad]."""
    return math.atan2(r[1, 0], r[0, 0])


def tilt_rad(r: np.ndarray) -> float:
    """Angle between the rotated z axis and the world vertical [rad]."""
    return math.acos(max(-1.0, min(1.0, float(r[2, 2]))))
