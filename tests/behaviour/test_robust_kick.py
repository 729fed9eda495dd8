"""``examples/robust_kick.toml``, the best of a robust run 3 study over servos, directions and periods.

Its whole ``omnikick transfer`` set (280 kicks) held: 0 falls, every kick within 7.4° (README,
*Measured*). Here, through the same :func:`~omnikick.runs.transfer.transfer_one` the command runs:
the kicks where an earlier study's best went far off (the perturbed `simrobot` heel kicks at 12 ms,
32.0° and 11.1°, a period that study never tried) and the one this set misses most (`soft` 90° at
12 ms, perturbed), each still standing and within 10° of its direction; and its forward kick on the
default servo, further than the defaults' 2.76 m.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from omnikick.kick.parameters import default_parameters, load_parameters
from omnikick.runs.transfer import transfer_kicks, transfer_one

pytest.importorskip("mujoco")

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robust_kick.toml"


def _kick(servo: str, direction_deg: float, control_dt_s: float, perturb: bool) -> dict[str, object]:
    """The ``transfer`` kick of these fields (its index, so its perturbation seed, as the command's)."""
    kick = next(k for k in transfer_kicks() if k.servo.name == servo and k.direction_deg == direction_deg
                and k.control_dt_s == control_dt_s and k.perturb == perturb)
    return transfer_one(kick, load_parameters(EXAMPLE), seed=0)


def test_the_example_is_five_kick_fields_over_the_defaults() -> None:
    params, defaults = load_parameters(EXAMPLE), default_parameters()
    assert params.balance == defaults.balance and params.foot == defaults.foot
    assert params.kick != defaults.kick


@pytest.mark.parametrize(("servo", "direction_deg"), [("simrobot", 135.0), ("simrobot", 180.0), ("soft", 90.0)])
def test_the_hard_kicks_stand_and_go_where_they_are_asked(servo: str, direction_deg: float) -> None:
    record = _kick(servo, direction_deg, 0.012, True)
    assert "error" not in record, record
    assert record["fell"] is False
    assert float(record["direction_error_deg"]) < 10.0  # type: ignore[arg-type]
    assert float(record["ball_distance_m"]) > 0.3  # type: ignore[arg-type]


def test_its_forward_kick_goes_further_than_the_defaults() -> None:
    record = _kick("datasheet", 0.0, 0.01, False)
    assert record["fell"] is False and record["ground_strike"] is False
    assert float(record["ball_distance_m"]) > 3.0  # type: ignore[arg-type]  # the defaults: 2.76 m
    assert float(record["direction_error_deg"]) < 5.0  # type: ignore[arg-type]
