"""Kick parameters: packaged defaults, layered TOML files, validation and exact round trips."""

from __future__ import annotations

import tomllib
from dataclasses import fields
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from omnikick.errors import ParameterError
from omnikick.kick.parameters import (
    FIELD_RANGES,
    FIELD_SPECS,
    FORMAT_VERSION,
    KickParameters,
    default_parameters,
    load_parameters,
    parameters_from_dict,
    parameters_to_dict,
    save_parameters,
    with_overrides,
)


def _default_toml() -> dict[str, object]:
    text = resources.files("omnikick").joinpath("kick", "default_params.toml").read_text(encoding="utf-8")
    return tomllib.loads(text)


def test_defaults_load_with_the_values_of_the_packaged_file() -> None:
    p = default_parameters()
    data = _default_toml()  # parsed independently with tomllib
    for section, table in data.items():
        if section == "format_version":
            continue
        for key, value in table.items():  # type: ignore[attr-defined]
            assert getattr(getattr(p, section), key) == value, f"{section}.{key}"
    assert isinstance(p.balance.preview_steps, int)
    np.testing.assert_array_equal(p.via_fractions, [p.kick.via_x, p.kick.via_y, p.kick.via_z])
    assert p.kick.via_time_s == pytest.approx(p.kick.percent * p.kick.duration_s)


def test_the_default_file_sets_every_field_and_nothing_else() -> None:
    data = _default_toml()
    assert data.pop("format_version") == FORMAT_VERSION
    in_file = {f"{section}.{key}" for section, table in data.items() for key in table}  # type: ignore[attr-defined]
    assert in_file == set(FIELD_SPECS)


def test_every_default_lies_inside_its_range() -> None:
    flat = {f"{s}.{k}": v for s, t in parameters_to_dict(default_parameters()).items() if isinstance(t, dict) for k, v in t.items()}
    for name, (low, high) in FIELD_RANGES.items():
        assert low <= flat[name] <= high, name
    assert FIELD_RANGES["kick.percent"] == (0.05, 0.95)
    assert FIELD_RANGES["phases.settle_s"] == (0.0, 5.0)
    assert "balance.com_method" not in FIELD_RANGES


def test_section_attributes_are_the_section_names() -> None:
    assert [f.name for f in fields(KickParameters)] == ["balance", "phases", "foot", "kick", "limits", "recovery"]


def test_save_then_load_round_trip_is_exact(tmp_path: Path) -> None:
    # Floats with no short decimal form must survive bit for bit.
    awkward = with_overrides(
        default_parameters(),
        {"kick.duration_s": 0.1 + 0.2, "kick.percent": 1 / 3, "balance.r": 2.0 ** -27, "foot.retraction_m": np.float64(0.0912345678901234)},
    )
    path = tmp_path / "best.toml"
    save_parameters(awkward, path)
    loaded = load_parameters(path)
    assert loaded == awkward
    assert loaded.kick.percent == 1 / 3
    assert loaded.kick.duration_s == 0.1 + 0.2
    assert [p.name for p in tmp_path.iterdir()] == ["best.toml"]  # no temporary file left behind
    assert type(loaded.foot.retraction_m) is float


