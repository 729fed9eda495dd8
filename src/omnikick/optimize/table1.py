"""Table 1 of the paper, reproduced: three CMA-ES studies from the paper's seed, next to the paper's numbers.

The studies ``run1``, ``run2`` and ``run3`` (:mod:`omnikick.optimize.spaces`)
start from the paper's seed values (T = 1.18 s, percent = 0.5, via-point
fractions 0.5; all other parameters are the package defaults) and maximize the
ball distance of a forward kick. Each study lives in its own folder under
``study_root``, so an interrupted :func:`table1` resumes, and a second call with
more trials extends the studies.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from omnikick.errors import OmnikickError
from omnikick.kick.parameters import KickParameters, default_parameters, with_overrides
from omnikick.optimize.config import StudyConfig
from omnikick.optimize.spaces import get_space
from omnikick.optimize.study import run_study

#: The paper's seed values (paper §6, Table 1, row "Seed").
PAPER_SEED: dict[str, float] = {"kick.duration_s": 1.18, "kick.percent": 0.5,
                                "kick.via_x": 0.5, "kick.via_y": 0.5, "kick.via_z": 0.5}
RUNS: tuple[str, ...] = ("run1", "run2", "run3")


@dataclass(frozen=True)
class Table1Row:
    """One row of Table 1: the paper's columns, plus evaluations to 95 % of the best (ours only)."""

    run: str
    dimensions: int
    distance_m: float
    evaluations: int
    time_ms: float
    percent: float
    via_x: float
    via_y: float
    via_z: float
    evals_to_95pct: int | None = None


# Table 1 of Pena, Masterjohn, Visser, "An Omni-Directional Kick Engine for Humanoid Robots with
# Parameter Optimization" (§6, "Optimization results"; Webots, NAO), copied as data from
# shared/paper/pena-masterjohn-visser-omnidirectional-kick-engine.txt. "Num. Eval." is the paper's
# evaluation count; it does not state evaluations to 95 % of the best.
PAPER_TABLE1: tuple[Table1Row, ...] = (
    Table1Row("Seed", 0, 2.008, 0, 1180, 0.5, 0.5, 0.5, 0.5),
    Table1Row("1", 2, 2.124, 6516, 853, 0.46, 0.5, 0.5, 0.5),
    Table1Row("2", 3, 2.230, 10633, 1316, 0.53, 0.49, 0.49, 0.49),
    Table1Row("3", 5, 2.696, 320, 2273, 0.77, 0.1, 0.42, 0.44),
)

_HEADER = ("Run", "Dimensions", "Distance (m)", "Num. Eval.", "Evals to 95 %", "Time (ms)", "Percent",
           "X Via", "Y Via", "Z Via")


def paper_seed_parameters(base: KickParameters | None = None) -> KickParameters:
    """``base`` (package defaults if None) with the paper's seed values of the Table 1 fields."""
    return with_overrides(base or default_parameters(), PAPER_SEED)


def _row(run: str, dimensions: int, distance: float, evaluations: int, params: KickParameters,
         evals95: int | None) -> Table1Row:
    k = params.kick
    return Table1Row(run, dimensions, distance, evaluations, 1000.0 * k.duration_s, k.percent, k.via_x, k.via_y,
                     k.via_z, evals95)


def _cell(value: object, digits: int) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}f}" if math.isfinite(value) else "n/a"
    return str(value)


def _markdown_rows(rows: Sequence[Table1Row]) -> list[str]:
    lines = ["| " + " | ".join(_HEADER) + " |", "|" + "|".join("---" for _ in _HEADER) + "|"]
    for r in rows:
        cells = (r.run, r.dimensions, _cell(r.distance_m, 3), r.evaluations, _cell(r.evals_to_95pct, 0),
                 _cell(float(round(r.time_ms)), 0), _cell(r.percent, 2), _cell(r.via_x, 2), _cell(r.via_y, 2),
                 _cell(r.via_z, 2))
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return lines


def _gain(distance: float, seed: float) -> str:
    return f"{100.0 * (distance / seed - 1.0):+.0f} %" if seed > 0 and math.isfinite(distance) else "n/a"


