"""``EpisodeMetrics``: a typed record that reads as a mapping, every field documented with its unit."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from omnikick.report.output import dumps_json
from omnikick.runs.episode import METRIC_KEYS, EpisodeMetrics

UNITS = ("_m", "_deg", "_s", "_mps", "_j", "_ratio")  # _ratio: dimensionless, a quantity ÷ its rating


def _example() -> EpisodeMetrics:
    values: dict[str, object] = {}
    for f in dataclasses.fields(EpisodeMetrics):
        values[f.name] = {"bool": True, "str": "none", "float": 1.5}[str(f.type)]
    values["zmp_error_rms_m"] = math.nan
    return EpisodeMetrics(**values)  # type: ignore[arg-type]


def test_metrics_read_as_a_mapping_in_field_order() -> None:
    metrics = _example()
    names = [f.name for f in dataclasses.fields(EpisodeMetrics)]
    assert list(metrics) == names and len(metrics) == len(names)
    assert metrics["ball_distance_m"] == metrics.ball_distance_m == 1.5
    assert dict(metrics)["fell"] is True and metrics.get("missing") is None
    with pytest.raises(KeyError):
        metrics["missing"]
    assert set(METRIC_KEYS) <= set(names)
    assert json.loads(dumps_json(metrics))["zmp_error_rms_m"] is None  # NaN → null


def test_every_field_is_documented_and_floats_name_their_unit() -> None:
    doc = EpisodeMetrics.__doc__ or ""
    for f in dataclasses.fields(EpisodeMetrics):
        assert f"{f.name}:" in doc, f.name
        if str(f.type) == "float":
            assert f.name.endswith(UNITS), f.name


def test_a_request_turned_many_times_round_is_measured_against_its_wrapped_direction() -> None:
    """3.6e17° is 0° exactly: the same forward kick, and its direction error is the forward kick's (it read 0 before)."""
    from omnikick.kick.planner import KickRequest
    from omnikick.runs.episode import run_kick

    turned = run_kick(KickRequest(3.6e17)).metrics
    ahead = run_kick(KickRequest(0.0)).metrics
    assert turned["ball_distance_m"] == ahead["ball_distance_m"]
    assert turned["direction_error_deg"] == pytest.approx(ahead["direction_error_deg"], abs=1e-9)
    assert float(turned["direction_error_deg"]) < 5.0


def test_peak_ratio_is_pythons_max_of_numpys_max() -> None:
    """The servo-load peak in one pass: ``max(peak, float(np.max(np.abs(v) * inv)))``, a NaN keeping the peak."""
    from omnikick.runs.episode import _peak_ratio

    rng = np.random.default_rng(5)
    inv = 1.0 / rng.uniform(0.5, 2.0, 25)
    for peak in (0.0, 0.3, 10.0):
        v = rng.normal(size=25)
        assert _peak_ratio(v, inv, peak) == max(peak, float(np.max(np.abs(v) * inv)))
    v[3] = np.nan
    assert _peak_ratio(v, inv, 0.3) == 0.3 == max(0.3, float(np.max(np.abs(v) * inv)))
