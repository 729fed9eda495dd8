"""A finished study summarized: the seed and best trials, convergence, the Pareto front, the plot."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omnikick._optional import require
from omnikick.errors import OmnikickError
from omnikick.kick.parameters import KickParameters, save_parameters
from omnikick.optimize.backends import Timing
from omnikick.optimize.config import BEST_PARAMS_FILE, CONVERGENCE_PLOT, JOURNAL_FILE, SUMMARY_FILE, StudyConfig
from omnikick.optimize.objectives import (
    Objective,
    perturbations_available,
)
from omnikick.optimize.spaces import ParameterSpace
from omnikick.robot.servos import servo_profile

if TYPE_CHECKING:
    import optuna


#: The summary keys `omnikick optimize` prints first.
SUMMARY_KEYS: tuple[str, ...] = ("seed_distance_m", "best_distance_m", "trials_completed", "best_params_file")
_CONVERGED_FRACTION = 0.95  # "evaluations to reach 95 % of the final best"


def plain_metrics(metrics: dict[str, Any]) -> dict[str, Any]:
    """Metrics as JSON-safe user attributes: non-finite floats become None."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, float) and not math.isfinite(value):
            out[key] = None
        elif isinstance(value, bool | int | float | str) or value is None:
            out[key] = value
    return out


def trial_metrics(trial: Any) -> dict[str, Any]:
    """The metrics a trial's evaluation stored (empty for a trial not evaluated)."""
    value = trial.user_attrs.get("metrics")
    return value if isinstance(value, dict) else {}


def evals_to_fraction(scores: Sequence[float], maximize: bool, fraction: float = _CONVERGED_FRACTION) -> int | None:
    """Evaluations (1-based) until the best-so-far first comes within ``1 - fraction`` of the final best.

    Maximizing, the threshold is ``best - (1 - fraction)·|best|`` (``0.95·best``
    for a positive best); minimizing, ``best + (1 - fraction)·|best|``. None if
    ``scores`` is empty.
    """
    if not scores:
        return None
    final = max(scores) if maximize else min(scores)
    margin = (1.0 - fraction) * abs(final)
    for index, score in enumerate(scores, start=1):
        if (score >= final - margin) if maximize else (score <= final + margin):
            return index
    return len(scores)


def pareto_front(points: Sequence[Sequence[float]], directions: Sequence[str]) -> list[int]:
    """Indices of the non-dominated ``points`` (each (m,)) for the given "maximize"/"minimize" directions."""
    signs = [-1.0 if d == "maximize" else 1.0 for d in directions]
    costs = [[s * v for s, v in zip(signs, p, strict=True)] for p in points]
    front = []
    for i, a in enumerate(costs):
        dominated = any(all(b_k <= a_k for a_k, b_k in zip(a, b, strict=True)) and b != a
                        for j, b in enumerate(costs) if j != i)
        if not dominated:
            front.append(i)
    return front


def params_of(trial: Any, space: ParameterSpace, base: KickParameters) -> KickParameters:
    """The parameters a trial evaluated: the seed trial's are the seed parameters exactly."""
    if trial.user_attrs.get("role") == "seed":
        return base
    return space.to_parameters({name: trial.params[name] for name in space.names}, base)


