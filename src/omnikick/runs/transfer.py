"""``omnikick transfer``: the same kicks under every servo profile, control period and perturbation setting.

A kick tuned on one simulated servo may not hold on another, or on the robot. This
runs one kick set (by default 0, ±30, ±45, ±90, ±135 and 180°) under each servo
profile of :mod:`omnikick.robot.servos`, at the simulator's 10 ms and the NAO's 12 ms
control period, with the perturbations of ``omnikick stress`` off and at their
defaults (``perturb``), and reports per kick whether it fell, how far and where the
ball went, the largest centre-of-pressure error and the servos' load against their
ratings (:class:`omnikick.runs.episode.EpisodeMetrics`).

Every kick of a perturbed set has its own simulator seed, ``seed`` + its index in
the set, so that a run is repeatable and the perturbations differ from kick to kick.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from omnikick.errors import OmnikickError, ParameterError
from omnikick.kick.parameters import KickParameters
from omnikick.report.atomic import write_json_atomic
from omnikick.robot.servos import SERVO_PROFILES, ServoProfile, servo_profile
from omnikick.runs.parallel import map_unordered
from omnikick.runs.records import code_options, params_digest, read_record, resume_notice

Record = dict[str, Any]

#: The default kick set [deg].
TRANSFER_DIRECTIONS_DEG: tuple[float, ...] = (0.0, 30.0, -30.0, 45.0, -45.0, 90.0, -90.0, 135.0, -135.0, 180.0)
#: The control periods [s]: the simulator's default and the NAO V6's LoLA cycle.
TRANSFER_PERIODS_S: tuple[float, ...] = (0.01, 0.012)
#: The metrics kept per kick (with servo, direction_deg, control_dt_s, perturb).
TRANSFER_METRICS: tuple[str, ...] = ("fell", "ball_distance_m", "direction_error_deg", "cop_error_max_m",
                                     "peak_torque_ratio", "peak_speed_ratio", "rms_torque_ratio", "ground_strike")
#: A kick within this many degrees of straight ahead counts as forward for ``min_forward_distance_m``.
FORWARD_DEG = 0.0


@dataclasses.dataclass(frozen=True)
class TransferKick:
    """One kick of the set: its profile, direction, period and whether the perturbations are on."""

    index: int
    servo: ServoProfile
    direction_deg: float
    control_dt_s: float
    perturb: bool


def transfer_kicks(directions: Sequence[float] = TRANSFER_DIRECTIONS_DEG,
                   servos: Sequence[str | ServoProfile] = SERVO_PROFILES,
                   periods: Sequence[float] = TRANSFER_PERIODS_S,
                   perturb: Sequence[bool] = (False, True)) -> list[TransferKick]:
    """The kick set, profile by profile, then period, perturbation and direction."""
    if not directions or not servos or not periods or not perturb:
        raise ParameterError("transfer needs at least one direction, servo profile, period and perturbation setting",
                             field="directions")
    for d in directions:
        if not math.isfinite(d):
            raise ParameterError(f"direction {d!r} is not a finite number of degrees", field="directions")
    profiles = [servo_profile(s) for s in servos]
    combos = itertools.product(profiles, periods, perturb, directions)
    return [TransferKick(i, s, float(d), float(p), bool(on)) for i, (s, p, on, d) in enumerate(combos)]


def transfer_one(kick: TransferKick, params: KickParameters | None, seed: int) -> Record:
    """One kick of the set: its key fields and :data:`TRANSFER_METRICS` (an ``error`` entry if it was refused)."""
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import kick_sim_factory, run_kick

    record: Record = {"index": kick.index, "servo": kick.servo.name, "direction_deg": kick.direction_deg,
                      "control_dt_s": kick.control_dt_s, "perturb": kick.perturb}
    try:
        metrics = run_kick(KickRequest(kick.direction_deg), params, seed=seed + kick.index if kick.perturb else seed,
                           sim_factory=kick_sim_factory(1.0 if kick.perturb else 0.0),
                           control_dt_s=kick.control_dt_s, servo=kick.servo).metrics
    except OmnikickError as error:
        return {**record, "error": str(error)}
    return {**record, **{key: metrics[key] for key in TRANSFER_METRICS}}


def _number(record: Record, key: str) -> float:
    value = record.get(key)
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else math.nan


def summarize_transfer(records: Sequence[Record]) -> dict[str, Any]:
    """``falls`` (perturbations off), ``falls_perturbed``, the worst direction error, and ``by_servo``.

    ``by_servo[name]``: its kicks, ``falls``, ``falls_perturbed`` and the smallest distance of its forward
    kicks (``min_forward_distance_m``, over both periods, perturbations off).
    """
    kicks = [r for r in records if "error" not in r]
    calm = [r for r in kicks if not r.get("perturb")]
    shaken = [r for r in kicks if r.get("perturb")]
    errors = [e for e in (_number(r, "direction_error_deg") for r in kicks) if math.isfinite(e)]
    by_servo: dict[str, dict[str, Any]] = {}
    for name in dict.fromkeys(str(r.get("servo")) for r in records):
        mine = [r for r in kicks if r.get("servo") == name]
        forward = [_number(r, "ball_distance_m") for r in mine
                   if not r.get("perturb") and abs(_number(r, "direction_deg") - FORWARD_DEG) < 1e-9]
        by_servo[name] = {
            "kicks": len(mine),
            "falls": sum(bool(r.get("fell")) for r in mine if not r.get("perturb")),
            "falls_perturbed": sum(bool(r.get("fell")) for r in mine if r.get("perturb")),
            "min_forward_distance_m": min((d for d in forward if math.isfinite(d)), default=math.nan),
            "max_direction_error_deg": max((_number(r, "direction_error_deg") for r in mine), default=math.nan),
        }
    return {
        "kicks": len(kicks),
        "failed_episodes": len(records) - len(kicks),
        "falls": sum(bool(r.get("fell")) for r in calm),
        "kicks_perturbed": len(shaken),
        "falls_perturbed": sum(bool(r.get("fell")) for r in shaken),
        "max_direction_error_deg": max(errors, default=math.nan),
        "by_servo": by_servo,
    }


def run_transfer(kicks: Sequence[TransferKick], params: KickParameters | None = None, seed: int = 0,
                 workers: int | None = None, out: str | Path | None = None, progress: bool = True,
                 on_result: Callable[[list[Record]], None] | None = None) -> dict[str, Any]:
    """Run the kick set and return ``{"kicks": [...], "summary": {...}}`` (kicks in set order).

    ``out``: a JSON file rewritten atomically after every kick; one made with the same set, parameters and
    seed is resumed (its kicks are not run again), one made with other options refused.
    A KeyboardInterrupt propagates once ``out`` holds every finished kick.
    """
    from tqdm import tqdm

    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ParameterError(f"workers must be >= 1, got {workers}", field="workers")
    kick_set = [[dataclasses.asdict(k.servo), k.direction_deg, k.control_dt_s, k.perturb] for k in kicks]
    options = {"seed": seed, "params_digest": params_digest(params), "kicks": len(kicks),
               "servos": list(dict.fromkeys(k.servo.name for k in kicks)),
               "kick_set_digest": hashlib.sha256(json.dumps(kick_set, sort_keys=True).encode()).hexdigest()[:16],
               **code_options()}
    finished: dict[int, Record] = {}
    file = Path(out) if out is not None else None
    if file is not None:
        record = read_record(file, "transfer", options)
        finished = {int(r["index"]): r for r in (record or {}).get("kicks", [])
                    if isinstance(r, dict) and isinstance(r.get("index"), int) and 0 <= r["index"] < len(kicks)}
        if progress:
            resume_notice(file, "transfer", len(finished), len(kicks))

    def ordered() -> list[Record]:
        return [finished[i] for i in sorted(finished)]

    def payload(complete: bool) -> dict[str, Any]:
        rows = ordered()
        return {"kind": "transfer", "options": options, "complete": complete, "kicks": rows,
                "summary": summarize_transfer(rows)}

    def save(complete: bool) -> None:
        if file is not None:
            write_json_atomic(file, payload(complete))

    save(complete=len(finished) == len(kicks))  # an unwritable --out fails now, not after the first kick
    todo = [k for k in kicks if k.index not in finished]
    bar = tqdm(total=len(kicks), initial=len(finished), unit="kick", desc="transfer",
               disable=None if progress else True)
    try:
        for _, record in map_unordered(transfer_one, [(k, params, seed) for k in todo], workers):
            finished[int(record["index"])] = record
            save(complete=len(finished) == len(kicks))
            bar.update(1)
            bar.set_postfix(falls=sum(bool(r.get("fell")) for r in finished.values()))
            if on_result is not None:
                on_result(ordered())
    finally:
        bar.close()
    return {"kicks": ordered(), "summary": summarize_transfer(ordered())}


def format_transfer(result: dict[str, Any]) -> str:
    """The per-kick table and the per-profile summary, as text."""
    from omnikick.report.output import format_value

    head = (f"{'servo':<10} {'dir':>6} {'dt':>6} {'pert':>4} {'fell':>5} {'dist m':>7} {'err°':>6} {'CoP cm':>7} "
            f"{'τ/τs':>5} {'ω/ω0':>5} {'rms':>5}")
    lines = [head]
    for r in result["kicks"]:
        if "error" in r:
            lines.append(f"{r['servo']:<10} {r['direction_deg']:>6.0f} {r['control_dt_s'] * 1000:>4.0f}ms "
                         f"{'on' if r['perturb'] else 'off':>4} error: {r['error']}")
            continue
        lines.append(f"{r['servo']:<10} {r['direction_deg']:>6.0f} {r['control_dt_s'] * 1000:>4.0f}ms "
                     f"{'on' if r['perturb'] else 'off':>4} {'FELL' if r['fell'] else 'no':>5} "
                     f"{_number(r, 'ball_distance_m'):>7.2f} {_number(r, 'direction_error_deg'):>6.1f} "
                     f"{_number(r, 'cop_error_max_m') * 100:>7.1f} {_number(r, 'peak_torque_ratio'):>5.2f} "
                     f"{_number(r, 'peak_speed_ratio'):>5.2f} {_number(r, 'rms_torque_ratio'):>5.2f}")
    s = result["summary"]
    lines.append("")
    lines.append(f"falls: {s['falls']} of {s['kicks'] - s['kicks_perturbed']} (perturbations off), "
                 f"{s['falls_perturbed']} of {s['kicks_perturbed']} (on); largest direction error "
                 f"{format_value(s['max_direction_error_deg'])}°")
    for name, row in s["by_servo"].items():
        lines.append(f"  {name:<10} falls {row['falls']} (+{row['falls_perturbed']} perturbed), smallest forward "
                     f"distance {format_value(row['min_forward_distance_m'])} m")
    return "\n".join(lines)
