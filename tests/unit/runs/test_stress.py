"""``omnikick stress``: results file, replay of a kick from its seed, Ctrl-C, atomic writes (issue 5)."""

from __future__ import annotations

import json
import math
import os
import shlex
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

import omnikick
from omnikick.errors import OmnikickError
from omnikick.report.atomic import write_json_atomic, write_text_atomic
from omnikick.runs import records, stress


def strict_load(path: Path) -> Any:
    """Parse strict JSON: the non-standard NaN/Infinity tokens are an error."""
    def reject(token: str) -> None:
        raise ValueError(f"non-standard JSON token {token}")
    return json.loads(path.read_text(encoding="utf-8"), parse_constant=reject)


def replay_arguments(command: str) -> tuple[float, tuple[float, float], int, float]:
    words = shlex.split(command)
    assert words[:2] == ["omnikick", "kick"]
    at = {w: i for i, w in enumerate(words)}
    ball = (float(words[at["--ball"] + 1]), float(words[at["--ball"] + 2]))
    return float(words[at["--direction"] + 1]), ball, int(words[at["--seed"] + 1]), float(words[at["--perturb"] + 1])


def test_tiny_stress_run_writes_its_results_and_the_worst_kick_replays(tmp_path: Path) -> None:
    out = tmp_path / "stress.json"
    result = stress.run_stress(3, seed=2, level=1.0, workers=1, out=out, progress=False)
    saved = strict_load(out)
    assert saved["complete"] is True and saved["kicks_requested"] == 3
    assert [k["index"] for k in saved["kicks"]] == [0, 1, 2]
    summary = saved["summary"]
    assert summary["kicks"] + summary["failed_episodes"] == 3
    assert 0.0 <= summary["fall_rate"] <= 1.0 and 0.0 <= summary["within_10deg_fraction"] <= 1.0
    assert summary["direction_error_p5_deg"] <= summary["direction_error_median_deg"] \
        <= summary["direction_error_p95_deg"] <= summary["direction_error_max_deg"]
    assert summary == json.loads(json.dumps(result["summary"]))
    directions = [k["direction_deg"] for k in saved["kicks"]]
    assert all(-180.0 <= d < 180.0 for d in directions) and len(set(directions)) == 3
    worst = saved["worst"][0]
    stored = next(k for k in saved["kicks"] if k["index"] == worst["index"])
    direction, ball, seed, level = replay_arguments(worst["replay"])
    assert (direction, list(ball), seed, level) == (stored["direction_deg"], stored["request_ball_xy_m"],
                                                     stored["seed"], 1.0)
    replayed = stress.replay_kick(direction, ball, seed, level).metrics
    for key, value in replayed.items():
        expected = stored[key]
        if isinstance(value, float) and math.isnan(value):
            assert expected is None, key
        else:
            assert value == expected, key


def test_a_kick_is_drawn_from_its_own_seed_alone() -> None:
    seeds = [stress.kick_seed(7, i) for i in range(4)]
    assert len(set(seeds)) == 4 and all(0 <= s < 2**31 for s in seeds)
    assert stress.kick_seed(7, 2) == seeds[2]
    first = stress.draw_case(2, seeds[2])
    again = stress.draw_case(9, seeds[2])  # another index, the same seed: the same kick
    assert (first.direction_deg, first.ball_xy_m) == (again.direction_deg, again.ball_xy_m)


def fake_kick(index: int, run_seed: int, level: float, params: object, servo: object = None) -> dict[str, Any]:
    if index == 2:
        raise KeyboardInterrupt
    return {"index": index, "seed": stress.kick_seed(run_seed, index), "direction_deg": 10.0 * index,
            "request_ball_xy_m": [0.2, 0.05], "fell": index == 1, "direction_error_deg": float(index),
            "ball_distance_m": 1.0, "zmp_error_max_m": math.nan}


def test_ctrl_c_keeps_the_finished_kicks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(stress, "_stress_one", fake_kick)
    out = tmp_path / "stress.json"
    with pytest.raises(KeyboardInterrupt):
        stress.run_stress(5, seed=1, workers=1, out=out, progress=False)
    saved = strict_load(out)
    assert saved["complete"] is False
    assert [k["index"] for k in saved["kicks"]] == [0, 1]
    assert saved["summary"]["falls"] == 1 and saved["summary"]["fall_rate"] == 0.5
    assert saved["worst"][0]["index"] == 1  # the fallen kick first
    assert "--seed" in saved["worst"][0]["replay"]
    assert [p.name for p in tmp_path.iterdir()] == ["stress.json"]  # no temporary file left