def summarize(config: StudyConfig, study: optuna.Study, space: ParameterSpace, objective: Objective,
               base: KickParameters, timing: Timing, wall_s: float, requeued: list[int]) -> dict[str, Any]:
    from optuna.trial import TrialState

    trials = sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)
    failed = len(study.get_trials(deepcopy=False, states=(TrialState.FAIL,)))
    running = len(study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)))
    maximize = objective.directions[0] == "maximize"
    seed_trials = [t for t in trials if t.user_attrs.get("role") == "seed"]
    seed_distance = trial_metrics(seed_trials[0]).get("ball_distance_m") if seed_trials else None
    front: list[dict[str, Any]] = []
    if objective.multi:
        feasible = [t for t in trials if float(trial_metrics(t).get("constraint", 1.0)) <= 0.0]
        indices = pareto_front([t.values for t in feasible], objective.directions)
        members = sorted((feasible[i] for i in indices), key=lambda t: -float(t.values[0]))
        front = [{"trial": t.number, **dict(zip(objective.value_names, t.values, strict=True)),
                  "params": {name: t.params[name] for name in space.names}} for t in members]
        best = members[0] if members else None
    else:
        best = study.best_trial if trials else None
    scores = [float(t.values[0]) for t in trials]
    evals95 = evals_to_fraction(scores, maximize)
    best_file = config.study_dir / BEST_PARAMS_FILE
    mean_eval = sum(timing.eval_s) / len(timing.eval_s) if timing.eval_s else math.nan
    overhead = timing.machinery_s / timing.told if timing.told else math.nan
    summary: dict[str, Any] = {
        "seed_distance_m": seed_distance,
        "best_distance_m": trial_metrics(best).get("ball_distance_m") if best is not None else None,
        "trials_completed": len(trials),
        "best_params_file": str(best_file) if best is not None and config.outputs else None,
        "space": space.name,
        "dimensions": space.size,
        "objective": objective.name,
        "robust_episodes": config.robust,
        "perturbations": perturbations_available() if config.robust > 1 else False,
        "best_trial": best.number if best is not None else None,
        "best_value": list(best.values) if best is not None and objective.multi else
        (best.values[0] if best is not None else None),
        "best_params": {name: best.params[name] for name in space.names} if best is not None else None,
        "best_is_seed": bool(best is not None and best.user_attrs.get("role") == "seed"),
        "best_metrics": trial_metrics(best) if best is not None else None,
        "evals_to_95pct": evals95,
        "episodes_to_95pct": evals95 * config.robust if evals95 is not None else None,
        "trials_failed": failed,
        "trials_running": running,
        "trials_requeued_on_resume": requeued,
        "wall_time_s": wall_s,
        "evals_this_run": timing.told,
        "evals_per_s": timing.told / wall_s if wall_s > 0 and timing.told else 0.0,
        "eval_wall_s_mean": mean_eval,
        "storage_overhead_s_per_trial": overhead,
        "storage_overhead_fraction": overhead / mean_eval if timing.told and mean_eval > 0 else math.nan,
        "storage": config.storage or str(config.study_dir / JOURNAL_FILE),
        "backend": "dask" if config.dask_address else ("inline" if (config.workers or os.cpu_count() or 1) == 1
                                                       else "processes"),
        "study_dir": str(config.study_dir),
        "direction_deg": float(config.direction_deg),
        "directions_deg": list(config.directions_deg),
        "control_dts_s": list(config.control_dts_s),
        "seed": config.seed,
        "servos": [servo_profile(s).name for s in config.servos],
        "replay": f"omnikick kick --direction {config.direction_deg:g} --params {best_file} --seed {config.seed} "
                  f"--servo {servo_profile(config.servos[0]).name} --control-dt {config.control_dts_s[0]:g}",
    }
    if objective.multi:
        summary["pareto_front"] = front
    if config.outputs:
        if best is not None:
            try:
                save_parameters(params_of(best, space, base), best_file)
            except OSError as error:
                raise OmnikickError(f"cannot write {best_file}: {error}") from None
        summary["convergence_plot"] = plot_convergence(config.study_dir / CONVERGENCE_PLOT, scores, maximize,
                                                        objective, seed_distance, evals95)
        from omnikick.report.atomic import write_json_atomic

        try:
            write_json_atomic(config.study_dir / SUMMARY_FILE, summary)
        except OSError as error:
            raise OmnikickError(f"cannot write {config.study_dir / SUMMARY_FILE}: {error}") from None
    return summary


def plot_convergence(path: Path, scores: Sequence[float], maximize: bool, objective: Objective,
                      seed_value: float | None, evals95: int | None) -> str | None:
    """Each trial's score and the best so far against evaluations; None if matplotlib is missing."""
    try:
        matplotlib = require("matplotlib", "plot", "the convergence plot")
    except OmnikickError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    running: list[float] = []
    for score in scores:
        running.append(score if not running else (max if maximize else min)(running[-1], score))
    figure, axes = plt.subplots(figsize=(7, 4))
    evals = range(1, len(scores) + 1)
    axes.scatter(evals, scores, s=10, alpha=0.5, label="trial")
    axes.plot(evals, running, color="C3", label="best so far")
    if seed_value is not None and objective.name in ("distance", "pareto", "_quadratic"):
        axes.axhline(seed_value, color="grey", linestyle=":", label="seed")
    if evals95 is not None:
        axes.axvline(evals95, color="C2", linestyle="--", label=f"95 % of best ({evals95} evals)")
    unit = {"ball_distance_m": "ball distance [m]", "direction_error_deg": "direction error [deg]",
            "kick_duration_s": "kick duration [s]", "energy_j": "energy [J]"}
    axes.set_xlabel("evaluations")
    axes.set_ylabel(f"score: {unit.get(objective.value_names[0], objective.value_names[0])}")
    axes.set_title(f"{objective.name}: convergence (penalized trials below 0)" if objective.name == "distance"
                   else f"{objective.name}: convergence")
    axes.legend(loc="best", fontsize="small")
    axes.grid(alpha=0.3)
    figure.tight_layout()
    try:
        figure.savefig(path, dpi=110)
    except OSError as error:
        raise OmnikickError(f"cannot write {path}: {error}") from None
    finally:
        plt.close(figure)
    return str(path)


# -- benchmark -----------------------------------------------------------------------------------
