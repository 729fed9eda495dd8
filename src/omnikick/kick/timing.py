"""The strike's time law: the fastest run along its path that stays inside the servos' envelope.

The paper times the strike by its two cubics (T, t_v): the foot's speed along the path is
whatever the polynomials give. A NAO's drives cannot follow every such timing (the default
cubics ask 1.3 × the no-load speed of the kick leg's hip and ankle pitch), and a drive asked
more than it has clips, each servo in its own way. With ``kick.timing = "envelope"`` the
cubics give the *path* only, ``p(s) = spline(s T)`` for s ∈ [0, 1], and the strike runs
along it as fast as the kick leg's drives allow with the margin ``limits.envelope_margin``:

- along the path the kick leg's joints are q(s) (leg IK with the torso where the kick
  limits put it, :mod:`omnikick.kick.envelope`), their speeds ω = q′(s) ṡ and their torques
  ``τ = a(s) s̈ + b(s) ṡ² + c(s)`` with a = M q′, b = M q″ + C(q, q′) and c the gravity
  torque (:func:`path_dynamics`: the leg's inverse dynamics at (q, 0, q′) and (q, q′, q″));
- each drive's envelope with margin m (:func:`omnikick.kick.envelope.margins`) is, for σ the
  sign of its speed, ``−τ_s (1 − m) ≤ σ τ ≤ τ_s (1 − m − |ω|/ω₀)`` for a DC motor (its
  torque–speed line while it drives the motion, its current limit while it brakes) and
  ``|τ| ≤ τ_s (1 − m)``, ``|ω| ≤ ω₀ (1 − m)`` for a position servo: at a given ṡ an interval
  of s̈ per joint, and their intersection;
- the fastest ṡ(s) from rest to rest is the classic numerical integration of time-optimal path
  parameterization (Bobrow, Dubowsky and Gibson 1985; Pham 2014): integrate backward from the
  end at the smallest feasible s̈ under the maximum velocity curve (at every s the largest ṡ at
  which some s̈ is feasible), then forward from the start at the largest under both;
  ``t(s) = ∫ ds / ṡ``.

The kick foot's pitch (``kick.foot_pitch`` = λ, :func:`foot_pitch`): with the sole held flat
(the paper), the kick ankle must undo the shank's whole swing, about 85° in the default
forward strike, and sets the pace. The foot may follow a fraction λ of that swing about the
ankle instead, ``θ(s) = −λ (a(s) − a(s_c))`` with a(s) the flat sole's ankle pitch and s_c
the contact: the sole is flat where it meets the ball (the surface strikes as planned), toe
down before and up after. The planner takes λ times the cosine of the foot's yaw: a foot turned
from the support foot's heading pitches about an axis across the shank's swing (front kicks at
50–65° with the ball to the side fell after the kick with the whole λ, measured). The retract
phase turns the foot to θ(0), the return back from θ(1) (:class:`StrikeTiming`). The spline is
the path of the sole frame of the flat foot, i.e. of the ankle (the sole frame is straight below
it); a pitched foot's sole point moves by the foot height × sin θ about it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from omnikick._jit import jit
from omnikick.kick.envelope import LegRatings, inverse_dynamics_compiled, leg_frames
from omnikick.kinematics.forward import Kinematics
from omnikick.robot.nao import Side

ANKLE_PITCH = 4  # the ankle pitch's index in leg order (HipYawPitch … AnkleRoll)
MVC_BISECTIONS = 40  # halvings of the maximum velocity curve's search [-]


@dataclass(frozen=True)
class PathDynamics:
    """The kick leg's torques along a joint path q(s), s ∈ [0, 1] on a uniform grid: ``τ = a s̈ + b ṡ² + c``.

    Attributes:
        s: the grid (n,) [-].
        q: joint angles (n, 6) [rad]; q1: dq/ds (n, 6) [rad].
        a: M q′ (n, 6) [N·m]; b: M q″ + C(q, q′) (n, 6) [N·m]; c: gravity torque (n, 6) [N·m].

    """

    s: np.ndarray
    q: np.ndarray
    q1: np.ndarray
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray

    def speeds(self, sdot: np.ndarray) -> np.ndarray:
        """Joint speeds (n, 6) [rad/s] at path speeds ṡ (n,) [1/s]."""
        return self.q1 * sdot[:, None]

    def torques(self, sdot: np.ndarray, sddot: np.ndarray) -> np.ndarray:
        """Joint torques (n, 6) [N·m] at path speeds ṡ and accelerations s̈ (n,)."""
        return self.a * sddot[:, None] + self.b * (sdot * sdot)[:, None] + self.c


def path_dynamics(kin: Kinematics, side: Side, q: np.ndarray, armature: np.ndarray,
                  gravity_mps2: float) -> PathDynamics:
    """:class:`PathDynamics` of the leg (fixed at the torso) along ``q`` (n, 6) on s = 0 … 1."""
    n = len(q)
    s = np.linspace(0.0, 1.0, n)
    q1 = np.gradient(q, s, axis=0)
    q2 = np.gradient(q1, s, axis=0)
    zero = np.zeros_like(q)
    frames = leg_frames(kin, side, q)  # the three motions share q
    c, _ = inverse_dynamics_compiled(kin, side, frames, zero, zero, armature, gravity_mps2)
    a = inverse_dynamics_compiled(kin, side, frames, zero, q1, armature, gravity_mps2)[0] - c
    b = inverse_dynamics_compiled(kin, side, frames, q1, q2, armature, gravity_mps2)[0] - c
    return PathDynamics(s, q, q1, a, b, c)


@jit
def _bounds(a: np.ndarray, b: np.ndarray, c: np.ndarray, q1: np.ndarray, limits: np.ndarray,
            x: float) -> tuple[float, float]:
    """The interval of s̈ that keeps every joint (6,) in its envelope at path speed ``x`` (empty: lo > hi).

    ``limits`` (4, 6): stall torque, no-load speed, 1 − margin, and 1.0 for a DC motor's line (0.0: flat).
    """
    lo, hi = -np.inf, np.inf
    for j in range(a.shape[0]):
        sigma = 1.0 if q1[j] >= 0.0 else -1.0
        omega = abs(q1[j]) * x
        keep, stall, w0 = limits[2, j], limits[0, j], limits[1, j]
        if omega > w0 * keep:
            return 1.0, -1.0
        upper = stall * (keep - limits[3, j] * omega / w0)
        lower = -stall * keep
        k = sigma * a[j]
        rest = sigma * (b[j] * x * x + c[j])
        if abs(k) < 1e-12:
            if rest < lower or rest > upper:
                return 1.0, -1.0
            continue
        u1, u2 = (lower - rest) / k, (upper - rest) / k
        lo = max(lo, min(u1, u2))
        hi = min(hi, max(u1, u2))
    return lo, hi


@jit
def _fastest(a: np.ndarray, b: np.ndarray, c: np.ndarray, q1: np.ndarray, limits: np.ndarray, ds: float,
             cap: np.ndarray) -> np.ndarray:
    """ṡ on the grid (n,): backward from rest at the smallest s̈, then forward from rest at the largest, under both.

    The forward pass runs under the backward profile (and ``cap``), from the speeds it keeps: where it
    meets the backward profile it follows it, and every interval's s̈ stays in its first point's bounds.
    """
    n = a.shape[0]
    backward = np.zeros(n)
    for i in range(n - 1, 0, -1):
        lo, hi = _bounds(a[i], b[i], c[i], q1[i], limits, backward[i])
        if lo > hi:
            backward[i - 1] = 0.0
            continue
        # the interval's s̈ belongs to its first point: predict it, take the milder deceleration
        guess = min(math.sqrt(max(backward[i] * backward[i] - 2.0 * lo * ds, 0.0)), cap[i - 1])
        lo_prev, hi_prev = _bounds(a[i - 1], b[i - 1], c[i - 1], q1[i - 1], limits, guess)
        if lo_prev <= hi_prev:
            lo = max(lo, lo_prev)
        backward[i - 1] = min(math.sqrt(max(backward[i] * backward[i] - 2.0 * lo * ds, 0.0)), cap[i - 1])
    out = np.zeros(n)
    for i in range(n - 1):
        lo, hi = _bounds(a[i], b[i], c[i], q1[i], limits, out[i])
        if lo > hi:
            out[i + 1] = min(out[i], backward[i + 1])
            continue
        out[i + 1] = min(math.sqrt(max(out[i] * out[i] + 2.0 * hi * ds, 0.0)), backward[i + 1], cap[i + 1])
    return out


@jit
def _velocity_curve(a: np.ndarray, b: np.ndarray, c: np.ndarray, q1: np.ndarray, limits: np.ndarray,
                    bisections: int) -> np.ndarray:
    """The maximum velocity curve (n,): the largest ṡ with a feasible s̈ (bisection below the speed cap)."""
    n = a.shape[0]
    out = np.zeros(n)
    for i in range(n):
        top = np.inf
        for j in range(a.shape[1]):
            if abs(q1[i, j]) > 1e-12:
                top = min(top, limits[1, j] * limits[2, j] / abs(q1[i, j]))
        if not np.isfinite(top):
            top = 1e3  # the path does not move the leg here: no speed bound from it
        lo_b, hi_b = _bounds(a[i], b[i], c[i], q1[i], limits, top * (1.0 - 1e-9))
        if lo_b <= hi_b:
            out[i] = top * (1.0 - 1e-9)
            continue
        low, high = 0.0, top
        for _ in range(bisections):
            mid = 0.5 * (low + high)
            lo_b, hi_b = _bounds(a[i], b[i], c[i], q1[i], limits, mid)
            if lo_b <= hi_b:
                low = mid
            else:
                high = mid
        out[i] = low
    return out


def _limits(ratings: LegRatings, margin: float) -> np.ndarray:
    keep = np.full(6, 1.0 - margin)
    line = np.full(6, 1.0 if ratings.torque_speed_line else 0.0)
    return np.ascontiguousarray(np.vstack([ratings.stall_torque_nm, ratings.no_load_speed_radps, keep, line]))


def time_optimal(dyn: PathDynamics, ratings: LegRatings, margin: float,
                 ceiling: np.ndarray | None = None) -> np.ndarray | None:
    """The fastest path speed ṡ(s) (n,) [1/s] from rest to rest inside the envelope with ``margin``.

    ``ceiling`` (n,) [1/s], if given, is a speed the run must nowhere exceed (the cubics' own
    timing, for one); the integration then keeps the envelope's accelerations under it too.
    None where the integration finds no run: the drives cannot hold the leg still somewhere on the
    path, the margin leaves them nothing, or a pass arrives somewhere at a speed with no feasible s̈
    (below the velocity curve the feasible speeds need not be one interval; the passes do not
    search around such islands). The caller then falls back on the cubics' timing.
    """
    if not 0.0 <= margin < 1.0:
        return None
    limits = _limits(ratings, margin)
    ds = float(dyn.s[1] - dyn.s[0])
    args = (np.ascontiguousarray(dyn.a), np.ascontiguousarray(dyn.b), np.ascontiguousarray(dyn.c),
            np.ascontiguousarray(dyn.q1), limits)
    cap = _velocity_curve(*args, MVC_BISECTIONS)
    if ceiling is not None:
        cap = np.minimum(cap, ceiling)
    if not np.all(cap[1:-1] > 0.0):
        return None
    sdot = _fastest(*args, ds, cap)
    if not np.all(sdot[1:-1] > 0.0):
        return None
    return np.asarray(sdot)


def path_accelerations(s: np.ndarray, sdot: np.ndarray) -> np.ndarray:
    """s̈ on the grid (n,) from ṡ: ``d(ṡ²/2)/ds``, forward differences (the last: backward)."""
    half_square = 0.5 * sdot * sdot
    out = np.empty_like(sdot)
    out[:-1] = np.diff(half_square) / np.diff(s)
    out[-1] = out[-2]
    return out


def arrival_times(s: np.ndarray, sdot: np.ndarray) -> np.ndarray:
    """t(s) (n,) [s] of a run at ṡ (n,): ``∫ ds/ṡ`` by the trapezoid of 1/ṡ's mean (exact for constant s̈)."""
    steps = 2.0 * np.diff(s) / (sdot[1:] + sdot[:-1])
    return np.concatenate([[0.0], np.cumsum(steps)])


