"""``omnikick stress``: many kicks with random directions and ball positions, perturbations on.

Each kick ``i`` of a run with seed ``S`` has its own *kick seed*
(:func:`kick_seed`, from ``(S, i)`` only), and everything random about that
kick comes from the kick seed alone: the direction (uniform in [−180, 180)
deg), the ball position (the planner's natural spot for that direction plus an
offset uniform in a disc of radius :data:`BALL_OFFSET_RADIUS_M`, redrawn while
the planner says it is out of reach) and, through the simulator seed, every
perturbation (:mod:`omnikick.sim.perturbations` at ``level`` × the defaults).
So a kick is replayed from its direction, ball and kick seed alone —
:func:`replay_kick`, or on the command line::

    omnikick kick --direction D --ball X Y --seed KICK_SEED --perturb LEVEL

(numbers printed with ``repr`` so that they round-trip exactly).

Kicks run in worker processes; with ``--out`` the results file is rewritten
atomically (:mod:`omnikick.report.atomic`) after every finished kick, so Ctrl-C or a
crash keeps everything finished (the CLI exits with 130 on Ctrl-C).
"""

from __future__ import annotations

import dataclasses
import math
import os
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np

from omnikick.errors import OmnikickError, OutOfReachError, ParameterError
from omnikick.robot.servos import DEFAULT_SERVO, SERVO_PROFILES, ServoProfile, servo_profile
from omnikick.runs.episode import kick_sim_factory
from omnikick.runs.parallel import map_unordered
from omnikick.runs.records import code_options, params_digest, read_record, resume_notice

if TYPE_CHECKING:

    from omnikick.kick.parameters import KickParameters
    from omnikick.kick.planner import KickPlanner
    from omnikick.runs.episode import EpisodeResult

Record = dict[str, Any]
R = TypeVar("R")

#: Radius of the disc around the planner's natural ball spot the stress balls are drawn from [m].
BALL_OFFSET_RADIUS_M = 0.03
#: Draws of a ball offset before falling back to the natural spot.
BALL_DRAWS = 20
#: How many of the worst kicks the summary lists.
WORST_COUNT = 5
#: The direction error a "good" kick stays within [deg] (issue 5).
DIRECTION_TOLERANCE_DEG = 10.0
_SEED_SALT = 0x5EED  # last entropy word of the kick-seed derivation (non-zero: see numpy's SeedSequence padding)
_CASE_STREAM = 101  # stream of the kick's own draws; the simulator uses streams 1–4 of the same seed


@dataclass(frozen=True)
class StressCase:
    """One randomized kick: everything needed to run or replay it.

    Attributes:
        index: position in the stress run.
        seed: the kick seed (simulator seed and source of this case's draws), ≥ 0.
        direction_deg: requested kick direction [deg].
        ball_xy_m: requested ball position in the ground frame [m].

    """

    index: int
    seed: int
    direction_deg: float
    ball_xy_m: tuple[float, float]

    def replay_command(self, level: float, params_path: str | None = None, servo: str = DEFAULT_SERVO) -> str:
        """The ``omnikick kick`` command line that replays this kick exactly (``servo``: a profile's name)."""
        words = ["omnikick", "kick", "--direction", repr(self.direction_deg), "--ball", repr(self.ball_xy_m[0]),
                 repr(self.ball_xy_m[1]), "--seed", str(self.seed), "--perturb", repr(float(level))]
        words += ["--servo", servo if servo in SERVO_PROFILES else f"{servo}.json"]
        if params_path is not None:
            words += ["--params", params_path]
        return shlex.join(words)


def kick_seed(run_seed: int, index: int) -> int:
    """The seed of kick ``index`` of a stress run with seed ``run_seed`` (31-bit, ≥ 0)."""
    if run_seed < 0 or index < 0:
        raise ParameterError(f"stress seed and kick index must be >= 0, got {run_seed} and {index}", field="seed")
    state = np.random.SeedSequence([run_seed, index, _SEED_SALT]).generate_state(1)[0]
    return int(state) & 0x7FFF_FFFF


