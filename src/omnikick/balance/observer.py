"""Kalman filter of the CoM state, fusing kinematic CoM and FSR ZMP (DESIGN §3.1).

Per horizontal axis the state is ``x = [c, ċ, c̈]`` ([m], [m/s], [m/s²]) with the
cart-table process model of the preview controller (paper eq. 7)::

    x⁺ = A x + b (u + w),        w ~ N(0, σ_j²)        (u: commanded jerk [m/s³])
    Q_proc = b bᵀ σ_j²                                   (jerk noise held over one tick)

and two measurements::

    com:  z_c = [1, 0, 0] x + v_c,         v_c ~ N(0, σ_c²)  (forward kinematics)
    zmp:  z_p = [1, 0, −z_c/g] x + v_p,    v_p ~ N(0, σ_p²)  (FSRs, paper eq. 5)

Both axes use the same matrices and are filtered independently; because a
measurement is used or skipped for both axes together, their covariances are equal
and one (3, 3) covariance is kept.
"""

from __future__ import annotations

import math
from typing import Final, NamedTuple

import numpy as np
import numpy.typing as npt

from omnikick._jit import jit, mm
from omnikick.balance.preview import cart_table_model
from omnikick.balance.zmp import GRAVITY_MPS2
from omnikick.errors import ParameterError

FloatArray = npt.NDArray[np.float64]

DEFAULT_COM_NOISE_M: Final[float] = 0.002
"""Std of the kinematic CoM [m]: joint-encoder and model errors of a few millimetres."""
DEFAULT_ZMP_NOISE_M: Final[float] = 0.005
"""Std of the FSR ZMP [m]: the NAO's FSRs are noisy and badly calibrated."""
DEFAULT_JERK_NOISE_MPS3: Final[float] = 50.0
"""Std of the unmodelled jerk [m/s³]; the preview controller itself commands ~20 m/s³ for a 5 cm step."""
DEFAULT_INITIAL_VEL_STD_MPS: Final[float] = 0.05
"""Initial std of the CoM velocity after a reset [m/s]."""
DEFAULT_INITIAL_ACC_STD_MPS2: Final[float] = 0.5
"""Initial std of the CoM acceleration after a reset [m/s²]."""


class ObserverNoise(NamedTuple):
    """The filter's noise figures: standard deviations in the units of their names."""

    com_m: float = DEFAULT_COM_NOISE_M  # the kinematic CoM
    zmp_m: float = DEFAULT_ZMP_NOISE_M  # the FSR ZMP
    jerk_mps3: float = DEFAULT_JERK_NOISE_MPS3  # the unmodelled jerk
    initial_vel_mps: float = DEFAULT_INITIAL_VEL_STD_MPS  # the CoM velocity after a reset
    initial_acc_mps2: float = DEFAULT_INITIAL_ACC_STD_MPS2  # the CoM acceleration after a reset