def test_save_replaces_an_existing_file(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text("garbage that is not TOML [[[")
    save_parameters(default_parameters(), path)
    assert load_parameters(path) == default_parameters()


def test_layered_override_keeps_the_other_fields(tmp_path: Path) -> None:
    path = tmp_path / "user.toml"
    path.write_text("[kick]\nduration_s = 0.9\n\n[foot]\nlift_height_m = 0.05\n")
    loaded = load_parameters(path)
    defaults = default_parameters()
    assert loaded.kick.duration_s == 0.9
    assert loaded.foot.lift_height_m == 0.05
    assert loaded.kick.percent == defaults.kick.percent
    assert loaded.foot.strike_height_m == defaults.foot.strike_height_m
    assert loaded.balance == defaults.balance and loaded.phases == defaults.phases
    # A second layer over the first: its fields win, the first layer's others stay.
    second = tmp_path / "study.toml"
    second.write_text("[kick]\npercent = 0.3\n")
    layered = load_parameters(second, base=loaded)
    assert (layered.kick.duration_s, layered.kick.percent, layered.foot.lift_height_m) == (0.9, 0.3, 0.05)


def test_unknown_key_error_names_the_key_and_lists_valid_ones(tmp_path: Path) -> None:
    path = tmp_path / "stale.toml"
    path.write_text("[kick]\nvia_scalar = 0.4\n")
    with pytest.raises(ParameterError) as error:
        load_parameters(path)
    message = str(error.value)
    assert "kick.via_scalar" in message and str(path) in message
    assert "duration_s, percent, via_x, via_y, via_z" in message
    assert error.value.field == "kick.via_scalar"


def test_unknown_section_is_an_error() -> None:
    with pytest.raises(ParameterError, match=r"unknown section \[walk\].*balance, phases, foot, kick, limits"):
        parameters_from_dict({"walk": {"step_s": 0.3}})


def test_out_of_range_error_names_field_value_and_range() -> None:
    with pytest.raises(ParameterError) as error:
        parameters_from_dict({"kick": {"percent": 0.99}})
    assert str(error.value) == "kick.percent = 0.99 is out of range [0.05, 0.95]"
    assert error.value.field == "kick.percent"
    with pytest.raises(ParameterError, match=r"phases\.settle_s = -0\.1 is out of range \[0, 5\]"):
        with_overrides(default_parameters(), {"phases.settle_s": -0.1})
    with pytest.raises(ParameterError, match="kick.duration_s = nan"):
        with_overrides(default_parameters(), {"kick.duration_s": float("nan")})


@pytest.mark.parametrize(
    ("section", "key", "value", "expected"),
    [
        ("kick", "duration_s", "0.3", "a number"),
        ("kick", "duration_s", True, "a number"),
        ("balance", "preview_steps", 120.5, "an integer"),
        ("balance", "com_method", 1, "a string"),
    ],
)
def test_wrong_type_error(section: str, key: str, value: object, expected: str) -> None:
    with pytest.raises(ParameterError, match=f"{section}.{key} must be {expected}") as error:
        parameters_from_dict({section: {key: value}})
    assert error.value.field == f"{section}.{key}"


def test_an_integer_is_accepted_for_a_float_field() -> None:
    p = parameters_from_dict({"balance": {"q": 2}})
    assert p.balance.q == 2.0 and type(p.balance.q) is float


def test_invalid_choice_lists_the_options() -> None:
    with pytest.raises(ParameterError, match="balance.com_method = 'approx'.*'exact', 'two-link'"):
        parameters_from_dict({"balance": {"com_method": "approx"}})


def test_section_that_is_not_a_table(tmp_path: Path) -> None:
    path = tmp_path / "flat.toml"
    path.write_text("kick = 0.3\n")
    with pytest.raises(ParameterError, match=r"\[kick\] must be a table"):
        load_parameters(path)


def test_missing_file_error_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "nope.toml"
    with pytest.raises(ParameterError, match="not found") as error:
        load_parameters(path)
    assert str(path) in str(error.value)


def test_unparseable_file_error_names_the_path(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[kick\nduration_s = \n")
    with pytest.raises(ParameterError, match="invalid TOML") as error:
        load_parameters(path)
    assert str(path) in str(error.value)


def test_format_version_is_written_and_checked(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    save_parameters(default_parameters(), path)
    assert tomllib.loads(path.read_text())["format_version"] == FORMAT_VERSION
    path.write_text("format_version = 2\n")
    with pytest.raises(ParameterError, match="format_version = 2"):
        load_parameters(path)


def test_with_overrides_returns_a_new_validated_object() -> None:
    base = default_parameters()
    original = base.kick.duration_s
    changed = with_overrides(base, {"kick.duration_s": 1.18, "kick.via_z": 0.25})
    assert changed.kick.duration_s == 1.18 and changed.kick.via_z == 0.25
    assert base.kick.duration_s == original != 1.18  # the original is untouched
    assert changed.foot == base.foot
    np.testing.assert_array_equal(changed.via_fractions, [base.kick.via_x, base.kick.via_y, 0.25])
    with pytest.raises(ParameterError, match="unknown parameter 'kick.T'") as error:
        with_overrides(base, {"kick.T": 1.0})
    assert error.value.field == "kick.T"


def test_direct_construction_is_validated_too() -> None:
    with pytest.raises(ParameterError, match=r"limits\.margin_m = 0\.5 is out of range \[0, 0\.05\]"):
        type(default_parameters().limits)(margin_m=0.5, reach_margin_m=0.0, envelope_margin=-1.0,
                                          envelope_max_stretch=3.0)


def test_the_recovery_steps_shortest_time_may_not_exceed_its_longest() -> None:
    base = default_parameters()
    with pytest.raises(ParameterError, match=r"recovery\.land_min_s = 0\.5 is above recovery\.land_max_s = 0\.3") as error:
        with_overrides(base, {"recovery.land_min_s": 0.5, "recovery.land_max_s": 0.3})
    assert error.value.field == "recovery.land_min_s"
    equal = with_overrides(base, {"recovery.land_min_s": 0.3, "recovery.land_max_s": 0.3}).recovery
    assert equal.land_min_s == equal.land_max_s == 0.3


def test_the_parameters_load_without_the_engine() -> None:
    """A parameter file is checked before the engine's kernels and SciPy load (a bad file: one line, at once)."""
    import subprocess
    import sys

    code = ("import sys; import omnikick.kick.parameters as p; p.default_parameters(); "
            "print(sorted(m for m in sys.modules if m in ('omnikick.kick.engine', 'scipy', 'numba')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]"


def test_the_kick_package_names_resolve() -> None:
    import omnikick.kick as kick

    assert sorted(kick.__all__) == sorted(kick._HOMES)  # noqa: SLF001 - the table the lazy names come from
    for name in kick.__all__:
        assert getattr(kick, name).__module__.startswith("omnikick.kick."), name
