"""ZMP preview control of the cart-table model (Kajita et al. 2003; Katayama et al. 1985).

Per horizontal axis the CoM state is ``x = [c, ċ, c̈]`` ([m], [m/s], [m/s²]) and the
input is the CoM jerk ``u`` [m/s³]. With the tick ``dt`` and the constant CoM height
``z_c`` (DESIGN §3.2)::

    x_{k+1} = A x_k + b u_k,     p_k = C x_k          (ZMP of the cart-table, paper eq. 7)
    A = [[1, dt, dt²/2], [0, 1, dt], [0, 0, 1]],  b = [dt³/6, dt²/2, dt]ᵀ,  C = [1, 0, −z_c/g]

The controller minimises ``Σ Q (p_ref − p)² + R u²``::

    P = AᵀPA + CᵀQC − AᵀPb (R + bᵀPb)⁻¹ bᵀPA
    K = (R + bᵀPb)⁻¹ bᵀPA
    f_i = (R + bᵀPb)⁻¹ bᵀ ((A − bK)ᵀ)^(i−1) Cᵀ Q,      i = 1..N
    u_k = −K x_k + Σ_{i=1..N} f_i p_ref(k+i)

Both axes share the same gains, so the state is held as one (3, 2) array whose
columns are the x and y axes. A finite preview N leaves a steady-state offset
``r (1 − Σf_i / K_1)`` after a reference step ``r``; :data:`DEFAULT_PREVIEW_STEPS`
keeps it below 0.5 mm for the default 10 ms tick (see the tests).
"""

from __future__ import annotations

import functools
import math
import numbers
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt
import scipy.linalg

from omnikick._jit import jit, mm, mv
from omnikick.balance.zmp import GRAVITY_MPS2
from omnikick.errors import ParameterError

FloatArray = npt.NDArray[np.float64]

DEFAULT_PREVIEW_STEPS: Final[int] = 120
"""Default preview horizon N [ticks]; 1.2 s at dt = 10 ms.

For dt = 10 ms, z_c = 0.26 m, Q = 1, R = 1e-6 and a 5 cm reference step it leaves a
steady-state ZMP offset of 0.078 mm (N = 100 leaves 0.26 mm, N = 50 leaves 5.6 mm).
"""