@cache
def _planner(params: KickParameters | None) -> KickPlanner:
    """A planner for the default robot and ``params`` (one per worker process and parameter set)."""
    from omnikick.kick.engine import KickEngine

    return KickEngine(None, params).planner


def draw_case(index: int, seed: int, params: KickParameters | None = None) -> StressCase:
    """The random kick of kick seed ``seed``: direction, then a reachable ball near the natural spot."""
    from omnikick.kick.planner import KickRequest

    rng = np.random.default_rng([seed, _CASE_STREAM])
    direction = float(rng.uniform(-180.0, 180.0))
    planner = _planner(params)
    natural = planner.plan(KickRequest(direction)).ball_xy_m
    for _ in range(BALL_DRAWS):
        radius = BALL_OFFSET_RADIUS_M * math.sqrt(rng.uniform())  # uniform in the disc
        angle = rng.uniform(-math.pi, math.pi)
        ball = (float(natural[0] + radius * math.cos(angle)), float(natural[1] + radius * math.sin(angle)))
        try:
            planner.plan(KickRequest(direction, ball))
        except OutOfReachError:
            continue
        return StressCase(index, seed, direction, ball)
    return StressCase(index, seed, direction, (float(natural[0]), float(natural[1])))


def replay_kick(direction_deg: float, ball_xy_m: tuple[float, float] | None, seed: int, level: float = 1.0,
                params: KickParameters | None = None, **episode: Any) -> EpisodeResult:
    """One kick with the perturbations at ``level`` × the defaults, seeded by ``seed``: a stress kick replayed.

    ``episode``: more keywords of :func:`omnikick.runs.episode.run_kick` (``record``, ``servo``, ``control_dt_s``).
    """
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import run_kick

    request = KickRequest(direction_deg, ball_xy_m)
    return run_kick(request, params, seed=seed, sim_factory=kick_sim_factory(level), **episode)


def run_case(case: StressCase, level: float, params: KickParameters | None = None,
             servo: str | ServoProfile = DEFAULT_SERVO) -> Record:
    """The metrics of one stress kick, with its case; an :class:`OmnikickError` becomes an ``error`` entry."""
    record: Record = {"index": case.index, "seed": case.seed, "direction_deg": case.direction_deg,
                      "request_ball_xy_m": list(case.ball_xy_m)}
    try:
        metrics = replay_kick(case.direction_deg, case.ball_xy_m, case.seed, level, params, servo=servo).metrics
    except OmnikickError as error:
        record["error"] = str(error)
        return record
    return {**metrics, **record}


def _stress_one(index: int, run_seed: int, level: float, params: KickParameters | None,
                servo: ServoProfile) -> Record:
    """Draw and run kick ``index`` (in a worker process)."""
    seed = kick_seed(run_seed, index)
    try:
        case = draw_case(index, seed, params)
    except OmnikickError as error:
        return {"index": index, "seed": seed, "error": str(error)}
    return run_case(case, level, params, servo)


# -- summary --------------------------------------------------------------------------------------
def _finite(records: Sequence[Record], key: str) -> np.ndarray:
    values = [r.get(key) for r in records]
    return np.array([float(v) for v in values if isinstance(v, int | float) and not isinstance(v, bool)
                     and math.isfinite(v)])


def _percentiles(values: np.ndarray, name: str, unit: str, extreme: str) -> dict[str, float]:
    """``<name>_median_<unit>``, ``_p5_``, ``_p95_`` and ``_max_``/``_min_`` (NaN without values)."""
    if values.size == 0:
        p5 = median = p95 = ext = math.nan
    else:
        p5, median, p95 = (float(v) for v in np.percentile(values, [5.0, 50.0, 95.0]))
        ext = float(values.max() if extreme == "max" else values.min())
    return {f"{name}_median_{unit}": median, f"{name}_p5_{unit}": p5, f"{name}_p95_{unit}": p95,
            f"{name}_{extreme}_{unit}": ext}


