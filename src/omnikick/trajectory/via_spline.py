"""The kick-foot trajectory: two cubic polynomials joined C² at a via-point (paper §5, DESIGN §3.4).

Per axis ``k`` (x, y, z), segment 1 runs on ``t ∈ [0, t_v]`` and segment 2 on the
local time ``τ = t − t_v ∈ [0, t_2]``, ``t_2 = T − t_v``::

    α1(t) = a10 + a11 t + a12 t² + a13 t³
    α2(τ) = a20 + a21 τ + a22 τ² + a23 τ³

with the eight constraints ``α1(0) = p0``, ``α̇1(0) = 0``, ``α1(t_v) = α2(0) = p_v``,
``α̇1(t_v) = α̇2(0)``, ``α̈1(t_v) = α̈2(0)``, ``α2(t_2) = p_f``, ``α̇2(t_2) = 0``.
Three of them give ``a10 = p0``, ``a11 = 0``, ``a20 = p_v`` directly; the other
five are the linear system of DESIGN §3.4 (the paper's eq. 12 before its rows are
divided by ``t_v²``), solved here for all three axes at once.

The points may be given in any Cartesian frame whose z axis points up (the
planner uses the support foot's ground frame); :meth:`ViaPointTrajectory.lowest_point`
reports the lowest z along the path, which must stay above the floor.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from omnikick.errors import ParameterError

FloatArray = NDArray[np.float64]

# Derivative factors of a cubic's coefficients [c0, c1, c2, c3]:
# d/dt -> [c1, 2 c2, 3 c3, 0], d²/dt² -> [2 c2, 6 c3, 0, 0].
_DERIVATIVE_FACTORS: tuple[FloatArray, ...] = (
    np.array([1.0, 1.0, 1.0, 1.0]),
    np.array([1.0, 2.0, 3.0]),
    np.array([2.0, 6.0]),
)


def _as_point(value: ArrayLike, name: str) -> FloatArray:
    """A read-only finite (3,) float array, or a :class:`ParameterError` naming ``name``."""
    point = np.array(value, dtype=np.float64)
    if point.shape != (3,):
        raise ParameterError(f"{name} must have shape (3,), got shape {point.shape}", field=name)
    if not np.all(np.isfinite(point)):
        raise ParameterError(f"{name} must be finite, got {point.tolist()}", field=name)
    point.setflags(write=False)
    return point


def _solve_coefficients(
    p0: FloatArray, pv: FloatArray, pf: FloatArray, via_time_s: float, t2_s: float
) -> tuple[FloatArray, FloatArray]:
    """Coefficients of both segments, each (3, 4) = axis × [c0, c1, c2, c3] [m, m/s, m/s², m/s³].

    Solves, for the three axes at once (right-hand side (5, 3)),::

        [ t_v²   t_v³    0     0      0    ] [a12]   [p_v − p0]
        [ 0      0       t_2   t_2²   t_2³ ] [a13]   [p_f − p_v]
        [ 0      0       1     2t_2   3t_2²] [a21] = [0]
        [ 2t_v   3t_v²  −1     0      0    ] [a22]   [0]
        [ 2      6t_v    0    −2      0    ] [a23]   [0]
    """
    tv, t2 = via_time_s, t2_s
    system = np.array([
        [tv**2, tv**3, 0.0, 0.0, 0.0],
        [0.0, 0.0, t2, t2**2, t2**3],
        [0.0, 0.0, 1.0, 2.0 * t2, 3.0 * t2**2],
        [2.0 * tv, 3.0 * tv**2, -1.0, 0.0, 0.0],
        [2.0, 6.0 * tv, 0.0, -2.0, 0.0],
    ])
    rhs = np.zeros((5, 3))
    rhs[0] = pv - p0
    rhs[1] = pf - pv
    a12, a13, a21, a22, a23 = np.linalg.solve(system, rhs)
    seg1 = np.column_stack([p0, np.zeros(3), a12, a13])
    seg2 = np.column_stack([pv, a21, a22, a23])
    seg1.setflags(write=False)
    seg2.setflags(write=False)
    return seg1, seg2


def _horner(coefficients: FloatArray, s: FloatArray | float) -> FloatArray:
    """Evaluate polynomials ``Σ_j c[..., j] s^j`` by Horner's rule; ``s`` broadcasts against ``c[..., 0]``."""
    result = coefficients[..., -1]
    for j in range(coefficients.shape[-1] - 2, -1, -1):
        result = coefficients[..., j] + s * result
    return np.asarray(result, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class ViaPointTrajectory:
    """Kick-foot position over ``t ∈ [0, T]``: start ``p0`` at rest, through ``p_v`` at ``t_v``, end ``p_f`` at rest.

    Construct with the points and times (the constructor is :meth:`from_via`) or with
    the paper's kick parameters via :meth:`from_fractions`. ``seg1`` and ``seg2`` are
    derived: rows are the axes x, y, z, columns the coefficients ``[c0, c1, c2, c3]``
    of segment 1 in ``t`` and segment 2 in ``τ = t − t_v`` [m, m/s, m/s², m/s³].

    Attributes:
        p0: Retraction point, (3,) [m].
        pv: Via-point, (3,) [m].
        pf: End point (past the ball), (3,) [m].
        duration_s: Kick duration ``T`` [s], > 0.
        via_time_s: Time ``t_v`` at the via-point [s], ``0 < t_v < T``.

    """

    p0: FloatArray
    pv: FloatArray
    pf: FloatArray
    duration_s: float
    via_time_s: float
    seg1: FloatArray = field(init=False, repr=False)
    seg2: FloatArray = field(init=False, repr=False)
    # Cache: (segment 1, segment 2) coefficients of the 0th, 1st and 2nd derivative, so a tick does no setup.
    _derivatives: tuple[tuple[FloatArray, FloatArray], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Validate the inputs once and solve for the coefficients."""
        for name in ("p0", "pv", "pf"):
            object.__setattr__(self, name, _as_point(getattr(self, name), name))
        duration_s = float(self.duration_s)
        via_time_s = float(self.via_time_s)
        if not (np.isfinite(duration_s) and duration_s > 0.0):
            raise ParameterError(f"duration_s = {duration_s:g} s must be > 0", field="duration_s")
        if not 0.0 < via_time_s < duration_s:
            raise ParameterError(
                f"via_time_s = {via_time_s:g} s must lie in (0, {duration_s:g}) s (0 < t_v < duration_s)",
                field="via_time_s",
            )
        object.__setattr__(self, "duration_s", duration_s)
        object.__setattr__(self, "via_time_s", via_time_s)
        seg1, seg2 = _solve_coefficients(self.p0, self.pv, self.pf, via_time_s, duration_s - via_time_s)
        object.__setattr__(self, "seg1", seg1)
        object.__setattr__(self, "seg2", seg2)
        derivatives = tuple(
            (seg1[:, order:] * factors, seg2[:, order:] * factors) for order, factors in enumerate(_DERIVATIVE_FACTORS)
        )
        object.__setattr__(self, "_derivatives", derivatives)

    @classmethod
    def from_via(
        cls, p0: ArrayLike, pv: ArrayLike, pf: ArrayLike, duration_s: float, via_time_s: float
    ) -> ViaPointTrajectory:
        """Trajectory through an explicit via-point ``pv`` (3,) [m] reached at ``via_time_s`` [s]."""
        return cls(np.asarray(p0), np.asarray(pv), np.asarray(pf), duration_s, via_time_s)

    @classmethod
    def from_fractions(
        cls, p0: ArrayLike, pf: ArrayLike, duration_s: float, percent: float, via_fractions: ArrayLike
    ) -> ViaPointTrajectory:
        """Trajectory from the paper's kick parameters (Table 1).

        ``p_v = p0 + v ⊙ (p_f − p0)`` with ``v = via_fractions`` (3,) [-], and
        ``t_v = percent · T`` with ``0 < percent < 1``.
        """
        percent = float(percent)
        if not 0.0 < percent < 1.0:
            raise ParameterError(f"percent = {percent:g} must lie in (0, 1)", field="percent")
        start = _as_point(p0, "p0")
        end = _as_point(pf, "pf")
        fractions = _as_point(via_fractions, "via_fractions")
        return cls(start, start + fractions * (end - start), end, duration_s, percent * float(duration_s))

    @property
    def retract_duration_s(self) -> float:
        """Duration ``t_2 = T − t_v`` of segment 2 [s]."""
        return self.duration_s - self.via_time_s

    def _evaluate(self, t: ArrayLike, order: int) -> FloatArray:
        """Derivative ``order`` (0, 1, 2) at times ``t`` [s], clamped to [0, T]: (3,) for a scalar, (n, 3) else."""
        seg1, seg2 = self._derivatives[order]
        if isinstance(t, float | int):
            time = min(max(float(t), 0.0), self.duration_s)
            if time <= self.via_time_s:
                return _horner(seg1, time)
            return _horner(seg2, time - self.via_time_s)
        array = np.asarray(t, dtype=np.float64)
        if array.ndim == 0:
            return self._evaluate(float(array), order)
        times = np.clip(array.reshape(-1), 0.0, self.duration_s)
        first = times <= self.via_time_s
        local = np.where(first, times, times - self.via_time_s)[:, None]
        return _horner(np.where(first[:, None, None], seg1, seg2), local)

    def position(self, t: ArrayLike) -> FloatArray:
        """Foot position ``α(t)`` [m]: (3,) for a scalar ``t`` [s], (n, 3) for n times; t is clamped to [0, T]."""
        return self._evaluate(t, 0)

    def velocity(self, t: ArrayLike) -> FloatArray:
        """Foot velocity ``α̇(t)`` [m/s]: (3,) for a scalar ``t`` [s], (n, 3) for n times; t is clamped to [0, T]."""
        return self._evaluate(t, 1)

    def acceleration(self, t: ArrayLike) -> FloatArray:
        """Foot acceleration ``α̈(t)`` [m/s²]: (3,) for a scalar ``t`` [s], (n, 3) for n times; t is clamped to [0, T].

        At ``t = t_v`` segment 1 is used; both segments agree there (C²).
        """
        return self._evaluate(t, 2)

    def sample(self, n: int) -> tuple[FloatArray, FloatArray]:
        """``n ≥ 2`` evenly spaced times over [0, T] (n,) [s] and the positions there (n, 3) [m]."""
        if int(n) < 2:
            raise ParameterError(f"sample count n = {n} must be >= 2", field="n")
        times = np.linspace(0.0, self.duration_s, int(n))
        return times, self.position(times)

    def lowest_point(self) -> tuple[float, float]:
        """Time [s] and height z [m] of the lowest point of the whole path, exact.

        Candidates per segment are its ends and the real roots of ``dz/dt = 0``
        inside it (a quadratic), so no dip between samples is missed.
        """
        best_time, best_z = 0.0, float(self.p0[2])
        segments = ((self.seg1[2], 0.0, self.via_time_s), (self.seg2[2], self.via_time_s, self.retract_duration_s))
        for coefficients, start_s, length_s in segments:
            candidates = [length_s]
            derivative = coefficients[1:] * _DERIVATIVE_FACTORS[1]  # [c1, 2 c2, 3 c3]
            if np.any(derivative != 0.0):
                for root in np.roots(derivative[::-1]):
                    if abs(root.imag) <= 1e-12 and 0.0 < root.real < length_s:
                        candidates.append(float(root.real))
            for s in candidates:
                z = float(_horner(coefficients, s))
                if z < best_z:
                    best_time, best_z = start_s + s, z
        return best_time, best_z

    def min_height_m(self, floor_z_m: float = 0.0) -> float:
        """Lowest height of the path above a floor at ``z = floor_z_m`` [m]; negative means it goes through the floor."""
        return self.lowest_point()[1] - floor_z_m


def lowest_point(trajectory: ViaPointTrajectory) -> tuple[float, float]:
    """Time [s] and z [m] of the lowest point of ``trajectory`` (see :meth:`ViaPointTrajectory.lowest_point`)."""
    return trajectory.lowest_point()
