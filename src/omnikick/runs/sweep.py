"""``omnikick sweep``: one kick episode per direction −180, −180+step, … < 180 [deg], in parallel.

Episodes run in worker processes (``concurrent.futures.ProcessPoolExecutor``);
results are kept in direction order. With ``--out`` the results file is rewritten
atomically (:func:`omnikick.report.atomic.write_json_atomic`: temporary file, then ``os.replace``) after
every finished kick, so a sweep stopped by Ctrl-C or a crash keeps all it had
finished. Workers ignore SIGINT: Ctrl-C reaches the parent only, which writes
the file, cancels the kicks not yet started and exits with code 130.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from omnikick.errors import OmnikickError, ParameterError
from omnikick.kick.parameters import KickParameters
from omnikick.report.atomic import write_json_atomic
from omnikick.robot.servos import DEFAULT_SERVO, ServoProfile, servo_profile
from omnikick.runs.parallel import map_unordered
from omnikick.runs.records import code_options, params_digest, read_record, resume_notice

Metrics = dict[str, Any]
#: Columns of the per-direction table: (metric key, header, decimals or None for text).
TABLE_COLUMNS: tuple[tuple[str, str, int | None], ...] = (
    ("direction_deg", "dir [deg]", 1),
    ("kick_foot", "foot", None),
    ("surface", "surface", None),
    ("ball_distance_m", "dist [m]", 3),
    ("ball_direction_deg", "ball [deg]", 1),
    ("direction_error_deg", "err [deg]", 1),
    ("fell", "fell", None),
    ("zmp_error_max_m", "ZMP max [m]", 4),
    ("zmp_error_rms_m", "ZMP rms [m]", 4),
)


def sweep_directions(step_deg: float) -> list[float]:
    """Directions −180, −180 + step, … (all < 180) [deg]."""
    if not (math.isfinite(step_deg) and 0.0 < step_deg <= 360.0):
        raise ParameterError(f"sweep step {step_deg} deg must lie in (0, 360] deg", field="step")
    count = math.ceil(360.0 / step_deg - 1e-9)
    return [-180.0 + k * step_deg for k in range(count)]


def kick_one(direction_deg: float, params: KickParameters | None, seed: int,
             servo: str | ServoProfile = DEFAULT_SERVO) -> Metrics:
    """The metrics of one episode towards ``direction_deg``; an :class:`OmnikickError` becomes an ``error`` entry."""
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import run_kick

    try:
        return dict(run_kick(KickRequest(direction_deg), params, seed=seed, servo=servo).metrics)
    except OmnikickError as error:
        return {"direction_deg": direction_deg, "error": str(error)}


def _finite(values: Sequence[Any]) -> list[float]:
    return [float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)]


def summarize(results: Sequence[Metrics]) -> dict[str, Any]:
    """Falls, errors and the worst/mean figures over the finished kicks (NaN where there are none)."""
    kicks = [r for r in results if "error" not in r]
    errors = _finite([r.get("direction_error_deg") for r in kicks])
    distances = _finite([r.get("ball_distance_m") for r in kicks])
    return {
        "kicks": len(kicks),
        "failed_episodes": len(results) - len(kicks),
        "falls": sum(bool(r.get("fell")) for r in kicks),
        "ground_strikes": sum(bool(r.get("ground_strike")) for r in kicks),
        "max_abs_direction_error_deg": max((abs(e) for e in errors), default=math.nan),
        "min_distance_m": min(distances, default=math.nan),
        "mean_distance_m": sum(distances) / len(distances) if distances else math.nan,
    }


def run_sweep(step_deg: float, params: KickParameters | None = None, seed: int = 0, workers: int | None = None,
              out: str | Path | None = None, progress: bool = True,
              on_result: Callable[[list[Metrics]], None] | None = None,
              servo: str | ServoProfile = DEFAULT_SERVO) -> list[Metrics]:
    """Kick in every direction of :func:`sweep_directions` and return the metrics in direction order.

    Args:
        step_deg: spacing of the directions [deg].
        params: kick parameters (package defaults if None).
        seed: simulator seed, the same for every direction.
        workers: worker processes (default ``os.cpu_count()``); 1 runs in this process.
        out: JSON file rewritten after every finished kick: ``{"kind", "options", "step_deg", "complete",
            "directions", "summary"}``; an existing one made with the same options is resumed (its kicks are
            kept and not run again), one made with other options refused (:mod:`omnikick.runs.records`).
        progress: show a tqdm progress bar on stderr (only when stderr is a terminal).
        on_result: called with the finished results (direction order) after each kick.
        servo: the simulated servo profile (or its name).

    A KeyboardInterrupt propagates after ``out`` holds every finished kick.

    """
    from tqdm import tqdm

    directions = sweep_directions(step_deg)
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ParameterError(f"workers must be >= 1, got {workers}", field="workers")
    file = Path(out) if out is not None else None
    profile = servo_profile(servo)
    options = {"step_deg": step_deg, "seed": seed, "params_digest": params_digest(params),
               "servo": dataclasses.asdict(profile), **code_options()}
    finished: dict[int, Metrics] = {}
    if file is not None:  # resume: keep the kicks a previous run with the same options finished
        record = read_record(file, "sweep", options)
        done = {float(row["direction_deg"]): row for row in (record or {}).get("directions", [])
                if isinstance(row, dict) and "direction_deg" in row}
        finished = {i: done[d] for i, d in enumerate(directions) if d in done}
        if progress:
            resume_notice(file, "sweep", len(finished), len(directions))

    def ordered() -> list[Metrics]:
        return [finished[i] for i in sorted(finished)]

    def save(complete: bool) -> None:
        if file is not None:
            rows = ordered()
            write_json_atomic(file, {"kind": "sweep", "options": options, "step_deg": step_deg, "servo": profile.name,
                                     "complete": complete, "directions": rows, "summary": summarize(rows)})

    save(complete=len(finished) == len(directions))  # an unwritable --out fails now, not after the first kick
    todo = [i for i in range(len(directions)) if i not in finished]
    results = ((todo[k], metrics) for k, metrics in
               map_unordered(kick_one, [(directions[i], params, seed, profile) for i in todo], workers))
    bar = tqdm(total=len(directions), initial=len(finished), unit="kick", desc="sweep",
               disable=None if progress else True)
    try:
        for index, metrics in results:
            finished[index] = metrics
            save(complete=len(finished) == len(directions))
            bar.update(1)
            if on_result is not None:
                on_result(ordered())
    finally:
        bar.close()
    return ordered()


def _cell(value: Any, decimals: int | None) -> str:
    if isinstance(value, bool):
        return "yes" if value else "no"
    if decimals is not None and isinstance(value, int | float):
        return f"{value:.{decimals}f}" if math.isfinite(value) else "n/a"
    return "n/a" if value is None else str(value)


def format_sweep_table(results: Sequence[Metrics], summary: dict[str, Any]) -> str:
    """The per-direction table (right-aligned columns) and the summary lines."""
    from omnikick.report.output import format_table

    widths = [max(len(title), 8) for _, title, _ in TABLE_COLUMNS]
    lines = [" ".join(f"{title:>{w}}" for (_, title, _), w in zip(TABLE_COLUMNS, widths, strict=True))]
    for row in results:
        if "error" in row:
            lines.append(f"{float(row['direction_deg']):>{widths[0]}.1f} error: {row['error']}")
            continue
        lines.append(" ".join(f"{_cell(row.get(key), decimals):>{w}}"
                              for (key, _, decimals), w in zip(TABLE_COLUMNS, widths, strict=True)))
    return "\n".join(lines) + "\n\nsummary\n" + format_table(summary)