class ComKalmanFilter:
    """Linear Kalman filter of the CoM state of both horizontal axes.

    ``state`` has shape (3, 2): rows ``[c, ċ, c̈]``, columns the x and y axes.
    Call :meth:`predict` with the jerk the controller applied, then :meth:`update`
    with whichever measurements are available this tick.
    """

    def __init__(
        self,
        dt_s: float,
        com_height_m: float,
        gravity_mps2: float = GRAVITY_MPS2,
        noise: ObserverNoise = ObserverNoise(),  # noqa: B008 - an immutable NamedTuple
        initial_com_xy: npt.ArrayLike = (0.0, 0.0),
    ) -> None:
        """Build the filter for tick ``dt_s`` [s], CoM height ``com_height_m`` [m], ``noise`` (standard deviations)."""
        com_noise_m, zmp_noise_m, jerk_noise_mps3, initial_vel_std_mps, initial_acc_std_mps2 = noise
        for field, value in (
            ("dt_s", dt_s),
            ("com_height_m", com_height_m),
            ("gravity_mps2", gravity_mps2),
            ("com_noise_m", com_noise_m),
            ("zmp_noise_m", zmp_noise_m),
            ("jerk_noise_mps3", jerk_noise_mps3),
            ("initial_vel_std_mps", initial_vel_std_mps),
            ("initial_acc_std_mps2", initial_acc_std_mps2),
        ):
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterError(f"{field} must be positive and finite, got {value!r}", field=field)
        self._a, self._b, c = cart_table_model(dt_s, com_height_m, gravity_mps2)
        self._q_proc = np.outer(self._b, self._b) * jerk_noise_mps3**2
        self._h_com = np.array([1.0, 0.0, 0.0])
        self._h_zmp = c
        self._r_com = com_noise_m**2
        self._r_zmp = zmp_noise_m**2
        self._p0 = np.diag([com_noise_m**2, initial_vel_std_mps**2, initial_acc_std_mps2**2])
        self._x = np.zeros((3, 2))
        self._p = self._p0.copy()
        self.reset(initial_com_xy)

    @property
    def state(self) -> FloatArray:
        """Estimated ``[c, ċ, c̈]`` per axis, shape (3, 2)."""
        return self._x.copy()

    @property
    def com_xy(self) -> FloatArray:
        """Estimated CoM position [m], shape (2,)."""
        return self._x[0].copy()

    @property
    def com_vel_xy(self) -> FloatArray:
        """Estimated CoM velocity [m/s], shape (2,)."""
        return self._x[1].copy()

    @property
    def zmp_xy(self) -> FloatArray:
        """ZMP of the estimated state, ``C x`` [m], shape (2,)."""
        return np.asarray(self._h_zmp @ self._x)

    def kernel_state(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, float,
                                    FloatArray, float]:
        """The arrays compiled callers update in place (see :mod:`omnikick.kick.control`).

        A, b, Q_proc, the state x (3, 2), the covariance P, the CoM row and its variance, the
        ZMP row and its variance.
        """
        return self._a, self._b, self._q_proc, self._x, self._p, self._h_com, self._r_com, self._h_zmp, self._r_zmp

    @property
    def covariance(self) -> FloatArray:
        """Error covariance of ``[c, ċ, c̈]``, shape (3, 3), the same for both axes."""
        return self._p.copy()

    def reset(self, com_xy: npt.ArrayLike) -> None:
        """Restart at rest at ``com_xy`` [m] (shape (2,)) with the initial covariance."""
        com = np.asarray(com_xy, dtype=float)
        if com.shape != (2,) or not np.all(np.isfinite(com)):
            raise ParameterError(f"com_xy must be a finite (x, y) pair, got {com_xy!r}", field="com_xy")
        self._x[...] = 0.0
        self._x[0] = com
        self._p = self._p0.copy()

    def set_state(self, x: npt.ArrayLike) -> None:
        """Replace the estimate ``[c, ċ, c̈]`` per axis, shape (3, 2) (the covariance stays)."""
        state = np.asarray(x, dtype=float)
        if state.shape != (3, 2) or not np.all(np.isfinite(state)):
            raise ParameterError(f"state must be a finite (3, 2) array, got shape {state.shape}", field="x")
        self._x[...] = state

    def step(self, jerk_xy: npt.ArrayLike, com_xy: npt.ArrayLike | None, zmp_xy: npt.ArrayLike | None) -> FloatArray:
        """One tick: :meth:`predict` with the jerk the controller applied, then :meth:`update`; the new ``state``."""
        self.predict(jerk_xy)
        self.update(com_xy, zmp_xy)
        return self.state

    def predict(self, jerk_xy: npt.ArrayLike) -> None:
        """Time update ``x ← A x + b u``, ``P ← A P Aᵀ + Q_proc``; ``jerk_xy`` [m/s³] has shape (2,)."""
        u = np.asarray(jerk_xy, dtype=float)
        if u.shape != (2,) or not (math.isfinite(u[0]) and math.isfinite(u[1])):
            raise ParameterError(f"jerk_xy must be a finite (x, y) pair, got {jerk_xy!r}", field="jerk_xy")
        predict_state(self._a, self._b, self._q_proc, u, self._x, self._p)

    def update(self, com_xy: npt.ArrayLike | None, zmp_xy: npt.ArrayLike | None) -> None:
        """Measurement update with the kinematic CoM and/or the FSR ZMP [m], each shape (2,) or ``None``.

        A measurement that is ``None``, of the wrong shape, or not finite in either
        axis is skipped; with both skipped the state stays the model's prediction.
        """
        # R is diagonal, so the two measurements can be applied one after the other
        # (sequential scalar updates give exactly the batch result, without a matrix solve)
        com, zmp = _usable(com_xy), _usable(zmp_xy)
        if com is not None and zmp is not None:
            _two_updates(self._x, self._p, self._h_com, com, self._r_com, self._h_zmp, zmp, self._r_zmp)
        elif com is not None:
            scalar_update(self._x, self._p, self._h_com, com, self._r_com)
        elif zmp is not None:
            scalar_update(self._x, self._p, self._h_zmp, zmp, self._r_zmp)