def test_unwritable_out_fails_before_the_first_kick(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def no_kick(*_: object) -> None:
        raise AssertionError("no kick may run")
    monkeypatch.setattr(stress, "_stress_one", no_kick)
    with pytest.raises(OmnikickError, match="missing"):
        stress.run_stress(2, workers=1, out=tmp_path / "missing" / "stress.json", progress=False)


def test_atomic_write_keeps_the_old_file_when_the_write_fails(tmp_path: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "results.json"
    write_json_atomic(target, {"kicks": [1, 2], "error": math.nan})
    assert strict_load(target) == {"kicks": [1, 2], "error": None}

    def crash(*_: object) -> None:
        raise KeyboardInterrupt
    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(KeyboardInterrupt):
        write_text_atomic(target, "half")
    assert strict_load(target) == {"kicks": [1, 2], "error": None}
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]


def counting_kick(ran: list[int]) -> Callable[..., dict]:
    """A stand-in for one stress kick (seed 1) that appends the kick's index to ``ran``."""
    def kick(index: int, *args: object) -> dict:
        ran.append(index)
        return {"index": index, "seed": stress.kick_seed(1, index), "fell": False, "direction_error_deg": 1.0,
                "ball_distance_m": 2.0}

    return kick


def test_rerun_with_the_same_out_resumes_and_never_wipes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Ctrl-C after 2 kicks, then the same command again: the 2 are kept, only the 3 others run."""
    monkeypatch.setattr(stress, "_stress_one", fake_kick)
    out = tmp_path / "stress.json"
    with pytest.raises(KeyboardInterrupt):
        stress.run_stress(5, seed=1, workers=1, out=out, progress=False)
    ran: list[int] = []
    monkeypatch.setattr(stress, "_stress_one", counting_kick(ran))
    result = stress.run_stress(5, seed=1, workers=1, out=out, progress=False)
    assert ran == [2, 3, 4]
    saved = strict_load(out)
    assert saved["complete"] is True and [k["index"] for k in saved["kicks"]] == [0, 1, 2, 3, 4]
    assert saved["kicks"][1]["fell"] is True  # the first run's kick, kept as it was
    assert result["kicks"] == saved["kicks"]


def test_a_resumed_out_says_so_on_stderr(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Resuming is never silent: one line names the file and how many kicks were kept and are left."""
    monkeypatch.setattr(stress, "_stress_one", fake_kick)
    out = tmp_path / "stress.json"
    with pytest.raises(KeyboardInterrupt):
        stress.run_stress(5, seed=1, workers=1, out=out, progress=True)
    assert "resuming" not in capsys.readouterr().err  # a new file: nothing to say
    monkeypatch.setattr(stress, "_stress_one", counting_kick([]))
    stress.run_stress(5, seed=1, workers=1, out=out, progress=True)
    err = capsys.readouterr().err
    assert f"resuming --out {out}: 2 of 5 kicks already finished there are kept, 3 to run" in err


@pytest.mark.parametrize("key", ["omnikick", "code_digest"])
def test_an_out_made_by_other_code_is_refused_untouched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                        key: str) -> None:
    """A record names the code that kicked (version, digest of the package's files); other code refuses it."""
    monkeypatch.setattr(stress, "_stress_one", fake_kick)
    out = tmp_path / "stress.json"
    with pytest.raises(KeyboardInterrupt):
        stress.run_stress(5, seed=1, workers=1, out=out, progress=False)
    saved = strict_load(out)
    assert saved["options"]["omnikick"] == omnikick.__version__
    assert saved["options"]["code_digest"] == records.code_digest()
    saved["options"][key] = "older"
    out.write_text(json.dumps(saved), encoding="utf-8")
    before = out.read_bytes()
    with pytest.raises(OmnikickError, match=f"made by other omnikick code: {key} 'older'"):
        stress.run_stress(5, seed=1, workers=1, out=out, progress=False)
    assert out.read_bytes() == before


def test_the_code_digest_follows_the_package_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The digest is of the files' names and bytes: a copy of the package gives the same one, an edit another."""
    import shutil

    package = Path(records.__file__).resolve().parents[1]
    copy = tmp_path / "omnikick"
    shutil.copytree(package, copy, ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "stray.nbi").write_bytes(b"not source")  # other files do not count

    def digest_of(root: Path) -> str:
        monkeypatch.setattr(records, "__file__", str(root / "runs" / "records.py"))
        records.code_digest.cache_clear()
        try:
            return records.code_digest()
        finally:
            records.code_digest.cache_clear()

    assert digest_of(copy) == digest_of(package)
    engine = copy / "kick" / "engine.py"
    engine.write_text(engine.read_text(encoding="utf-8") + "\n# an edit\n", encoding="utf-8")
    assert digest_of(copy) != digest_of(package)


@pytest.mark.parametrize(("change", "named"), [({"seed": 2}, "seed"), ({"level": 2.0}, "level")])
def test_an_out_made_with_other_options_is_refused_untouched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                            change: dict, named: str) -> None:
    monkeypatch.setattr(stress, "_stress_one", fake_kick)
    out = tmp_path / "stress.json"
    with pytest.raises(KeyboardInterrupt):
        stress.run_stress(5, seed=1, workers=1, out=out, progress=False)
    before = out.read_bytes()
    options = {"seed": 1, "level": 1.0, **change}
    with pytest.raises(OmnikickError, match=named):
        stress.run_stress(5, workers=1, out=out, progress=False, **options)
    assert out.read_bytes() == before


def test_a_shorter_run_on_a_longer_record_is_refused_untouched(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """12 kicks finished, then --kicks 5 on the same file: refused, the 12 kept; --kicks 12 or more resumes it."""
    ran: list[int] = []
    monkeypatch.setattr(stress, "_stress_one", counting_kick(ran))
    out = tmp_path / "stress.json"
    stress.run_stress(12, seed=1, workers=1, out=out, progress=False)
    before = out.read_bytes()
    with pytest.raises(OmnikickError, match="holds 12 finished kicks, 7 of them beyond --kicks 5"):
        stress.run_stress(5, seed=1, workers=1, out=out, progress=False)
    assert out.read_bytes() == before
    ran.clear()
    more = stress.run_stress(14, seed=1, workers=1, out=out, progress=False)
    assert ran == [12, 13] and [k["index"] for k in more["kicks"]] == list(range(14))


def test_a_file_that_is_not_a_record_is_refused_untouched(tmp_path: Path) -> None:
    out = tmp_path / "notes.json"
    out.write_text("my notes, not a stress record\n", encoding="utf-8")
    with pytest.raises(OmnikickError, match="not a readable stress record"):
        stress.run_stress(2, workers=1, out=out, progress=False)
    assert out.read_text(encoding="utf-8") == "my notes, not a stress record\n"


def test_output_files_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o027)
    try:
        write_json_atomic(tmp_path / "a.json", {"x": 1})
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o640
