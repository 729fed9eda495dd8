"""The command line contract (DESIGN §7): JSON keys, exit codes, one-line errors, plots and sweep files."""

from __future__ import annotations

import contextlib
import io
import json
import math
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from omnikick import cli
from omnikick.report import plots
from omnikick.runs import sweep

# DESIGN §5, written out here so that a key dropped anywhere fails this test.
DESIGN_METRICS = (
    "ball_distance_m", "ball_direction_deg", "direction_error_deg", "fell", "zmp_error_max_m",
    "zmp_error_rms_m", "com_error_max_m", "kick_duration_s", "foot_speed_at_contact_mps", "energy_j",
)


def run_cli(argv: Sequence[str]) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``omnikick argv``, run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(list(argv))
    return code, out.getvalue(), err.getvalue()


def strict_json(text: str) -> Any:
    """Parse JSON, failing on the non-standard NaN/Infinity tokens."""
    def reject(token: str) -> None:
        raise AssertionError(f"non-standard JSON token {token}")

    return json.loads(text, parse_constant=reject)


@pytest.fixture(scope="module")
def kick_run(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """One ``kick --direction 0 --json --plot`` run, shared; the figure plot_kick returned is captured."""
    png = tmp_path_factory.mktemp("kick") / "kick.png"
    figures: list[Any] = []
    original = plots.plot_kick

    def capture(*args: Any, **kwargs: Any) -> Any:
        figure = original(*args, **kwargs)
        figures.append(figure)
        return figure

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(plots, "plot_kick", capture)
        code, out, err = run_cli(["kick", "--direction", "0", "--json", "--plot", str(png)])
    yield {"code": code, "out": out, "err": err, "png": png, "figures": figures}


def test_stand_json_reports_standing_robot() -> None:
    code, out, err = run_cli(["stand", "--seconds", "10", "--json"])
    assert code == 0, err
    data = strict_json(out)
    assert data["fell"] is False
    assert data["torso_height_m"] > 0.28
    assert len(data["com_xy_m"]) == 2


def test_kick_json_has_every_design_metric(kick_run: dict[str, Any]) -> None:
    assert kick_run["code"] == 0, kick_run["err"]
    assert kick_run["out"].count("\n") == 1, "--json prints exactly one line, one object"
    data = strict_json(kick_run["out"])
    missing = [key for key in DESIGN_METRICS if key not in data]
    assert not missing
    assert isinstance(data["fell"], bool)
    assert data["ball_distance_m"] >= 0.0
    assert data["direction_deg"] == 0.0
    for key in DESIGN_METRICS:
        assert data[key] is None or isinstance(data[key], bool | int | float), key


def test_json_writes_nan_as_null() -> None:
    text = cli.dumps_json({"a": math.nan, "b": [math.inf, 1.5], "c": True})
    assert strict_json(text) == {"a": None, "b": [None, 1.5], "c": True}


def test_plot_writes_png_with_the_panels_of_fig6_and_the_servo_envelope(kick_run: dict[str, Any]) -> None:
    png: Path = kick_run["png"]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 10_000
    (figure,) = kick_run["figures"]
    titles = [ax.get_title() for ax in figure.axes]
    assert len(figure.axes) == 7, titles
    assert [t[:3] for t in titles] == ["(a)", "(b)", "(c)", "(d)", "(e)", "(f)", "(g)"]
    servos = figure.axes[6]  # the kick leg's servos, normalized by their ratings: inside the envelope
    points = np.vstack([c.get_offsets() for c in servos.collections])
    assert len(points) > 3 * 100 and np.abs(points[:, 1]).max() <= 1.0 + 1e-9 and np.abs(points[:, 0]).max() > 0.3
    assert figure.axes[4].name == "3d"
    ax3 = figure.axes[4]  # equal scaling around the foot's path: each axis spans its data, the box in proportion
    spans = [hi - lo for lo, hi in (ax3.get_xlim(), ax3.get_ylim(), ax3.get_zlim())]
    assert spans[2] < 0.2 and ax3.get_zlim()[0] == 0.0  # the height axis ends near the swing's top, not at 0.3 m
    box = ax3.get_box_aspect()
    assert box[2] / box[0] == pytest.approx(spans[2] / spans[0], rel=1e-6)
    zmp_x = {line.get_label(): line.get_ydata() for line in figure.axes[0].get_lines()}
    assert len(zmp_x["reference"]) > 100  # one sample per control tick of the episode
    for ax in figure.axes[:2]:  # the ball's first touch, at the end of the control period it happened in
        (touch,) = [line.get_xdata()[0] for line in ax.get_lines() if line.get_label() == "ball touch"]
        assert 0.5 < touch < strict_json(kick_run["out"])["kick_duration_s"]


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["kick", "--direction", "0", "--params", "{tmp}/missing.toml"], "not found"),
        (["kick", "--direction", "0", "--params", "{tmp}/unknown_key.toml"], "kick.bogus"),
        (["kick", "--direction", "nan"], "finite"),
        (["kick", "--direction", "inf"], "finite"),
        (["kick", "--direction", "0", "--ball", "3", "0"], "outside"),
        (["kick", "--direction", "0", "--foot", "middle"], "middle"),
        (["kick", "--direction", "0", "--plot", "{tmp}/plot.jpg"], ".png"),
        (["stand", "--seconds", "-1"], "-1"),
        (["sweep", "--step", "0"], "outside [0.1, 360] deg"),
        (["kick", "--direction", "0", "--seed", "-1"], ">= 0"),
        (["stand", "--seconds", "1", "--seed", "-3"], "-3"),
        (["sweep", "--step", "30", "--seed", "-1"], "-1"),
        (["kick", "--direction", "0", "--ball", "1e308", "0"], "outside [-1, 1] m"),
        (["stand", "--seconds", "1e308"], "outside [0, 3600] s"),
        (["stand", "--seconds", "1e9"], "outside [0, 3600] s"),
        (["sweep", "--step", "1e-12"], "outside [0.1, 360] deg"),
        (["kick", "--direction", "0", "--params", "/dev/zero"], "not a regular file"),
        (["push", "--tolerance", "1e-300"], "outside [0.001, 10]"),
        (["push", "--delay", "1e9"], "outside [0, 5] s"),
        (["stress", "--kicks", "10", "--workers", "0"], ">= 1"),
        (["optimize", "--space", "run1", "--trials", "3", "--dask", "127.0.0.1"], "HOST:PORT"),
        (["kick", "--direction", "1e308"], "outside [-360, 360] deg"),
        (["transfer", "--directions", "0", "400"], "outside [-360, 360] deg"),
        (["push", "--kick-direction", "-361"], "outside [-360, 360] deg"),
        (["kick", "--direction", "0", "--plot", "{tmp}/no/such/folder/p.png"], "does not exist"),
        (["kick", "--direction", "0", "--video", "{tmp}/no/such/folder/v.mp4"], "does not exist"),
    ],
    ids=["missing-params", "unknown-key", "nan-direction", "inf-direction", "ball-out-of-reach", "unknown-foot",
         "plot-format", "negative-seconds", "zero-step", "kick-negative-seed", "stand-negative-seed",
         "sweep-negative-seed", "huge-ball", "huge-seconds", "stand-1e9", "tiny-step", "params-dev-zero",
         "tiny-tolerance", "huge-delay", "zero-workers", "dask-without-port", "huge-direction", "transfer-direction",
         "push-direction", "plot-folder", "video-folder"],
)
def test_user_errors_are_one_line_with_exit_code_2(argv: list[str], expected: str, tmp_path: Path) -> None:
    (tmp_path / "unknown_key.toml").write_text("[kick]\nbogus = 1.0\n", encoding="utf-8")
    code, out, err = run_cli([a.replace("{tmp}", str(tmp_path)) for a in argv])
    assert code == 2
    assert out == ""
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("omnikick: error: "), err
    assert expected in err