@jit
def predict_state(a: np.ndarray, b: np.ndarray, q_proc: np.ndarray, u: np.ndarray, x: np.ndarray, p: np.ndarray) -> None:
    """``x ← A x + b uᵀ``, ``P ← A P Aᵀ + Q_proc`` in place (the products as plain loops, :func:`omnikick._jit.mm`)."""
    ax = mm(a, x)
    for i in range(3):
        for j in range(2):
            x[i, j] = ax[i, j] + b[i] * u[j]
    apa = mm(mm(a, p), a.T)
    for i in range(3):
        for j in range(3):
            p[i, j] = apa[i, j] + q_proc[i, j]


@jit
def scalar_update(x: np.ndarray, p: np.ndarray, h: np.ndarray, z: np.ndarray, r: float) -> None:
    """One scalar Kalman update of both axes in place: x (3, 2), P (3, 3), row h (3,), z (2,), variance r.

    ``k = P hᵀ / (h P hᵀ + r)``, ``x ← x + k (z − h x)``, and the Joseph form
    ``P ← (I − k h) P (I − k h)ᵀ + r k kᵀ``, symmetrised.
    """
    ph = np.zeros(3)
    for a in range(3):
        for b in range(3):
            ph[a] += p[a, b] * h[b]
    s = r
    for a in range(3):
        s += h[a] * ph[a]
    k = ph / s
    for axis in range(2):
        innovation = z[axis]
        for a in range(3):
            innovation -= h[a] * x[a, axis]
        for a in range(3):
            x[a, axis] += k[a] * innovation
    i_kh = np.eye(3)
    for a in range(3):
        for b in range(3):
            i_kh[a, b] -= k[a] * h[b]
    new = mm(mm(i_kh, p), i_kh.T)
    for a in range(3):
        for b in range(3):
            new[a, b] += r * k[a] * k[b]
    for a in range(3):
        for b in range(3):
            p[a, b] = 0.5 * (new[a, b] + new[b, a])


@jit
def _two_updates(x: np.ndarray, p: np.ndarray, h1: np.ndarray, z1: np.ndarray, r1: float, h2: np.ndarray,
                 z2: np.ndarray, r2: float) -> None:
    """:func:`scalar_update` with (h1, z1, r1), then with (h2, z2, r2), in one call."""
    scalar_update(x, p, h1, z1, r1)
    scalar_update(x, p, h2, z2, r2)


def _usable(measurement: npt.ArrayLike | None) -> FloatArray | None:
    if measurement is None:
        return None
    z = np.asarray(measurement, dtype=float)
    if z.shape != (2,) or not (math.isfinite(z[0]) and math.isfinite(z[1])):
        return None
    return z
