"""What a study optimizes, and the pure evaluation function its workers run (DESIGN §6).

An :class:`Objective` turns the metrics of an episode (DESIGN §5) into the
study's value(s). A fall or a ground strike (the kick foot pressing on the floor
while it swings) is a hard penalty: the episode scores as if the ball had not
moved, minus :data:`FALL_PENALTY` or :data:`GROUND_STRIKE_PENALTY`.

* ``distance`` (default): maximize ``ball_distance_m`` [m].
* ``accuracy``: minimize ``direction_error_deg`` [deg].
* ``fast``: minimize ``kick_duration_s`` [s]; ``efficient``: minimize ``energy_j`` [J].
  Both would be won by not kicking at all, so a ball that moves less than
  :data:`MIN_USEFUL_DISTANCE_M` is penalized as well.
* ``balance``: minimize the larger of ``zmp_error_max_m`` (FSR) and ``cop_error_max_m``
  (the true centre of pressure) [m] of a kick that still moves the ball
  :data:`BALANCE_MIN_DISTANCE_M`; each metre short adds :data:`BALANCE_SHORT_PENALTY`
  [m/m], a fall or ground strike adds :data:`BALANCE_FAIL_PENALTY_M`. The FSRs clip at
  25 N, less than the robot's weight on two of them: with the ZMP held near an edge of
  the support foot the FSR ZMP stops following it, and a study on the FSR figure alone
  found kicks at 1.00 cm whose true error was 1.64 cm (measured).
* ``steady-balance``: ``balance`` without the two sensor reads after the kick foot meets
  the ball (``zmp_error_max_outside_impact_m``, ``cop_error_max_outside_impact_m``), for
  studies of the balance apart from the strike: the impact of the soft ball moves the true
  centre of pressure 0.5–0.9 cm (measured; the earlier ball model's 4.5–6.5 cm is in
  docs/measurements.md).
* ``pareto``: three values (maximize distance, minimize duration, minimize energy)
  for a multi-objective sampler; falls and ground strikes are reported as a
  constraint (feasible when ``<= 0``) besides the penalties.

The ``distance`` score also loses :data:`DIRECTION_PENALTY_M_PER_DEG` for every degree the ball
goes off beyond :data:`DIRECTION_TOLERANCE_DEG`: a long kick that misses its direction is not a good
kick, and a robust study would otherwise trade one far-off episode for distance in the others.

Robust mode (``robust = K > 1``): a candidate's score is the mean over K
episodes; episode 0 is the nominal one (ball where the planner puts it, the
study's seed), episode k >= 1 puts the simulated ball a random offset of up to
:data:`ROBUST_BALL_OFFSET_M` away from where the planner believes it is, and
uses the simulator seed ``seed + k``. The
offsets depend on ``(seed, k)`` only, so every candidate meets the same ones
(common random numbers). Robust episodes also add sensor noise, latency and
model error from :mod:`omnikick.sim.perturbations` when it is there (see
:func:`_perturbed_factory`). Episode k runs servo profile k mod S of the task's S, and kicks
towards direction ⌊k / S⌋ mod D of its D (:func:`episode_direction`; one, the task's, unless more
are given), at control period (k mod S + ⌊k / S⌋) mod P of its P (:func:`episode_control_dt`: each profile and
each direction meets every period).

:func:`evaluate` is a pure, top-level function of an :class:`EvalTask` (plain,
picklable data), so the same code runs inline, in a local process pool and on a
Dask worker. Objectives whose names begin with ``_`` are synthetic (no
simulation; for tests and for timing the study machinery) and are not offered on
the command line.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import numpy as np

from omnikick.errors import OmnikickError, ParameterError, one_line
from omnikick.robot.servos import DEFAULT_SERVO

Metrics = dict[str, Any]

FALL_PENALTY = 2.0  # subtracted from the distance of a kick that falls [m]
GROUND_STRIKE_PENALTY = 1.0  # subtracted from the distance of a kick whose foot strikes the ground [m]
DIRECTION_PENALTY_DEG = 360.0  # added to the direction error of a failed kick [deg]
MIN_USEFUL_DISTANCE_M = 1.0  # a "fast" or "efficient" kick must move the ball at least this far [m]
DURATION_PENALTY_S = 10.0  # added to the duration of a failed or useless kick [s]
ENERGY_PENALTY_J = 1000.0  # added to the energy of a failed or useless kick [J]
BALANCE_MIN_DISTANCE_M = 2.0  # a "balance" kick must move the ball this far (the paper's seed kick) [m]
BALANCE_SHORT_PENALTY = 0.05  # added to its ZMP error per metre it falls short [m/m]
BALANCE_FAIL_PENALTY_M = 0.5  # added to the ZMP error of a kick that falls or strikes the ground [m]
DIRECTION_TOLERANCE_DEG = 5.0  # direction error a "distance" kick may have unpenalized [deg]
DIRECTION_PENALTY_M_PER_DEG = 0.1  # subtracted from its distance per degree beyond it [m/deg]
DEFAULT_CONTROL_DT_S = 0.01  # the control period of a study that names none [s]
ROBUST_BALL_OFFSET_M = 0.01  # largest random ball offset of a robust episode [m]
SYNTHETIC_OPTIMUM = {  # optimum of the synthetic objectives, inside every space's bounds
    "kick.duration_s": 0.3, "kick.percent": 0.62, "kick.via": 0.4,
    "kick.via_x": 0.3, "kick.via_y": 0.55, "kick.via_z": 0.7,
}
SYNTHETIC_SLOW_S = 0.15  # mean wall time of one evaluation of ``_quadratic_slow`` [s]; each takes 0.5-1.5 x it,
# drawn from the OS (not seeded): like real episodes, parallel evaluations finish in no fixed order
SYNTHETIC_LONG_S = 13.0  # wall time of one evaluation of ``_quadratic_long`` [s]: beyond storage.GRACE_S


@dataclass(frozen=True)
class Objective:
    """How episode metrics become study values.

    Attributes:
        name: The name on the command line.
        directions: ``"maximize"`` or ``"minimize"`` per value.
        value_names: What each value is, e.g. ``("ball_distance_m",)``.
        score: Metrics of one episode → values, one per direction.
        description: One line for ``--help``.

    """

    name: str
    directions: tuple[str, ...]
    value_names: tuple[str, ...]
    score: Callable[[Metrics], tuple[float, ...]]
    description: str

    @property
    def multi(self) -> bool:
        """Several values (a Pareto front) rather than one."""
        return len(self.directions) > 1

    @property
    def synthetic(self) -> bool:
        """A test objective that runs no simulation."""
        return self.name.startswith("_")


def _number(metrics: Metrics, key: str, default: float) -> float:
    value = metrics.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return default
    return float(value)


def failure_penalty(metrics: Metrics) -> float:
    """The hard penalty of an episode [m]: falls (and kicks the engine refused) and ground strikes; 0 if clean."""
    fell = metrics.get("fell") or metrics.get("infeasible")
    return (FALL_PENALTY if fell else 0.0) + (GROUND_STRIKE_PENALTY if metrics.get("ground_strike") else 0.0)


def direction_penalty(metrics: Metrics) -> float:
    """What a ``distance`` kick loses for going off its direction [m]: 0 within :data:`DIRECTION_TOLERANCE_DEG`."""
    excess = _number(metrics, "direction_error_deg", 0.0) - DIRECTION_TOLERANCE_DEG
    return DIRECTION_PENALTY_M_PER_DEG * excess if excess > 0.0 else 0.0


def _distance(metrics: Metrics) -> tuple[float, ...]:
    penalty = failure_penalty(metrics)
    return (-penalty if penalty else _number(metrics, "ball_distance_m", 0.0) - direction_penalty(metrics),)


def _accuracy(metrics: Metrics) -> tuple[float, ...]:
    error = _number(metrics, "direction_error_deg", 180.0)
    return (error + DIRECTION_PENALTY_DEG if failure_penalty(metrics) else error,)


def _useless(metrics: Metrics) -> bool:
    return bool(failure_penalty(metrics)) or _number(metrics, "ball_distance_m", 0.0) < MIN_USEFUL_DISTANCE_M


def _fast(metrics: Metrics) -> tuple[float, ...]:
    duration = _number(metrics, "kick_duration_s", DURATION_PENALTY_S)
    return (duration + DURATION_PENALTY_S if _useless(metrics) else duration,)


def _efficient(metrics: Metrics) -> tuple[float, ...]:
    energy = _number(metrics, "energy_j", ENERGY_PENALTY_J)
    return (energy + ENERGY_PENALTY_J if _useless(metrics) else energy,)


def _balance(metrics: Metrics, zmp_key: str = "zmp_error_max_m", cop_key: str = "cop_error_max_m") -> tuple[float, ...]:
    # the larger of the FSR ZMP's and the true centre of pressure's error: an FSR clipped at its
    # range (25 N) cannot show the ZMP going further towards it, which a study would exploit
    zmp = max(_number(metrics, zmp_key, BALANCE_FAIL_PENALTY_M), _number(metrics, cop_key, 0.0))
    short = max(0.0, BALANCE_MIN_DISTANCE_M - _number(metrics, "ball_distance_m", 0.0))
    fail = BALANCE_FAIL_PENALTY_M if failure_penalty(metrics) else 0.0
    return (zmp + BALANCE_SHORT_PENALTY * short + fail,)


#: ``balance`` on the errors outside the ball's impact
_steady_balance = partial(_balance, zmp_key="zmp_error_max_outside_impact_m", cop_key="cop_error_max_outside_impact_m")


def _pareto(metrics: Metrics) -> tuple[float, ...]:
    return (_distance(metrics)[0], _number(metrics, "kick_duration_s", DURATION_PENALTY_S),
            _number(metrics, "energy_j", ENERGY_PENALTY_J))


def _synthetic_score(metrics: Metrics) -> tuple[float, ...]:
    return (float(metrics["ball_distance_m"]),)


#: The objectives offered on the command line, by name.
OBJECTIVES: dict[str, Objective] = {
    o.name: o
    for o in (
        Objective("distance", ("maximize",), ("ball_distance_m",), _distance,
                  "maximize the ball distance; falls, ground strikes and direction errors beyond "
                  f"{DIRECTION_TOLERANCE_DEG:g} deg are penalized"),
        Objective("accuracy", ("minimize",), ("direction_error_deg",), _accuracy,
                  "minimize the direction error"),
        Objective("fast", ("minimize",), ("kick_duration_s",), _fast,
                  f"minimize the kick duration (ball must move >= {MIN_USEFUL_DISTANCE_M:g} m)"),
        Objective("efficient", ("minimize",), ("energy_j",), _efficient,
                  f"minimize the energy (ball must move >= {MIN_USEFUL_DISTANCE_M:g} m)"),
        Objective("balance", ("minimize",), ("zmp_error_max_m",), _balance,
                  f"minimize the largest ZMP error in single support, of the FSR ZMP or the true centre of pressure "
                  f"(ball must move >= {BALANCE_MIN_DISTANCE_M:g} m)"),
        Objective("steady-balance", ("minimize",), ("zmp_error_max_outside_impact_m",), _steady_balance,
                  "balance without the two sensor reads after the foot meets the ball (the strike's impact)"),
        Objective("pareto", ("maximize", "minimize", "minimize"), ("ball_distance_m", "kick_duration_s", "energy_j"),
                  _pareto, "Pareto front of distance against kick duration and energy (NSGA-II)"),
    )
}
_SYNTHETIC: dict[str, Objective] = {
    o.name: o
    for o in (
        Objective("_quadratic", ("maximize",), ("ball_distance_m",), _synthetic_score,
                  "synthetic: 1 minus a normalized quadratic around SYNTHETIC_OPTIMUM"),
        Objective("_quadratic_slow", ("maximize",), ("ball_distance_m",), _synthetic_score,
                  f"synthetic: _quadratic taking about {SYNTHETIC_SLOW_S:g} s"),
        Objective("_quadratic_long", ("maximize",), ("ball_distance_m",), _synthetic_score,
                  f"synthetic: _quadratic taking {SYNTHETIC_LONG_S:g} s, longer than a peer's heartbeat grace"),
        Objective("_null", ("maximize",), ("ball_distance_m",), _synthetic_score,
                  "synthetic: returns at once (times the study machinery)"),
    )
}


def get_objective(name: str) -> Objective:
    """The objective called ``name`` (synthetic ones included), or a :class:`ParameterError` listing the valid ones."""
    objective = OBJECTIVES.get(name) or _SYNTHETIC.get(name)
    if objective is None:
        raise ParameterError(f"unknown objective {name!r}; valid objectives: {', '.join(OBJECTIVES)}",
                             field="objective")
    return objective


@dataclass(frozen=True)
class EvalTask:
    """One candidate to evaluate: plain data, picklable, the same for a local process and a Dask worker.

    Attributes:
        objective: Objective name.
        values: The candidate in the space's coordinates, ``{name: value}``.
        overrides: The dotted fields these set, ``{field: value}``.
        base: The seed parameters as a nested dict (``parameters_to_dict``).
        bounds: ``{name: (low, high)}`` of the coordinates (the synthetic objectives normalize by them).
        direction_deg: Kick direction [deg].
        seed: Simulator seed of the nominal episode.
        robust: Episodes per candidate, K >= 1.
        servos: The servo profiles: episode k runs ``servos[k % len(servos)]``.
        extra_directions: More directions [deg] (:func:`episode_direction`).
        control_dts_s: The control periods [s] (:func:`episode_control_dt`); the nominal episode runs the first.

    """

    objective: str
    values: dict[str, float]
    overrides: dict[str, float]
    base: dict[str, Any] = field(default_factory=dict)
    bounds: dict[str, tuple[float, float]] = field(default_factory=dict)
    direction_deg: float = 0.0
    seed: int = 0
    robust: int = 1
    servos: tuple[Any, ...] = (DEFAULT_SERVO,)
    extra_directions: tuple[float, ...] = ()
    control_dts_s: tuple[float, ...] = (DEFAULT_CONTROL_DT_S,)


def episode_direction(task: EvalTask, k: int) -> float:
    """The kick direction [deg] of episode ``k``; episode 0 kicks towards ``direction_deg``.

    Of ``(direction_deg, *extra_directions)`` (D of them) the ``(k // S) % D``-th, S being the number of
    servo profiles, so that K = S × D episodes meet every profile in every direction once.
    """
    directions = (task.direction_deg, *task.extra_directions)
    return float(directions[(k // max(1, len(task.servos))) % len(directions)])


def episode_control_dt(task: EvalTask, k: int) -> float:
    """The control period [s] of episode ``k``; episode 0 runs the first of ``control_dts_s``.

    Of the P periods the ``(k % S + k // S) % P``-th, S being the number of servo profiles: profile s in
    the r-th round of S episodes (the r-th direction when there are several) runs period ``(s + r) % P``,
    a Latin square, so every profile meets every period (in other directions) and every direction every
    period (on other profiles) without K growing to S × D × P.
    """
    periods = task.control_dts_s or (DEFAULT_CONTROL_DT_S,)
    servos = max(1, len(task.servos))
    return float(periods[(k % servos + k // servos) % len(periods)])


@dataclass(frozen=True)
class EvalResult:
    """The study values, the (mean) metrics, and the wall time of the evaluation [s]."""

    values: tuple[float, ...]
    metrics: Metrics
    wall_s: float


def robust_ball_offset(seed: int, k: int) -> np.ndarray:
    """Ball offset of robust episode ``k`` [m], (2,): uniform in a disc of radius ``ROBUST_BALL_OFFSET_M``; 0 for k = 0."""
    if k == 0:
        return np.zeros(2)
    rng = np.random.default_rng([abs(seed), k, 0x6F6B])
    radius = ROBUST_BALL_OFFSET_M * math.sqrt(rng.uniform())
    angle = rng.uniform(-math.pi, math.pi)
    return radius * np.array([math.cos(angle), math.sin(angle)])


def _perturbed_factory(seed: int, k: int) -> Callable[..., Any] | None:
    """A simulator factory with sensor noise and model error for robust episode ``k`` >= 1, or None.

    Uses :mod:`omnikick.sim.perturbations` at its default levels (noise, bias,
    latency, mass/CoM/servo-gain error; no push), drawn from the simulator seed
    ``seed + k``; its own ball placement noise is switched off, the ball offset
    being :func:`robust_ball_offset`'s. Without that module (an older checkout),
    robust episodes randomize the ball offset only.
    """
    if k == 0:
        return None
    try:
        from omnikick.sim.perturbations import Perturbations, sim_factory
    except ImportError:
        return None
    return sim_factory(dataclasses.replace(Perturbations(), ball_placement_std_m=0.0, push=None))


def perturbations_available() -> bool:
    """Whether robust episodes add sensor noise and model error (``omnikick.sim.perturbations`` is usable)."""
    return _perturbed_factory(0, 1) is not None


def _mean_metrics(episodes: list[Metrics]) -> Metrics:
    """Numeric metrics averaged, flags OR-ed, text from the first episode; ``episodes`` records K."""
    if len(episodes) == 1:
        return dict(episodes[0])
    merged: Metrics = {}
    for key, first in episodes[0].items():
        values = [e.get(key) for e in episodes]
        if isinstance(first, bool):
            merged[key] = any(bool(v) for v in values)
        elif isinstance(first, int | float):
            finite = [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]
            merged[key] = float(np.mean(finite)) if finite else math.nan
        else:
            merged[key] = first
    merged["episodes"] = len(episodes)
    merged["falls"] = sum(bool(e.get("fell")) for e in episodes)
    merged["ball_distance_min_m"] = min(_number(e, "ball_distance_m", 0.0) for e in episodes)
    return merged


def _synthetic_metrics(task: EvalTask) -> Metrics:
    """``1 - Σ ((x - x*) / (high - low))²`` over the space's coordinates, as a pseudo distance [-].

    ``x*`` is :data:`SYNTHETIC_OPTIMUM`, or the middle of the bounds for a coordinate it does not name.
    """
    if task.objective == "_quadratic_slow":
        time.sleep(SYNTHETIC_SLOW_S * (0.5 + int.from_bytes(os.urandom(2), "big") / 65535.0))
    if task.objective == "_quadratic_long":
        time.sleep(SYNTHETIC_LONG_S)
    if task.objective == "_null":
        return {"ball_distance_m": 0.0, "fell": False, "ground_strike": False}
    total = 0.0
    for name, value in task.values.items():
        low, high = task.bounds[name]
        optimum = SYNTHETIC_OPTIMUM.get(name, 0.5 * (low + high))
        total += ((value - optimum) / (high - low)) ** 2
    return {"ball_distance_m": 1.0 - total, "fell": False, "ground_strike": False}


def _kick_parameters(task: EvalTask) -> Any:
    from omnikick.kick.parameters import parameters_from_dict, with_overrides

    return with_overrides(parameters_from_dict(task.base), task.overrides)


def _offset_ball_simulation(offset_m: tuple[float, float], factory: Callable[..., Any], robot: Any,
                            **kwargs: Any) -> Any:
    """``factory(robot, **kwargs)`` with the simulated ball moved by ``offset_m`` [m] from where the plan put it."""
    x, y = kwargs.pop("ball_xy")
    return factory(robot, ball_xy=(x + offset_m[0], y + offset_m[1]), **kwargs)


def _episodes(task: EvalTask) -> list[Metrics]:
    """The nominal episode, then the K - 1 robust ones.

    In a robust episode the planner still plans for the ball where it puts it
    (the robot's belief); the simulated ball lies :func:`robust_ball_offset` away
    from there, as after a perception error.
    """
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import run_kick
    from omnikick.sim.simulation import Simulation

    params = _kick_parameters(task)
    servos = task.servos or (DEFAULT_SERVO,)
    episodes = [dict(run_kick(KickRequest(task.direction_deg), params, seed=task.seed, servo=servos[0],
                              control_dt_s=episode_control_dt(task, 0)).metrics)]
    for k in range(1, task.robust):
        offset = robust_ball_offset(task.seed, k)
        factory = partial(_offset_ball_simulation, (float(offset[0]), float(offset[1])),
                          _perturbed_factory(task.seed, k) or Simulation)
        episodes.append(dict(run_kick(KickRequest(episode_direction(task, k)), params, seed=task.seed + k,
                                      sim_factory=factory, servo=servos[k % len(servos)],
                                      control_dt_s=episode_control_dt(task, k)).metrics))
    return episodes


def evaluate(task: EvalTask) -> EvalResult:
    """Run the episode(s) of ``task`` and score them; pure: the same task gives the same result.

    A candidate the engine refuses (an :class:`OmnikickError`, e.g. parameters
    whose kick limits leave the ball out of reach) scores as a fall, with
    ``infeasible`` and ``error`` in its metrics, so that CMA-ES learns from it.
    """
    start = time.perf_counter()
    objective = get_objective(task.objective)
    if task.robust < 1:
        raise ParameterError(f"robust episodes must be >= 1, got {task.robust}", field="robust")
    try:
        episodes = [_synthetic_metrics(task)] if objective.synthetic else _episodes(task)
    except OmnikickError as error:
        episodes = [{"ball_distance_m": 0.0, "fell": False, "ground_strike": False, "infeasible": True,
                     "error": one_line(error)}]
    scores = np.array([objective.score(m) for m in episodes], dtype=float)
    values = tuple(float(v) for v in scores.mean(axis=0))
    return EvalResult(values, _mean_metrics(episodes), time.perf_counter() - start)


def constraint_of(metrics: Mapping[str, Any]) -> float:
    """Constraint value of a multi-objective trial (feasible when <= 0): falls, refusals and ground strikes."""
    return float(bool(metrics.get("fell") or metrics.get("infeasible"))) + float(bool(metrics.get("ground_strike")))