def summarize(records: Sequence[Record]) -> dict[str, Any]:
    """Fall rate, the distributions (median, p5, p95, worst) and the share within 10° of the finished kicks."""
    kicks = [r for r in records if "error" not in r]
    falls = sum(bool(r.get("fell")) for r in kicks)
    errors = _finite(kicks, "direction_error_deg")
    within = sum(1 for r in kicks if isinstance(r.get("direction_error_deg"), int | float)
                 and float(r["direction_error_deg"]) <= DIRECTION_TOLERANCE_DEG)
    return {
        "kicks": len(kicks),
        "failed_episodes": len(records) - len(kicks),
        "falls": falls,
        "fall_rate": falls / len(kicks) if kicks else math.nan,
        "within_10deg_fraction": within / len(kicks) if kicks else math.nan,
        "ground_strikes": sum(bool(r.get("ground_strike")) for r in kicks),
        "recovery_steps": sum(r.get("recovery_step", "none") != "none" for r in kicks),
        **_percentiles(errors, "direction_error", "deg", "max"),
        **_percentiles(_finite(kicks, "ball_distance_m"), "ball_distance", "m", "min"),
        **_percentiles(_finite(kicks, "zmp_error_max_m"), "zmp_error_max", "m", "max"),
    }


def _badness(record: Record) -> tuple[int, int, float, float]:
    """Sort key, worst first when sorted in reverse: failed, fell, direction error, −distance."""
    error = record.get("direction_error_deg")
    distance = record.get("ball_distance_m")
    return ("error" in record, bool(record.get("fell")),
            float(error) if isinstance(error, int | float) and math.isfinite(error) else 180.0,
            -float(distance) if isinstance(distance, int | float) and math.isfinite(distance) else 0.0)  # type: ignore[return-value]


def worst_cases(records: Sequence[Record], level: float, params_path: str | None = None,
                count: int = WORST_COUNT) -> list[Record]:
    """The ``count`` worst kicks (failed, fallen, then largest direction error) with their replay commands."""
    out: list[Record] = []
    for r in sorted(records, key=_badness, reverse=True)[:count]:
        entry: Record = {k: r[k] for k in ("index", "seed", "direction_deg", "request_ball_xy_m", "fell",
                                   "direction_error_deg", "ball_distance_m", "zmp_error_max_m", "error") if k in r}
        if "direction_deg" in r and "request_ball_xy_m" in r:
            case = StressCase(int(r["index"]), int(r["seed"]), float(r["direction_deg"]),
                              (float(r["request_ball_xy_m"][0]), float(r["request_ball_xy_m"][1])))
            entry["replay"] = case.replay_command(level, params_path, str(r.get("servo", DEFAULT_SERVO)))
        out.append(entry)
    return out