def foot_pitch(flat_ankle_rad: np.ndarray, contact: int, follow: float) -> np.ndarray:
    """The kick foot's pitch θ (n,) [rad] along the strike: ``−λ (a − a[contact])`` (module doc)."""
    return -follow * (flat_ankle_rad - flat_ankle_rad[contact])


@dataclass(frozen=True)
class StrikeTiming:
    """When the strike is where on its path, and how the foot is pitched there.

    Between the grid's points s(t) is the cubic Hermite curve through (t, s) with slopes ds/dt
    (``rate``): the foot's velocity along the path is continuous (a piecewise-linear s(t) would
    make it jump at every point).

    Attributes:
        s: path parameter (n,) from 0 to 1 [-] (spline time ÷ T).
        t_s: the strike's time at each s (n,) [s], from 0 to its duration.
        pitch_rad: the kick foot's pitch about its ankle at each s (n,) [rad] (0: flat).
        rate: ds/dt at each point (n,) [1/s].
        uniform: the cubics' own timing, s = t / T (the spline's time is the strike's).

    """

    s: np.ndarray
    t_s: np.ndarray
    pitch_rad: np.ndarray
    rate: np.ndarray
    uniform: bool = False

    @classmethod
    def of_cubics(cls, duration_s: float, s: np.ndarray, pitch_rad: np.ndarray) -> StrikeTiming:
        """The cubics' own timing over ``duration_s``: s = t / T."""
        return cls(s, s * duration_s, pitch_rad, np.full(len(s), 1.0 / duration_s), uniform=True)

    @classmethod
    def of_path_speed(cls, grid: np.ndarray, sdot: np.ndarray, s: np.ndarray, pitch_rad: np.ndarray) -> StrikeTiming:
        """The run at speed σ̇ (n,) along the arc-length ``grid`` σ (n,), whose points sit at the cubics' ``s`` (n,)."""
        return cls(s, arrival_times(grid, sdot), pitch_rad, np.gradient(s, grid) * sdot)

    @functools.cached_property
    def _law(self) -> CubicHermiteSpline:
        return CubicHermiteSpline(self.t_s, self.s, self.rate)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    @property
    def start_pitch_rad(self) -> float:
        return float(self.pitch_rad[0])

    @property
    def end_pitch_rad(self) -> float:
        return float(self.pitch_rad[-1])

    def progress(self, tau: float) -> float:
        """The path parameter s at ``tau`` [s] into the strike (0 before it, 1 after)."""
        if tau <= 0.0:
            return 0.0
        if tau >= self.duration_s:
            return 1.0
        return float(self._law(tau))

    def spline_time(self, tau: float) -> float:
        """The cubics' time [s] (over the strike's duration) at ``tau`` [s] into the strike."""
        return tau if self.uniform else self.duration_s * self.progress(tau)

    def pitch_at(self, tau: float) -> float:
        """θ [rad] at ``tau`` [s] into the strike."""
        return float(np.interp(self.progress(tau), self.s, self.pitch_rad))