def format_table1(ours: Sequence[Table1Row], paper: Sequence[Table1Row] = PAPER_TABLE1,
                  trials: int | None = None) -> str:
    """Markdown: our table, the paper's, and distance gains over the seed side by side."""
    lines = ["# Table 1, reproduced in omnikick's MuJoCo simulator", "",
             f"CMA-ES (Optuna CmaEsSampler), {trials} trials per run (the seed trial included), forward kick, "
             "from the paper's seed (T = 1.18 s, percent = 0.5, via fractions 0.5; other parameters: package "
             "defaults). Num. Eval. = evaluations run; Evals to 95 % = evaluations until the best so far first "
             "reached 95 % of the run's final best.", "", "## omnikick (MuJoCo)", "",
             *_markdown_rows(ours), "",
             "## Paper (Webots), Table 1", "", *_markdown_rows(paper), "",
             "## Gain over the seed", "",
             "| Run | omnikick distance (m) | omnikick gain | omnikick evals to 95 % | paper distance (m) "
             "| paper gain | paper Num. Eval. |",
             "|---|---|---|---|---|---|---|"]
    our_seed, paper_seed = ours[0].distance_m, paper[0].distance_m
    for mine, theirs in zip(ours[1:], paper[1:], strict=False):
        lines.append(f"| {mine.run} | {mine.distance_m:.3f} | {_gain(mine.distance_m, our_seed)} | "
                     f"{_cell(mine.evals_to_95pct, 0)} | {theirs.distance_m:.3f} | "
                     f"{_gain(theirs.distance_m, paper_seed)} | {theirs.evaluations} |")
    return "\n".join(lines) + "\n"


def table1(trials: int = 100, out: str | Path | None = "table1.md", study_root: str | Path | None = None,
           base: KickParameters | None = None, runs: Sequence[str] = RUNS, **study: Any) -> dict[str, Any]:
    """Run (or resume) the Table 1 studies and write the markdown table to ``out``.

    Args:
        trials: COMPLETE trials per run, the seed trial included.
        out: Markdown file to write (None: do not write).
        workers: Evaluation processes per study (default: all cores).
        study_root: Folder of the study folders ``run1``, ``run2``, ``run3`` (default:
            ``table1-studies`` beside ``out``, or in the working directory).
        base: Parameters under the paper's seed values (package defaults if None).
        runs: Which runs (a subset of ``run1``, ``run2``, ``run3``).
        study: More :class:`StudyConfig` fields for every run: ``seed`` (of the samplers and the simulator),
            ``workers`` (evaluation processes per study, default all cores), ``progress``, ``robust``, ``servos``.

    Returns:
        ``{"rows": [...], "paper": [...], "markdown": str, "out": str | None, "summaries": {run: summary}}``.

    """
    unknown = [run for run in runs if run not in RUNS]
    if unknown:
        raise OmnikickError(f"unknown Table 1 run {unknown[0]!r}; valid runs: {', '.join(RUNS)}")
    seed_params = paper_seed_parameters(base)
    out_path = Path(out) if out is not None else None
    root = Path(study_root) if study_root is not None else \
        (out_path.parent if out_path is not None else Path(".")) / "table1-studies"
    summaries: dict[str, dict[str, Any]] = {}
    for run in runs:
        summaries[run] = run_study(StudyConfig(run, trials, root / run, params=seed_params, **study))
    first = summaries[runs[0]]
    rows = [_row("Seed", 0, float(first["seed_distance_m"] or math.nan), 0, seed_params, None)]
    for run in runs:
        summary = summaries[run]
        space = get_space(run)
        best = summary["best_params"] or space.from_parameters(seed_params)
        params = seed_params if summary["best_is_seed"] else space.to_parameters(best, seed_params)
        rows.append(_row(run.removeprefix("run"), space.size, float(summary["best_distance_m"] or math.nan),
                         int(summary["trials_completed"]), params, summary["evals_to_95pct"]))
    markdown = format_table1(rows, trials=trials)
    if out_path is not None:
        _write_markdown(out_path, markdown)
    return {"rows": [asdict(r) for r in rows], "paper": [asdict(r) for r in PAPER_TABLE1], "markdown": markdown,
            "out": str(out_path) if out_path is not None else None, "summaries": summaries}


def _write_markdown(path: Path, text: str) -> None:
    """Write the table to ``path`` atomically, making its folder if needed."""
    from omnikick.report.atomic import write_text_atomic

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OmnikickError(f"cannot write {path}: {error.strerror or error}") from None
    write_text_atomic(path, text)