def test_an_error_quoting_a_multi_line_message_is_one_line() -> None:
    """Messages quote other libraries' texts (Dask's span lines): ``one_line`` makes any of them one line."""
    from omnikick.errors import one_line

    assert one_line(OSError("Client lost the connection.\n  Please check\tit. ")) == \
        "Client lost the connection. Please check it."
    assert one_line("") == ""


def test_missing_matplotlib_gives_the_pip_extra(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setitem(__import__("sys").modules, "matplotlib", None)  # makes `import matplotlib` fail
    code, _, err = run_cli(["kick", "--direction", "0", "--plot", str(tmp_path / "k.png")])
    assert code == 2
    assert "pip install 'omnikick[plot]'" in err
    assert err.count("\n") == 1


def test_help_states_units_and_frame() -> None:
    code, out, _ = run_cli(["kick", "--help"])
    assert code == 0
    text = " ".join(out.split())
    assert "degrees" in text and "metres" in text and "midway between the soles" in text


def test_sweep_directions_cover_the_circle_once() -> None:
    assert sweep.sweep_directions(120) == [-180.0, -60.0, 60.0]
    directions = sweep.sweep_directions(7)
    assert directions[0] == -180.0 and directions[-1] == pytest.approx(177.0) and len(directions) == 52


def test_sweep_writes_every_direction_to_out(tmp_path: Path) -> None:
    out_file = tmp_path / "sweep.json"
    code, out, err = run_cli(["sweep", "--step", "120", "--workers", "2", "--json", "--out", str(out_file)])
    assert code == 0, err
    saved = strict_json(out_file.read_text(encoding="utf-8"))
    assert saved["complete"] is True
    assert [row["direction_deg"] for row in saved["directions"]] == [-180.0, -60.0, 60.0]
    assert all(key in row for row in saved["directions"] for key in DESIGN_METRICS)
    printed = strict_json(out)
    assert printed["directions"] == saved["directions"]
    assert printed["summary"]["kicks"] == 3
    assert printed["summary"]["falls"] == sum(row["fell"] for row in saved["directions"])
    distances = [row["ball_distance_m"] for row in saved["directions"]]
    assert printed["summary"]["min_distance_m"] == pytest.approx(min(distances))
    assert printed["summary"]["mean_distance_m"] == pytest.approx(sum(distances) / 3)


def test_interrupted_sweep_keeps_finished_kicks(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    calls: list[float] = []

    def fake_kick(direction_deg: float, params: Any, seed: int, servo: Any = None) -> dict[str, Any]:
        if calls:
            raise KeyboardInterrupt
        calls.append(direction_deg)
        return {"direction_deg": direction_deg, "ball_distance_m": 1.0, "direction_error_deg": 2.0, "fell": False}

    monkeypatch.setattr(sweep, "kick_one", fake_kick)
    out_file = tmp_path / "partial.json"
    code, out, err = run_cli(["sweep", "--step", "90", "--workers", "1", "--out", str(out_file)])
    assert code == 130
    assert "Traceback" not in err
    saved = strict_json(out_file.read_text(encoding="utf-8"))
    assert saved["complete"] is False
    assert [row["direction_deg"] for row in saved["directions"]] == [-180.0]
    assert list(tmp_path.iterdir()) == [out_file], "no temporary file is left behind"


def test_sweep_resumes_its_out_and_refuses_another_step(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Rerun with the same --out: the finished directions are kept and not kicked again; another --step is refused."""
    kicked: list[float] = []
    budget = [2]  # kicks the fake makes before it plays Ctrl-C

    def fake_kick(direction_deg: float, params: Any, seed: int, servo: Any = None) -> dict[str, Any]:
        if budget[0] == 0:
            raise KeyboardInterrupt
        budget[0] -= 1
        kicked.append(direction_deg)
        return {"direction_deg": direction_deg, "ball_distance_m": 1.0, "direction_error_deg": 2.0, "fell": False}

    monkeypatch.setattr(sweep, "kick_one", fake_kick)
    out_file = tmp_path / "sweep.json"
    assert run_cli(["sweep", "--step", "90", "--workers", "1", "--out", str(out_file)])[0] == 130
    budget[0] = 2
    code, _, err = run_cli(["sweep", "--step", "90", "--workers", "1", "--out", str(out_file)])
    assert code == 0, err
    saved = strict_json(out_file.read_text(encoding="utf-8"))
    assert kicked == [-180.0, -90.0, 0.0, 90.0] and len(saved["directions"]) == 4
    before = out_file.read_bytes()
    code, _, err = run_cli(["sweep", "--step", "45", "--workers", "1", "--out", str(out_file)])
    assert code == 2 and "step_deg 90.0 (now 45.0)" in err and err.count("\n") == 1
    assert out_file.read_bytes() == before


def test_output_piped_into_head_is_quiet() -> None:
    """`omnikick … | head -1`: the closed pipe ends the command without a traceback."""
    import subprocess
    import sys

    script = ("import sys; from omnikick.cli import main; sys.exit(main(['lola', 'serve', '--help']))")
    result = subprocess.run(f"{sys.executable} -c \"{script}\" | head -c 10", shell=True, capture_output=True,
                            text=True, timeout=60)
    assert result.stdout == "usage: omn" and result.stderr == ""


def test_closed_loop_example_runs_and_kicks() -> None:
    """examples/closed_loop.py drives the engine tick by tick: the robot stands and the ball moves."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[3] / "examples" / "closed_loop.py"
    done = subprocess.run([sys.executable, str(script), "--direction", "0"], capture_output=True, text=True,
                          timeout=300, check=False)
    assert done.returncode == 0, done.stderr
    last = done.stdout.strip().splitlines()[-1]
    assert "fell: False" in last
    x = float(last.split("[")[1].split()[0])
    assert x > 0.5  # the ball left its spot (0.21 m) forwards


#: Modules that a help text or an argument error must not import (the engine's compiled kernels, the simulator).
HEAVY = ("mujoco", "numba", "omnikick.kick.engine", "omnikick.sim", "matplotlib", "optuna")


@pytest.mark.parametrize("argv", [["--help"], ["--version"], ["kick", "--help"], ["sweep", "--step", "x"],
                                  ["stress", "--kicks", "0"], ["optimize", "--help"], ["lola", "kick", "--help"],
                                  ["push", "--phase", "nowhere"], ["nonsense"]])
def test_help_and_argument_errors_import_no_engine(argv: list[str]) -> None:
    """``--help`` and a bad argument answer from the parser alone, in a fresh interpreter."""
    import subprocess
    import sys

    code = ("import sys, contextlib, io; from omnikick.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):\n"
            f"    code = main({argv!r})\n"
            f"print(code, [m for m in {HEAVY!r} if m in sys.modules])")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    exit_code, imported = result.stdout.split(" ", 1)
    assert int(exit_code) == (0 if "--help" in argv or "--version" in argv else 2)
    assert imported.strip() == "[]"


def test_push_phases_are_the_single_support_phases() -> None:
    """The ``push --phase`` choices, written out to keep the parser light, are the engine's single-support phases."""
    from omnikick.cli.push import PUSH_PHASES
    from omnikick.kick.phases import Phase

    assert PUSH_PHASES == tuple(p.value for p in Phase if p.single_support)


def test_first_run_compile_notice_is_one_line_once(monkeypatch: pytest.MonkeyPatch,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    from omnikick.cli import options

    monkeypatch.setattr(options, "_noticed", False)
    monkeypatch.setattr(options, "_CACHED_KERNELS_MIN", 10**9)  # as if numba's cache were empty
    options.compile_notice()
    options.compile_notice()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compiling" in err and "40 s" in err
    monkeypatch.setattr(options, "_noticed", False)
    monkeypatch.setattr(options, "_CACHED_KERNELS_MIN", 1)  # this checkout's kernels are cached: silence
    options.compile_notice()
    assert capsys.readouterr().err == ""
