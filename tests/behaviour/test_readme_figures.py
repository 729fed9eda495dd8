"""The README's *Measured* figures are what its commands print.

For each row of the README's first *Measured* table checked here, the row's command is run as
written in its last column (with ``--json``), and every figure the check names is formatted from
that output the way the README writes it: the README must hold exactly that text in the row. A
changed default that moves a figure fails here until the README says the new figure.
"""

from __future__ import annotations

import json
import shlex
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

README = Path(__file__).resolve().parents[2] / "README.md"
Output = dict[str, Any]


def measured_rows() -> dict[str, tuple[str, str]]:
    """``what`` → (figure, command) of the rows of the README's *Measured* tables."""
    rows: dict[str, tuple[str, str]] = {}
    inside = False
    for line in README.read_text(encoding="utf-8").splitlines():
        if line.startswith("## "):
            inside = line.strip() == "## Measured"
        if inside and line.startswith("| ") and not line.startswith("| what") and line.count(" | ") >= 2:
            what, figure, command = (cell.strip() for cell in line.strip().strip("|").split(" | ", 2))
            rows.setdefault(what, (figure, command))
    return rows


def _run(command: str) -> Output:
    """Run one ``omnikick …`` command of the README (its first backquoted one) and parse its JSON."""
    words = shlex.split(command.split("`")[1])
    assert words[0] == "omnikick", command
    if "--json" not in words:
        words.append("--json")
    script = Path(sys.executable).parent / "omnikick"  # this checkout's, as the README's commands run it
    done = subprocess.run([str(script), *words[1:]], capture_output=True, text=True, timeout=900, check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


def _cm(value: float) -> str:
    return f"{100 * value:.2f}"


def _forward(m: Output) -> list[str]:
    return [f"{m['ball_distance_m']:.2f} m, direction error {m['direction_error_deg']:.1f}°",
            "no fall" if not m["fell"] else "fell",
            "no ground strike" if not m["ground_strike"] else "ground strike",
            f"foot at {m['foot_speed_at_contact_mps']:.2f} m/s on the ball",
            f"ZMP error max {_cm(m['zmp_error_max_m'])} cm / RMS {_cm(m['zmp_error_rms_m'])} cm",
            f"true centre of pressure {_cm(m['cop_error_max_m'])} / {_cm(m['cop_error_rms_m'])} cm",
            f"{_cm(m['zmp_error_max_outside_impact_m'])} / {_cm(m['cop_error_max_outside_impact_m'])} cm outside",
            f"CoM error max {_cm(m['com_error_max_m'])} cm",
            f"peak torque {m['peak_torque_ratio']:.2f} of stall, peak speed {m['peak_speed_ratio']:.2f} of no-load",
            f"RMS torque {m['rms_torque_ratio']:.2f} ×"]


def _stand(m: Output) -> list[str]:
    return ["no fall" if not m["fell"] else "fell", f"torso height {m['torso_height_m']:.3f} m"]


def _ranges(rows: list[Output], low: float, high: float) -> str:
    chosen = [r["ball_distance_m"] for r in rows if low <= abs(r["direction_deg"]) <= high]
    return f"{min(chosen):.2f}–{max(chosen):.2f} m"


def _sweep(out: Output) -> list[str]:
    s, rows = out["summary"], out["directions"]
    return [f"{s['falls']} falls, {s['ground_strikes']} ground strikes",
            f"direction error ≤ {s['max_abs_direction_error_deg']:.1f}°",
            f"front kicks (−60°…60°) {_ranges(rows, 0.0, 60.0)}",
            f"side kicks (±75°…±120°) {_ranges(rows, 75.0, 120.0)}",
            f"heel kicks (±135°…180°) {_ranges(rows, 135.0, 180.0)}"]


#: README row → the phrases its command's output must give.
CHECKS: dict[str, Callable[[Output], list[str]]] = {
    "standing 10 s ‡": _stand,
    "forward kick ‡": _forward,
    "sweep, 24 directions ‡": _sweep,
}

SERVO_ROW = "forward kick on each servo ‡"


def _on_servo(name: str, m: Output) -> str:
    distance = f"`{name}` {m['ball_distance_m']:.2f} m"
    return distance if name == "datasheet" else f"{distance} (ZMP error max {_cm(m['zmp_error_max_m'])} cm)"


def test_the_checked_rows_are_in_the_readme() -> None:
    checked = {*CHECKS, SERVO_ROW}
    assert checked <= set(measured_rows()), sorted(checked - set(measured_rows()))


@pytest.mark.parametrize("what", sorted(CHECKS))
def test_a_readme_figure_is_what_its_command_prints(what: str) -> None:
    figure, command = measured_rows()[what]
    missing = [phrase for phrase in CHECKS[what](_run(command)) if phrase not in figure]
    assert not missing, f"the README's row {what!r} does not say {missing}; it says: {figure}"


@pytest.mark.parametrize("servo", ["datasheet", "soft", "stiff", "legacy"])
def test_the_forward_kick_on_each_servo_is_what_its_command_prints(servo: str) -> None:
    """The row's first sentence, one profile at a time: its command with NAME replaced by the profile."""
    figure, command = measured_rows()[SERVO_ROW]
    assert "--servo NAME" in command, command
    phrase = _on_servo(servo, _run(command.replace("NAME", servo)))
    assert phrase in figure.split(";")[0], f"the README's row {SERVO_ROW!r} does not say {phrase!r}; it says: {figure}"
