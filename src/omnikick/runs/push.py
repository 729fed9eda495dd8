"""``omnikick push``: the largest torso push a forward kick survives, in 4 directions.

For each push direction (a heading in the ground frame: forward 0°, left 90°,
backward 180°, right −90°), :func:`push_recovery` finds by bisection the largest
impulse ``J`` [N·s] of a :class:`~omnikick.sim.perturbations.Push` on the torso,
applied in single support (by default at the start of the ``kick`` phase, over
50 ms), after which the kick's episode does not count as a fall (DESIGN §5: torso
tilt > 45° or torso height < 0.20 m until 2 s after the kick).

The search first doubles ``J`` from ``initial_n_s`` until the robot falls (or
``max_n_s`` is reached), then halves the bracket [survived, fell] until it is
narrower than ``tolerance_n_s``. It assumes that survival is monotone in ``J``;
every evaluated impulse and its outcome is returned, so a non-monotone response
can be seen. For scale: an impulse ``J`` changes the whole robot's momentum by
``J``, its CoM velocity by ``J / M`` (M ≈ 5.4 kg).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from omnikick.errors import ParameterError
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile

if TYPE_CHECKING:
    from omnikick.kick.parameters import KickParameters
    from omnikick.sim.perturbations import Push

#: Push headings in the ground frame [deg].
PUSH_DIRECTIONS_DEG: dict[str, float] = {"forward": 0.0, "backward": 180.0, "left": 90.0, "right": -90.0}


@dataclass(frozen=True)
class PushRecovery:
    """The outcome of :func:`push_recovery` for one push direction.

    Attributes:
        direction: ``forward``, ``backward``, ``left`` or ``right``.
        heading_deg: the push's heading in the ground frame [deg].
        max_survived_n_s: the largest impulse survived [N·s] (0 if even the smallest tried fell).
        min_fallen_n_s: the smallest impulse that made the robot fall [N·s], or None if none did up to the cap.
        evaluations: (impulse [N·s], fell) of every episode run, in order.

    """

    direction: str
    heading_deg: float
    max_survived_n_s: float
    min_fallen_n_s: float | None
    evaluations: tuple[tuple[float, bool], ...]


def push_survived(push: Push, kick_direction_deg: float = 0.0, params: KickParameters | None = None,
                  seed: int = 0, level: float = 0.0, servo: str | ServoProfile = DEFAULT_SERVO) -> bool:
    """One kick towards ``kick_direction_deg`` with the ``push``; True if the robot did not fall.

    ``level`` adds the other perturbations at that multiple of their defaults (0: none);
    ``servo`` is the simulated servo profile.
    """
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import run_kick
    from omnikick.sim.perturbations import Perturbations, PerturbedSimulation

    phase, delay_s = push.phase, push.delay_s
    perturbations = Perturbations().scaled(level).with_push(push)
    sims: list[PerturbedSimulation] = []

    def factory(*args: Any, **kwargs: Any) -> PerturbedSimulation:
        sims.append(PerturbedSimulation(*args, **{**kwargs, "perturbations": perturbations}))
        return sims[-1]

    result = run_kick(KickRequest(kick_direction_deg), params, seed=seed, sim_factory=factory, servo=servo)
    fell = bool(result.metrics["fell"])
    if not fell and sims[-1].push_started_s is None:  # a robot that fell first may never have met its push
        raise ParameterError(f"the push {delay_s:g} s after the start of the '{phase}' phase never came: the "
                             "episode ended first; choose a shorter --delay", field="delay_s")
    return not fell


def push_recovery(direction: str, phase: str = "kick", delay_s: float = 0.0, duration_s: float = 0.05,
                  initial_n_s: float = 1.0, max_n_s: float = 16.0, tolerance_n_s: float = 0.05,
                  **kick: Any) -> PushRecovery:
    """The largest torso impulse [N·s] in ``direction`` a kick survives (see the module docstring).

    Args:
        direction: ``forward``, ``backward``, ``left`` or ``right`` (the push's heading in the ground frame).
        phase: kick phase whose start the push follows (:class:`~omnikick.sim.perturbations.Push`).
        delay_s: delay from the start of that phase [s].
        duration_s: push window [s].
        initial_n_s: first impulse tried [N·s].
        max_n_s: cap of the search [N·s].
        tolerance_n_s: width of the final bracket [N·s].
        kick: the kick of every episode, :func:`push_survived`'s keywords: ``kick_direction_deg`` (default 0, a
            forward kick), ``params``, ``seed``, ``level`` (the other perturbations, a multiple of their defaults)
            and ``servo``.

    """
    if direction not in PUSH_DIRECTIONS_DEG:
        raise ParameterError(f"push direction {direction!r} is not one of {', '.join(PUSH_DIRECTIONS_DEG)}",
                             field="direction")
    for name, value in (("initial_n_s", initial_n_s), ("max_n_s", max_n_s), ("tolerance_n_s", tolerance_n_s)):
        if not (math.isfinite(value) and value > 0.0):
            raise ParameterError(f"{name} must be a finite impulse > 0 N·s, got {value!r}", field=name)
    if initial_n_s > max_n_s:
        raise ParameterError(f"initial_n_s {initial_n_s} N·s exceeds max_n_s {max_n_s} N·s", field="initial_n_s")
    from omnikick.sim.perturbations import Push

    heading = PUSH_DIRECTIONS_DEG[direction]
    evaluations: list[tuple[float, bool]] = []

    def fell(impulse: float) -> bool:
        survived = push_survived(Push(impulse, heading, phase, delay_s, duration_s), **kick)
        evaluations.append((impulse, not survived))
        return not survived

    lo, hi = 0.0, initial_n_s
    while not fell(hi):  # grow the bracket
        lo = hi
        if hi >= max_n_s:
            return PushRecovery(direction, heading, lo, None, tuple(evaluations))
        hi = min(2.0 * hi, max_n_s)
    while hi - lo > tolerance_n_s:
        mid = 0.5 * (lo + hi)
        if fell(mid):
            hi = mid
        else:
            lo = mid
    return PushRecovery(direction, heading, lo, hi, tuple(evaluations))


def push_recovery_all(directions: Sequence[str] = tuple(PUSH_DIRECTIONS_DEG), workers: int | None = None,
                      **options: Any) -> list[PushRecovery]:
    """:func:`push_recovery` for each of ``directions`` (in parallel processes), in the order given."""
    import os

    from omnikick.runs.parallel import map_unordered

    workers = workers or os.cpu_count() or 1
    results: dict[int, PushRecovery] = {}
    for index, result in map_unordered(_recovery_job, [(d, options) for d in directions], workers):
        results[index] = result
    return [results[i] for i in range(len(directions))]


def _recovery_job(direction: str, options: Mapping[str, Any]) -> PushRecovery:
    return push_recovery(direction, **options)