def cart_table_model(
    dt_s: float, com_height_m: float, gravity_mps2: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Discrete cart-table model of one axis: ``x⁺ = A x + b u``, ``p = c·x`` (paper eq. 7).

    Args:
        dt_s: tick [s].
        com_height_m: constant CoM height z_c [m].
        gravity_mps2: gravity g [m/s²].

    Returns:
        ``(A, b, c)`` with shapes (3, 3), (3,), (3,); ``c = [1, 0, −z_c/g]``.
    """
    a = np.array([[1.0, dt_s, 0.5 * dt_s * dt_s], [0.0, 1.0, dt_s], [0.0, 0.0, 1.0]])
    b = np.array([dt_s**3 / 6.0, 0.5 * dt_s * dt_s, dt_s])
    c = np.array([1.0, 0.0, -com_height_m / gravity_mps2])
    return a, b, c


@dataclass(frozen=True, eq=False)
class PreviewGains:
    """Gains of the preview controller for one (dt, z_c, Q, R, N, g); arrays are read-only.

    Attributes:
        dt_s: control tick [s].
        com_height_m: CoM height z_c [m].
        q: weight Q of the squared ZMP error [1/m²] (only the ratio Q/R matters).
        r: weight R of the squared jerk [s⁶/m²].
        n_preview: preview horizon N [ticks].
        gravity_mps2: gravity g [m/s²].
        A: state matrix, shape (3, 3).
        b: input vector, shape (3,).
        c: output (ZMP) row C, shape (3,).
        P: solution of the discrete algebraic Riccati equation, shape (3, 3).
        K: state feedback gain, shape (3,), ``u = −K x + …``.
        f: preview gains f_1..f_N, shape (N,); ``f[i − 1]`` multiplies ``p_ref(k + i)``.
    """

    dt_s: float
    com_height_m: float
    q: float
    r: float
    n_preview: int
    gravity_mps2: float
    A: FloatArray
    b: FloatArray
    c: FloatArray
    P: FloatArray
    K: FloatArray
    f: FloatArray

    @property
    def f_sum(self) -> float:
        """``Σ_{i=1..N} f_i`` [1/s³]: the gain on a reference held constant over the preview."""
        return float(self.f.sum())


def _check_positive(value: float, field: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value) or value <= 0.0:
        raise ParameterError(f"{field} must be a positive finite number{unit}, got {value!r}", field=field)
    return float(value)


def preview_gains(
    dt_s: float,
    com_height_m: float,
    q: float = 1.0,
    r: float = 1e-6,
    n_preview: int = DEFAULT_PREVIEW_STEPS,
    gravity_mps2: float = GRAVITY_MPS2,
) -> PreviewGains:
    """Preview-control gains (DESIGN §3.2), solved once per argument tuple and cached.

    Calls with equal arguments (positional or keyword) return the same object.

    Args:
        dt_s: control tick [s], > 0.
        com_height_m: CoM height z_c [m], > 0.
        q: weight Q of the ZMP error, > 0.
        r: weight R of the jerk, > 0.
        n_preview: preview horizon N [ticks], integer ≥ 1.
        gravity_mps2: gravity g [m/s²], > 0.

    Raises:
        ParameterError: naming the first argument that is not valid.
    """
    args = (
        _check_positive(dt_s, "dt_s", " [s]"),
        _check_positive(com_height_m, "com_height_m", " [m]"),
        _check_positive(q, "q", ""),
        _check_positive(r, "r", ""),
    )
    if isinstance(n_preview, bool) or not isinstance(n_preview, numbers.Integral) or n_preview < 1:
        raise ParameterError(f"n_preview must be an integer ≥ 1 [ticks], got {n_preview!r}", field="n_preview")
    return _preview_gains_cached(*args, int(n_preview), _check_positive(gravity_mps2, "gravity_mps2", " [m/s²]"))


@functools.lru_cache(maxsize=32)
def _preview_gains_cached(
    dt_s: float, com_height_m: float, q: float, r: float, n_preview: int, gravity_mps2: float
) -> PreviewGains:
    a, b, c = cart_table_model(dt_s, com_height_m, gravity_mps2)
    b_col = b[:, None]
    try:
        p = scipy.linalg.solve_discrete_are(a, b_col, q * np.outer(c, c), np.array([[r]]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ParameterError(
            f"no stabilising Riccati solution for dt={dt_s} s, z_c={com_height_m} m, Q={q}, R={r}: {exc}", field="r"
        ) from exc
    if not np.all(np.isfinite(p)):
        raise ParameterError(f"Riccati solution is not finite for Q={q}, R={r}", field="r")
    p = 0.5 * (p + p.T)
    inv_s = 1.0 / (r + b @ p @ b)
    k = inv_s * (b @ p @ a)
    a_cl_t = (a - np.outer(b, k)).T
    f = np.empty(n_preview)
    v = q * c  # ((A − bK)ᵀ)^(i−1) Cᵀ Q, starting at i = 1
    for i in range(n_preview):
        f[i] = inv_s * (b @ v)
        v = a_cl_t @ v
    for array in (a, b, c, p, k, f):
        array.setflags(write=False)
    return PreviewGains(dt_s, com_height_m, q, r, n_preview, gravity_mps2, a, b, c, p, k, f)


class PreviewController:
    """Preview controller of the CoM in both horizontal axes at once.

    The state ``x`` has shape (3, 2): rows ``[c, ċ, c̈]`` ([m], [m/s], [m/s²]), columns
    the x and y axes of the ground frame. Each tick computes the jerk
    ``u = −K x + Σ f_i p_ref(k+i)`` (shape (2,)) and advances ``x ← A x + b u``.
    """

    def __init__(self, gains: PreviewGains, com_xy: npt.ArrayLike = (0.0, 0.0)) -> None:
        """Create a controller at rest at ``com_xy`` [m], shape (2,)."""
        self._gains = gains
        self._a = gains.A
        self._b = gains.b
        self._c = gains.c
        self._k = gains.K
        self._f = gains.f
        self._f_sum = gains.f_sum
        self._n = gains.n_preview
        self._x = np.zeros((3, 2))
        self._u = np.zeros(2)
        self.reset(com_xy)

    @property
    def gains(self) -> PreviewGains:
        """The gains this controller runs with."""
        return self._gains

    @property
    def state(self) -> FloatArray:
        """Copy of the state ``[c, ċ, c̈]`` per axis, shape (3, 2)."""
        return self._x.copy()

    @property
    def com_xy(self) -> FloatArray:
        """CoM position ``(c_x, c_y)`` [m], shape (2,)."""
        return self._x[0].copy()

    @property
    def zmp_xy(self) -> FloatArray:
        """Model ZMP ``C x`` (paper eq. 7) [m], shape (2,)."""
        return np.asarray(self._c @ self._x)

    def kernel_state(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """The arrays compiled callers update in place: A, b, K, C, state x (3, 2), last jerk u (2,)."""
        return self._a, self._b, self._k, self._c, self._x, self._u

    @property
    def jerk_xy(self) -> FloatArray:
        """Jerk ``u`` [m/s³] applied by the last step, shape (2,); zero after a reset."""
        return self._u.copy()

    def reset(
        self,
        com_xy: npt.ArrayLike,
        vel_xy: npt.ArrayLike = (0.0, 0.0),
        acc_xy: npt.ArrayLike = (0.0, 0.0),
    ) -> None:
        """Set the state to CoM position [m], velocity [m/s] and acceleration [m/s²], each shape (2,)."""
        x = np.array([_xy(com_xy, "com_xy"), _xy(vel_xy, "vel_xy"), _xy(acc_xy, "acc_xy")])
        self._x[...] = x
        self._u[...] = 0.0

    def set_state(self, x: npt.ArrayLike) -> None:
        """Replace the state, e.g. by an observer's estimate; ``x`` has shape (3, 2)."""
        state = np.asarray(x, dtype=float)
        if state.shape != (3, 2) or not np.all(np.isfinite(state)):
            raise ParameterError(f"state must be a finite (3, 2) array, got shape {state.shape}", field="x")
        self._x[...] = state

    def step(self, ref_future: npt.ArrayLike) -> FloatArray:
        """Advance one tick with the previewed reference ZMP.

        Args:
            ref_future: reference ZMP [m] for the next ticks, shape (M, 2); row ``i − 1`` is
                ``p_ref(k + i)``. If M < N the last row is held; rows beyond N are unused.

        Returns:
            Copy of the new state, shape (3, 2).
        """
        ref = np.asarray(ref_future, dtype=float)
        if ref.ndim != 2 or ref.shape[1] != 2 or ref.shape[0] == 0:
            raise ParameterError(f"ref_future must have shape (M ≥ 1, 2), got {ref.shape}", field="ref_future")
        if not np.isfinite(ref).all():
            raise ParameterError("ref_future contains a non-finite reference ZMP", field="ref_future")
        self.advance_checked(ref)
        return self._x.copy()

    def advance_checked(self, ref: FloatArray) -> None:
        """:meth:`step` for a reference the caller has already checked: a finite float array (M ≥ 1, 2).

        For a caller that validates its whole reference once instead of every slice of it.
        """
        advance_state(self._a, self._b, self._k, self.feedforward(ref), self._x, self._u)

    def feedforward(self, ref: FloatArray) -> FloatArray:
        """``Σ_i f_i p_ref(k+i)`` (2,) for a checked reference (M ≥ 1, 2); if M < N the last row is held."""
        m = ref.shape[0]
        if m >= self._n:
            return np.asarray(self._f @ ref[: self._n])
        # Held last row: Σ_{i>M} f_i · p_ref(k+M), without building a padded array.
        return np.asarray(self._f[:m] @ ref + self._f[m:].sum() * ref[-1])

    def step_constant(self, ref_xy: npt.ArrayLike) -> FloatArray:
        """Advance one tick with a reference held constant over the preview (paper's simplification).

        ``Σ f_i p_ref = f_sum · p_ref``; ``ref_xy`` [m] has shape (2,). Returns the new state (3, 2).
        """
        ref = np.asarray(ref_xy, dtype=float)
        if ref.shape != (2,) or not np.isfinite(ref).all():
            raise ParameterError(f"ref_xy must be a finite (x, y) pair, got {ref_xy!r}", field="ref_xy")
        return self._advance(self._f_sum * ref)

    def _advance(self, feedforward: FloatArray) -> FloatArray:
        advance_state(self._a, self._b, self._k, np.asarray(feedforward, dtype=float), self._x, self._u)
        return self._x.copy()


@jit
def advance_state(a: np.ndarray, b: np.ndarray, k: np.ndarray, feedforward: np.ndarray, x: np.ndarray,
             u_out: np.ndarray) -> None:
    """``u = feedforward − K x``, ``x ← A x + b uᵀ`` in place, ``u`` into ``u_out`` (products as plain loops, :func:`omnikick._jit.mm`)."""
    u = feedforward - mv(x.T, k)  # K x
    ax = mm(a, x)
    for i in range(3):
        for j in range(2):
            x[i, j] = ax[i, j] + b[i] * u[j]
    for j in range(2):
        u_out[j] = u[j]


def _xy(value: npt.ArrayLike, field: str) -> FloatArray:
    array = np.asarray(value, dtype=float)
    if array.shape != (2,) or not np.all(np.isfinite(array)):
        raise ParameterError(f"{field} must be a finite (x, y) pair, got {value!r}", field=field)
    return array
