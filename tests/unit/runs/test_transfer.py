"""``omnikick transfer``: the kick set, its summary, and one real run through the command line."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

from omnikick.errors import ParameterError
from omnikick.runs.transfer import TRANSFER_METRICS, summarize_transfer, transfer_kicks

CLI = [sys.executable, "-m", "omnikick.cli"]


def test_the_kick_set_is_the_product_of_its_axes() -> None:
    kicks = transfer_kicks((0.0, 90.0), ("datasheet", "hulks"), (0.01, 0.012), (False, True))
    assert len(kicks) == 16 and [k.index for k in kicks] == list(range(16))
    assert {(k.servo.name, k.direction_deg, k.control_dt_s, k.perturb) for k in kicks} == {
        (s, d, p, on) for s in ("datasheet", "hulks") for d in (0.0, 90.0) for p in (0.01, 0.012)
        for on in (False, True)}
    with pytest.raises(ParameterError, match="unknown servo 'nao'"):
        transfer_kicks((0.0,), ("nao",))
    with pytest.raises(ParameterError, match="finite"):
        transfer_kicks((math.nan,))


def test_summary_counts_falls_apart_and_the_smallest_forward_distance() -> None:
    rows = [
        {"servo": "a", "direction_deg": 0.0, "control_dt_s": 0.01, "perturb": False, "fell": False,
         "ball_distance_m": 2.5, "direction_error_deg": 1.0},
        {"servo": "a", "direction_deg": 0.0, "control_dt_s": 0.012, "perturb": False, "fell": True,
         "ball_distance_m": 1.5, "direction_error_deg": 4.0},
        {"servo": "a", "direction_deg": 0.0, "control_dt_s": 0.01, "perturb": True, "fell": True,
         "ball_distance_m": 0.5, "direction_error_deg": 2.0},
        {"servo": "b", "direction_deg": 90.0, "control_dt_s": 0.01, "perturb": False, "fell": False,
         "ball_distance_m": 0.9, "direction_error_deg": 12.0},
        {"servo": "b", "direction_deg": 0.0, "control_dt_s": 0.01, "perturb": False, "error": "refused"},
    ]
    s = summarize_transfer(rows)
    assert (s["kicks"], s["failed_episodes"], s["falls"], s["kicks_perturbed"], s["falls_perturbed"]) == (4, 1, 1, 1, 1)
    assert s["max_direction_error_deg"] == 12.0
    assert s["by_servo"]["a"] == {"kicks": 3, "falls": 1, "falls_perturbed": 1, "min_forward_distance_m": 1.5,
                                  "max_direction_error_deg": 4.0}
    assert s["by_servo"]["b"]["falls"] == 0 and math.isnan(s["by_servo"]["b"]["min_forward_distance_m"])


def test_transfer_command_runs_the_set_and_names_every_profile(tmp_path: Path) -> None:
    """A small set through the command: one JSON object, every kick's keys, the file resumed on a rerun."""
    out = tmp_path / "transfer.json"
    args = [*CLI, "transfer", "--directions", "0", "--servo", "datasheet", "soft", "--workers", "2", "--json",
            "--out", str(out)]
    first = subprocess.run(args, capture_output=True, text=True, timeout=600)
    assert first.returncode == 0, first.stderr
    result = json.loads(first.stdout)
    assert set(result) == {"kicks", "summary"} and len(result["kicks"]) == 8
    for kick in result["kicks"]:
        assert {"servo", "direction_deg", "control_dt_s", "perturb", *TRANSFER_METRICS} <= set(kick)
        assert not kick["fell"] and kick["direction_error_deg"] < 10.0
        assert 0.0 < kick["peak_torque_ratio"] <= 1.0 + 1e-9  # the current limit caps every torque
    assert set(result["summary"]["by_servo"]) == {"datasheet", "soft"} and result["summary"]["falls"] == 0
    assert result["summary"]["by_servo"]["datasheet"]["min_forward_distance_m"] > 1.5
    again = subprocess.run(args, capture_output=True, text=True, timeout=120)  # resumed: nothing to run
    assert again.returncode == 0 and json.loads(again.stdout)["kicks"] == result["kicks"]
    other = subprocess.run([*CLI, "transfer", "--directions", "90", "--servo", "datasheet", "--out", str(out)],
                           capture_output=True, text=True, timeout=120)
    assert other.returncode == 2 and "other options" in other.stderr and len(other.stderr.strip().splitlines()) == 1