# -- running ----------------------------------------------------------------------------------------
def run_stress(kicks: int, seed: int = 0, level: float = 1.0, params: KickParameters | str | Path | None = None,
               workers: int | None = None, out: str | Path | None = None, progress: bool = True,
               servo: str | ServoProfile = DEFAULT_SERVO) -> dict[str, Any]:
    """Run a stress test and return ``{"summary", "worst", "kicks", …}`` (the ``--out`` file's content).

    Args:
        kicks: number of kicks, ≥ 1.
        seed: run seed (≥ 0); kick ``i`` uses :func:`kick_seed` ``(seed, i)``.
        level: perturbation level, a multiple of the defaults of :class:`~omnikick.sim.perturbations.Perturbations`.
        params: kick parameters (package defaults if None), or a parameter file (TOML, laid over the
            defaults; its path goes into the replay commands).
        workers: worker processes (default ``os.cpu_count()``).
        out: JSON file rewritten atomically after every finished kick; an existing one made with the same seed,
            level and parameters is resumed (its kicks are kept and not run again; ``kicks`` may be more than
            before), one made with other options refused (:mod:`omnikick.runs.records`).
        progress: a tqdm progress bar on stderr (shown only on a terminal).
        servo: the simulated servo profile (or its name).

    A KeyboardInterrupt propagates once ``out`` holds every finished kick.

    """
    from tqdm import tqdm

    from omnikick.report.atomic import write_json_atomic
    from omnikick.sim.perturbations import Perturbations

    if kicks < 1:
        raise ParameterError(f"kicks must be >= 1, got {kicks}", field="kicks")
    params_path = None
    if isinstance(params, str | Path):
        from omnikick.kick.parameters import load_parameters

        params_path, params = str(params), load_parameters(params)
    if seed < 0:
        raise ParameterError(f"stress seed must be >= 0, got {seed}", field="seed")
    perturbations = Perturbations().scaled(level)  # validates the level
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ParameterError(f"workers must be >= 1, got {workers}", field="workers")
    profile = servo_profile(servo)
    options = {"seed": seed, "level": level, "params_digest": params_digest(params),
               "servo": dataclasses.asdict(profile), **code_options()}
    finished: dict[int, Record] = {}
    if out is not None:  # resume: keep the kicks a previous run with the same options finished
        record = read_record(out, "stress", options)
        rows = [row for row in (record or {}).get("kicks", [])
                if isinstance(row, dict) and isinstance(row.get("index"), int) and row["index"] >= 0]
        beyond = sorted({int(row["index"]) for row in rows if row["index"] >= kicks})
        if beyond:  # a shorter run would drop them from the file: never lose finished kicks
            raise OmnikickError(f"--out {out} holds {len(rows)} finished kicks, {len(beyond)} of them beyond "
                                f"--kicks {kicks} (up to kick {beyond[-1] + 1}); ask for at least {beyond[-1] + 1} "
                                f"kicks to resume it; choose another --out or move the file away")
        finished = {int(row["index"]): row for row in rows}
        if progress:
            resume_notice(out, "stress", len(finished), kicks)

    def payload(complete: bool) -> dict[str, Any]:
        rows = [finished[i] for i in sorted(finished)]
        return {"kind": "stress", "options": options, "seed": seed, "level": level, "servo": profile.name,
                "kicks_requested": kicks,
                "complete": complete,
                "params": params_path, "perturbations": dataclasses.asdict(perturbations),
                "summary": summarize(rows), "worst": worst_cases(rows, level, params_path), "kicks": rows}

    def save(complete: bool) -> None:
        if out is not None:
            write_json_atomic(out, payload(complete))

    save(complete=len(finished) == kicks)  # an unwritable --out fails now, not after the first kick
    bar = tqdm(total=kicks, initial=len(finished), unit="kick", desc="stress", disable=None if progress else True)
    todo = [i for i in range(kicks) if i not in finished]
    try:
        for k, record in map_unordered(_stress_one, [(i, seed, level, params, profile) for i in todo], workers):
            index = todo[k]
            finished[index] = record
            save(complete=len(finished) == kicks)
            bar.update(1)
            falls = sum(bool(r.get("fell")) for r in finished.values())
            bar.set_postfix(falls=falls)
    finally:
        bar.close()
    return payload(complete=True)


# -- command line ------------------------------------------------------------------------------------
def format_stress(result: Mapping[str, Any]) -> str:
    """The summary table and the worst cases with their replay commands."""
    from omnikick.report.output import format_table, format_value

    lines = [f"stress: {result['kicks_requested']} kicks, seed {result['seed']}, perturbation level {result['level']}",
             format_table(result["summary"]), "", "worst cases"]
    for w in result["worst"]:
        if "error" in w:
            lines.append(f"  #{w['index']} seed {w['seed']}: error: {w['error']}")
        else:
            lines.append(f"  #{w['index']} fell {format_value(w.get('fell'))}, direction error "
                         f"{format_value(w.get('direction_error_deg'))} deg, distance "
                         f"{format_value(w.get('ball_distance_m'))} m")
        if "replay" in w:
            lines.append(f"    {w['replay']}")
    return "\n".join(lines)
