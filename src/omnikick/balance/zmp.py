"""Zero-moment point (ZMP) from the foot force sensors and from the cart-table model.

Both functions work in the ground frame (DESIGN §1: x forward, y left, z up, origin on
the ground midway between the soles). They are pure: no state, no I/O.
"""

from __future__ import annotations

import math
from typing import Final

import numpy as np
import numpy.typing as npt

from omnikick._jit import jit
from omnikick.errors import ParameterError
from omnikick.robot.nao import RobotModel

GRAVITY_MPS2: Final[float] = RobotModel.gravity_mps2
"""Gravity [m/s²]: the robot table's default (:attr:`omnikick.robot.nao.RobotModel.gravity_mps2`), for callers without a table."""

ArrayLike = npt.ArrayLike
FloatArray = npt.NDArray[np.float64]


def fsr_zmp(points_m: ArrayLike, forces_n: ArrayLike, min_total_n: float = 1.0) -> FloatArray | None:
    """Measured ZMP as the force-weighted mean of the FSR positions (paper eq. 5).

    ``p = Σ p_i f_i / Σ f_i``, summed over every sensor of every foot in contact.

    Entries whose position or force is not finite (a dead sensor) are ignored.
    Negative readings are clipped to zero, since a force sensor cannot pull.

    Args:
        points_m: FSR positions in the ground frame [m], shape (n, 2) or (n, 3);
            only the horizontal coordinates enter the result.
        forces_n: normal force of each FSR [N], shape (n,).
        min_total_n: below this total force [N] the ZMP is undefined (robot in
            the air, or sensors failed) and ``None`` is returned; must be > 0.

    Returns:
        The ZMP ``(p_x, p_y)`` in the ground frame [m], shape (2,), or ``None``.

    Raises:
        ParameterError: on mismatched shapes or a non-positive ``min_total_n``.
    """
    points = np.asarray(points_m, dtype=float)
    forces = np.asarray(forces_n, dtype=float)
    if points.ndim != 2 or points.shape[1] not in (2, 3):
        raise ParameterError(f"FSR positions must have shape (n, 2) or (n, 3), got {points.shape}", field="points_m")
    if forces.shape != (points.shape[0],):
        raise ParameterError(
            f"FSR forces must have shape ({points.shape[0]},) to match the positions, got {forces.shape}",
            field="forces_n",
        )
    if not (math.isfinite(min_total_n) and min_total_n > 0.0):
        raise ParameterError(f"min_total_n must be a positive force [N], got {min_total_n!r}", field="min_total_n")
    out = np.empty(2)
    if weighted_mean_zmp(np.ascontiguousarray(points), np.ascontiguousarray(forces), float(min_total_n), out):
        return out
    return None


@jit
def weighted_mean_zmp(points: np.ndarray, forces: np.ndarray, min_total_n: float, out: np.ndarray) -> bool:
    """The kernel of :func:`fsr_zmp` (the engine's measurement calls it too): ``out[:2] = Σ p_i f_i / Σ f_i``.

    Over the entries of ``points`` (n, ≥ 2) [m] and ``forces`` (n,) [N] whose force and position are
    finite, with the force clipped at 0, summed in index order; False (``out`` untouched) if
    Σ f < ``min_total_n``.
    """
    total = 0.0
    x = 0.0
    y = 0.0
    for i in range(forces.shape[0]):
        f, px, py = forces[i], points[i, 0], points[i, 1]
        if math.isfinite(f) and math.isfinite(px) and math.isfinite(py) and f > 0.0:
            total += f
            x += f * px
            y += f * py
    if total < min_total_n:
        return False
    out[0] = x / total
    out[1] = y / total
    return True


def cart_table_zmp(
    com_m: ArrayLike,
    com_acc_mps2: ArrayLike,
    com_height_m: float,
    gravity_mps2: float = GRAVITY_MPS2,
) -> FloatArray:
    """Model ZMP of the cart-table (linear inverted pendulum) at constant height (paper eq. 7).

    ``p = c − (z_c / g) · c̈``, element-wise, for the horizontal coordinates.

    Args:
        com_m: horizontal CoM position(s) [m], any shape (e.g. (2,) or (T, 2)).
        com_acc_mps2: horizontal CoM acceleration(s) [m/s²], broadcastable to ``com_m``.
        com_height_m: constant CoM height z_c above the ground [m], > 0.
        gravity_mps2: gravitational acceleration g [m/s²], > 0.

    Returns:
        The ZMP [m], with the broadcast shape of ``com_m`` and ``com_acc_mps2``.

    Raises:
        ParameterError: if the height or gravity is not positive and finite.
    """
    if not (np.isfinite(com_height_m) and com_height_m > 0.0):
        raise ParameterError(f"com_height_m must be a positive height [m], got {com_height_m!r}", field="com_height_m")
    if not (np.isfinite(gravity_mps2) and gravity_mps2 > 0.0):
        raise ParameterError(f"gravity_mps2 must be positive [m/s²], got {gravity_mps2!r}", field="gravity_mps2")
    com = np.asarray(com_m, dtype=float)
    acc = np.asarray(com_acc_mps2, dtype=float)
    return np.asarray(com - (com_height_m / gravity_mps2) * acc, dtype=float)
