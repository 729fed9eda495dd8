"""Parameter optimization (issue 4): spaces, CMA-ES studies, resume after a kill, Dask, CLI round trip.

The studies here are small: the synthetic objectives (no simulation) carry the
machinery tests; one real study of a dozen kick episodes on 2 workers checks
that CMA-ES improves a deliberately poor seed and that its best parameters
replay to the same distance through ``omnikick kick --params``.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from omnikick import cli
from omnikick.cli import optimize as cli_commands
from omnikick.errors import OmnikickError, ParameterError
from omnikick.kick.parameters import default_parameters, with_overrides
from omnikick.optimize.config import JOURNAL_FILE, StudyConfig
from omnikick.optimize.objectives import (
    OBJECTIVES,
    ROBUST_BALL_OFFSET_M,
    SYNTHETIC_OPTIMUM,
    EvalTask,
    episode_control_dt,
    episode_direction,
    get_objective,
    robust_ball_offset,
)
from omnikick.optimize.spaces import SPACES, get_space
from omnikick.optimize.storage import folder_lock, repair_journal
from omnikick.optimize.study import run_study
from omnikick.optimize.summary import evals_to_fraction, pareto_front
from omnikick.optimize.table1 import PAPER_TABLE1, Table1Row, format_table1

optuna = pytest.importorskip("optuna")


def _trial_states(study_dir: Path) -> dict[str, int]:
    """Trials per state; empty while the journal exists but the study is not yet written to it."""
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(study_dir / JOURNAL_FILE)))
    try:
        study = optuna.load_study(study_name="omnikick", storage=storage)
    except KeyError:  # the study process has opened the journal but not yet created the study
        return {}
    counts: dict[str, int] = {}
    for trial in study.get_trials(deepcopy=False):
        counts[trial.state.name] = counts.get(trial.state.name, 0) + 1
    return counts


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (Linux /proc), e.g. a study's pool workers and resource tracker."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _assert_exit(pids: list[int], timeout_s: float) -> None:
    """Wait until every process of ``pids`` has exited (gone or a zombie); kill and fail otherwise."""
    deadline = time.monotonic() + timeout_s
    alive = list(pids)
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [p for p in alive if Path(f"/proc/{p}/stat").exists()
                 and Path(f"/proc/{p}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
    for p in alive:
        os.kill(p, signal.SIGKILL)
    assert not alive, f"processes {alive} outlived their killed parent"


# -- spaces and objectives -----------------------------------------------------------------------
def test_spaces_map_vectors_onto_named_fields() -> None:
    base = default_parameters()
    run2 = get_space("run2")
    params = run2.to_parameters([0.4, 0.3, 0.2], base)
    assert (params.kick.duration_s, params.kick.percent) == (0.4, 0.3)
    assert (params.kick.via_x, params.kick.via_y, params.kick.via_z) == (0.2, 0.2, 0.2)  # one via scalar
    run3 = get_space("run3")
    assert run3.names == ("kick.duration_s", "kick.percent", "kick.via_x", "kick.via_y", "kick.via_z")
    assert run3.to_parameters(run3.vector(params), base) == params  # vector <-> parameters round trip
    full = get_space("full")
    assert {"foot.retraction_m", "foot.follow_through_m", "foot.lift_height_m", "limits.margin_m",
            "balance.zmp_offset_x_m"} <= set(full.names)
    assert get_space("run1").bounds.tolist() == [[0.12, 1.5], [0.1, 0.9]]
    with pytest.raises(ParameterError, match="kick.duration_s = 9.0 is out of range"):
        run3.to_parameters({"kick.duration_s": 9.0, "kick.percent": 0.5, "kick.via_x": 0.5, "kick.via_y": 0.5,
                            "kick.via_z": 0.5}, base)


def test_unknown_space_and_objective_are_errors_listing_the_valid_ones() -> None:
    with pytest.raises(ParameterError, match="valid spaces: run1, run2, run3, full, balance, balance-wide"):
        get_space("run4")
    with pytest.raises(ParameterError, match="valid objectives: distance, accuracy, fast, efficient, balance, steady-balance, pareto"):
        get_objective("longest")
    # the CLI repeats the names so that building its parser stays cheap; they must agree
    assert cli_commands.SPACE_NAMES == tuple(SPACES)
    assert cli_commands.OBJECTIVE_NAMES == tuple(OBJECTIVES)


def test_penalties_and_robust_offsets() -> None:
    clean = {"ball_distance_m": 2.5, "fell": False, "ground_strike": False, "kick_duration_s": 3.0, "energy_j": 60.0,
             "direction_error_deg": 2.0}
    distance = get_objective("distance").score
    assert distance(clean) == (2.5,)
    assert distance({**clean, "fell": True})[0] < 0.0 < distance({**clean, "ball_distance_m": 0.01})[0]
    assert distance({**clean, "fell": True})[0] < distance({**clean, "ground_strike": True})[0]
    # off its direction: 0.1 m per degree beyond 5 deg, nothing within it
    assert distance({**clean, "direction_error_deg": 5.0}) == (2.5,)
    assert distance({**clean, "direction_error_deg": 12.0})[0] == pytest.approx(2.5 - 0.7)
    assert distance({**clean, "direction_error_deg": math.nan}) == (2.5,)  # a ball that did not move: no angle
    fast = get_objective("fast").score
    assert fast({**clean, "ball_distance_m": 0.2})[0] > fast(clean)[0]  # not kicking is not fast
    balance = get_objective("balance").score
    steady = {**clean, "zmp_error_max_m": 0.02}
    assert balance(steady) == (0.02,)
    assert balance({**steady, "cop_error_max_m": 0.03}) == (0.03,)  # the true CoP went further than clipped FSRs show
    assert balance({**steady, "cop_error_max_m": 0.01}) == (0.02,)
    assert balance({**steady, "ball_distance_m": 1.5})[0] == pytest.approx(0.02 + 0.05 * 0.5)  # short of 2 m
    assert balance({**steady, "fell": True})[0] > balance({**steady, "zmp_error_max_m": 0.2})[0]
    offsets = np.array([robust_ball_offset(7, k) for k in range(1, 200)])
    assert np.all(np.linalg.norm(offsets, axis=1) <= ROBUST_BALL_OFFSET_M + 1e-12)
    assert np.linalg.norm(offsets, axis=1).max() > 0.8 * ROBUST_BALL_OFFSET_M
    assert np.array_equal(robust_ball_offset(7, 3), robust_ball_offset(7, 3))
    assert not robust_ball_offset(0, 0).any()


def test_robust_episodes_move_the_simulated_ball_not_the_plan() -> None:
    from omnikick.optimize.objectives import _offset_ball_simulation

    seen = {}

    def factory(robot: object, **kwargs: object) -> str:
        seen.update(kwargs, robot=robot)
        return "sim"

    assert _offset_ball_simulation((0.004, -0.003), factory, "nao", control_dt_s=0.01, ball_xy=(0.21, 0.045),
                                   seed=3) == "sim"
    assert seen["ball_xy"] == pytest.approx((0.214, 0.042)) and seen["seed"] == 3 and seen["robot"] == "nao"


def test_robust_episodes_meet_every_servo_in_every_direction_once(monkeypatch: pytest.MonkeyPatch) -> None:
    import omnikick.runs.episode as episode
    from omnikick.optimize import objectives

    servos = ("datasheet", "soft", "stiff", "webots", "simrobot", "hulks")
    task = EvalTask("distance", {}, {}, bounds={}, direction_deg=0.0, seed=3, robust=24, servos=servos,
                    extra_directions=(-45.0, 90.0, 135.0))
    assert episode_direction(task, 0) == 0.0 and episode_direction(task, 5) == 0.0 and episode_direction(task, 6) == -45.0
    assert episode_direction(task, 24) == 0.0  # cycling
    run: list[tuple[float, str, int]] = []

    class Result:
        metrics = {"ball_distance_m": 1.0, "fell": False, "ground_strike": False}

    def fake_run_kick(request: object, params: object, seed: int = 0, servo: object = None, **_: object) -> Result:
        run.append((request.direction_deg, str(servo), seed))  # type: ignore[attr-defined]
        return Result()

    monkeypatch.setattr(episode, "run_kick", fake_run_kick)
    assert len(objectives._episodes(task)) == 24
    assert run[0] == (0.0, "datasheet", 3)  # the nominal episode
    assert sorted((d, s) for d, s, _ in run) == sorted((d, s) for d in (0.0, -45.0, 90.0, 135.0) for s in servos)
    assert [seed for _, _, seed in run] == list(range(3, 27))
    single = EvalTask("distance", {}, {}, bounds={}, direction_deg=30.0, robust=4, servos=servos)
    assert {episode_direction(single, k) for k in range(8)} == {30.0}  # one direction: every episode
    assert {episode_control_dt(single, k) for k in range(8)} == {0.01}  # one period: every episode


def test_robust_episodes_meet_every_period_on_every_servo_and_in_every_direction(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import omnikick.runs.episode as episode
    from omnikick.optimize import objectives

    servos = ("datasheet", "soft", "stiff")
    task = EvalTask("distance", {}, {}, bounds={}, direction_deg=0.0, seed=1, robust=6, servos=servos,
                    extra_directions=(90.0,), control_dts_s=(0.01, 0.012))
    run: list[tuple[float, str, float]] = []

    class Result:
        metrics = {"ball_distance_m": 1.0, "fell": False, "ground_strike": False}

    def fake_run_kick(request: object, params: object, seed: int = 0, servo: object = None,
                      control_dt_s: float = 0.01, **_: object) -> Result:
        run.append((request.direction_deg, str(servo), control_dt_s))  # type: ignore[attr-defined]
        return Result()

    monkeypatch.setattr(episode, "run_kick", fake_run_kick)
    objectives._episodes(task)
    assert run[0] == (0.0, "datasheet", 0.01)  # the nominal episode runs the first period
    assert sorted((d, s) for d, s, _ in run) == sorted((d, s) for d in (0.0, 90.0) for s in servos)
    for servo in servos:
        assert {dt for _, s, dt in run if s == servo} == {0.01, 0.012}
    for direction in (0.0, 90.0):
        assert {dt for d, _, dt in run if d == direction} == {0.01, 0.012}


def test_more_directions_without_the_episodes_to_run_them_are_refused(tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ParameterError, match="needs --robust K above the 2 servo profile"):
        StudyConfig("run1", 3, tmp_path, robust=2, servos=("datasheet", "hulks"), extra_directions_deg=(45.0,))
    with pytest.raises(ParameterError, match="direction must be finite"):
        StudyConfig("run1", 3, tmp_path, robust=4, servos=("datasheet", "hulks"), extra_directions_deg=(math.nan,))
    with pytest.raises(ParameterError, match="2 control periods need --robust K of at least 2"):
        StudyConfig("run1", 3, tmp_path, control_dts_s=(0.01, 0.012))
    with pytest.raises(ParameterError, match="multiple of 0.002 s"):
        StudyConfig("run1", 3, tmp_path, robust=2, control_dts_s=(0.01, 0.011))
    assert cli.main(["optimize", "--space", "run3", "--trials", "3", "--control-dt", "0.013",
                     "--study", str(tmp_path / "cli")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("omnikick: error:") and "0.013" in err
    config = StudyConfig("run1", 3, tmp_path, robust=3, servos=("datasheet", "hulks"), direction_deg=10.0,
                         extra_directions_deg=(45,))
    assert config.directions_deg == (10.0, 45.0)
    assert cli.main(["optimize", "--space", "run3", "--trials", "3", "--direction", "0", "45",
                     "--study", str(tmp_path / "cli")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("omnikick: error:") and "--robust" in err
    assert not (tmp_path / "cli").exists()  # nothing ran


def test_a_study_of_several_directions_resumes_only_with_them(tmp_path: Path) -> None:
    study_dir = tmp_path / "dirs"

    def config(*extra: float) -> StudyConfig:
        return StudyConfig("run1", 3, study_dir, objective="_quadratic", workers=1, progress=False, robust=4,
                           servos=("datasheet", "hulks"), extra_directions_deg=extra)

    summary = run_study(config(45.0))
    assert summary["directions_deg"] == [0.0, 45.0] and summary["trials_completed"] == 3
    with pytest.raises(OmnikickError, match="started with extra_directions_deg"):
        run_study(config())
    with pytest.raises(OmnikickError, match="started with extra_directions_deg"):
        run_study(config(-45.0))
    assert run_study(config(45.0))["trials_completed"] == 3  # the same options: it resumes


def test_a_study_of_several_control_periods_resumes_only_with_them(tmp_path: Path) -> None:
    study_dir = tmp_path / "periods"

    def config(*periods: float) -> StudyConfig:
        return StudyConfig("run1", 3, study_dir, objective="_quadratic", workers=1, progress=False, robust=2,
                           control_dts_s=periods)

    summary = run_study(config(0.01, 0.012))
    assert summary["control_dts_s"] == [0.01, 0.012] and summary["trials_completed"] == 3
    assert summary["replay"].endswith("--control-dt 0.01")
    with pytest.raises(OmnikickError, match="started with control_dts_s"):
        run_study(config(0.01))
    assert run_study(config(0.01, 0.012))["trials_completed"] == 3  # the same options: it resumes


def test_summary_helpers() -> None:
    assert evals_to_fraction([0.1, 0.5, 0.96, 0.9, 1.0], maximize=True) == 3
    assert evals_to_fraction([5.0, 3.0, 2.05, 2.0], maximize=False) == 3
    points = [(2.0, 3.0, 60.0), (2.5, 3.5, 70.0), (1.0, 4.0, 80.0), (2.5, 3.0, 60.0)]
    assert pareto_front(points, ("maximize", "minimize", "minimize")) == [3]
    ours = [Table1Row("Seed", 0, 0.1, 0, 1180, 0.5, 0.5, 0.5, 0.5), Table1Row("1", 2, 0.3, 20, 800, 0.6, 0.5, 0.5, 0.5, 7)]
    text = format_table1(ours, trials=20)
    assert "| Run | Dimensions | Distance (m) | Num. Eval. | Evals to 95 % | Time (ms) | Percent |" in text
    assert "| 1 | 2 | 2.124 | 6516 |" in text and "+200 %" in text and "+6 %" in text
    assert PAPER_TABLE1[3].distance_m == 2.696 and PAPER_TABLE1[3].evaluations == 320


# -- studies on synthetic objectives -------------------------------------------------------------
def test_cmaes_improves_a_synthetic_quadratic(tmp_path: Path) -> None:
    summary = run_study(StudyConfig("run3", 40, tmp_path / "study", objective="_quadratic", workers=1,
                                    progress=False))
    seed, best = summary["seed_distance_m"], summary["best_distance_m"]
    assert summary["trials_completed"] == 40
    assert best - seed > 0.5 * (1.0 - seed)  # closes more than half of the gap to the optimum (1.0)
    found = summary["best_params"]
    assert abs(found["kick.via_x"] - SYNTHETIC_OPTIMUM["kick.via_x"]) < abs(0.5 - SYNTHETIC_OPTIMUM["kick.via_x"])
    assert summary["evals_to_95pct"] is not None and 1 <= summary["evals_to_95pct"] <= 40
    assert (tmp_path / "study" / "summary.json").exists()


def _study_in_flight(folder: Path, complete: int) -> tuple[Path, int, subprocess.Popen[bytes]]:
    """A study process (folder, trials, process) caught with ``complete`` trials done and more to go.

    On a loaded machine a short study may finish before the poll sees it at ``complete`` (reading the
    journal takes a while there): it is then started again in a new folder with four times the trials.
    """
    for trials in (30, 120, 480):
        study_dir = folder / f"{trials}-trials"
        process = _study_process(study_dir, trials, complete)
        if process.poll() is None and _trial_states(study_dir).get("COMPLETE", 0) < trials - 2:
            return study_dir, trials, process
        process.kill()
        process.wait()
    pytest.fail("the study always finished before it could be stopped")


def _study_process(study_dir: Path, trials: int, complete: int) -> subprocess.Popen[bytes]:
    """A ``_quadratic_slow`` study on 2 workers in its own process, returned once it holds ``complete`` trials."""
    # Python leaves SIGINT ignored in a process that inherits it ignored (as every child of a background job
    # in a non-interactive shell does, e.g. a CI run started with `&`): the study must get its KeyboardInterrupt
    script = textwrap.dedent(f"""
        import signal
        signal.signal(signal.SIGINT, signal.default_int_handler)
        from pathlib import Path
        from omnikick.optimize.config import StudyConfig
        from omnikick.optimize.study import run_study
        run_study(StudyConfig("run2", {trials}, Path({str(study_dir)!r}), objective="_quadratic_slow",
                              workers=2, progress=False))
    """)
    process = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        time.sleep(0.2)
        if (study_dir / JOURNAL_FILE).exists() and _trial_states(study_dir).get("COMPLETE", 0) >= complete:
            break
    return process


def test_resume_after_kill(tmp_path: Path) -> None:
    study_dir, trials, process = _study_in_flight(tmp_path / "killed", complete=8)
    try:
        assert process.poll() is None, process.stderr.read().decode() if process.stderr else ""
        workers = _children(process.pid)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
        _assert_exit(workers, timeout_s=10.0)  # the pool's worker processes do not outlive the study
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    before = _trial_states(study_dir)
    assert 8 <= before.get("COMPLETE", 0) < trials
    assert before.get("RUNNING", 0) >= 1  # the kill left trials in flight
    with open(study_dir / JOURNAL_FILE, "ab") as journal:  # and, say, a record cut short
        journal.write(b'{"op_code": 5, "worker_id": "x", "trial_')
    summary = run_study(StudyConfig("run2", trials, study_dir, objective="_quadratic_slow", workers=1,
                                    progress=False))
    after = _trial_states(study_dir)
    assert summary["trials_completed"] == after["COMPLETE"] == trials
    assert after.get("RUNNING", 0) == 0 and after.get("WAITING", 0) == 0
    assert len(summary["trials_requeued_on_resume"]) == before["RUNNING"]
    assert after.get("FAIL", 0) == before.get("FAIL", 0) + before["RUNNING"]
    assert repair_journal(study_dir / JOURNAL_FILE) == 0


def test_study_folder_is_locked_and_config_checked(tmp_path: Path) -> None:
    study_dir = tmp_path / "s"
    study_dir.mkdir()
    with folder_lock(study_dir), pytest.raises(OmnikickError, match="in use"):
        run_study(StudyConfig("run1", 3, study_dir, objective="_quadratic", workers=1, progress=False))
    run_study(StudyConfig("run1", 3, study_dir, objective="_quadratic", workers=1, progress=False))
    with pytest.raises(OmnikickError, match="started with space = 'run1'"):
        run_study(StudyConfig("run2", 3, study_dir, objective="_quadratic", workers=1, progress=False))


def test_dask_path_runs_trials_on_a_local_cluster(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, processes=False, threads_per_worker=2, dashboard_address=None,
                                  host="127.0.0.1", protocol="tcp", scheduler_port=0) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")  # a real address on loopback
        summary = run_study(StudyConfig("run3", 10, tmp_path / "dask", objective="_quadratic",
                                        dask_address=cluster.scheduler_address, progress=False))
        ran = cluster.scheduler.task_prefixes["evaluate"].state_counts["memory"]
    assert summary["trials_completed"] == 10 and summary["backend"] == "dask"
    assert ran == 10  # every evaluation went through the cluster
    assert summary["best_distance_m"] >= summary["seed_distance_m"]


# -- the real kick -------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real_study(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """run1 from a slow kick (T = 0.65 s, 0.24 m), 12 trials on 2 workers.

    Not from the paper's T = 1.18 s: with this ball it sits on a local bump (0.31 m; 0.09 m at
    1.05 s, 0.24 m at 1.3 s), from which 12 trials escaped in some runs and not in others.
    """
    study_dir = tmp_path_factory.mktemp("real") / "run1"
    seed = with_overrides(default_parameters(), {"kick.duration_s": 0.65})
    return run_study(StudyConfig("run1", 12, study_dir, workers=2, params=seed, progress=False))


def test_study_on_the_real_kick_improves_on_a_poor_seed(real_study: dict) -> None:
    assert real_study["trials_completed"] == 12 and real_study["trials_running"] == 0
    assert real_study["best_distance_m"] > real_study["seed_distance_m"] + 0.05
    assert not real_study["best_metrics"]["fell"] and not real_study["best_metrics"]["ground_strike"]


def test_best_parameters_replay_through_omnikick_kick(real_study: dict, capsys: pytest.CaptureFixture[str]) -> None:
    capsys.readouterr()
    code = cli.main(["kick", "--direction", "0", "--params", real_study["best_params_file"], "--seed", "0", "--json"])
    assert code == 0
    metrics = json.loads(capsys.readouterr().out)
    assert metrics["ball_distance_m"] == real_study["best_distance_m"]  # deterministic: bit for bit


# -- command line --------------------------------------------------------------------------------
def test_cli_unknown_space_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["optimize", "--space", "run9", "--trials", "3"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "valid spaces: run1, run2, run3, full" in err and "run9" in err


def test_cli_optimize_json_keys(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli_commands, "OBJECTIVE_NAMES", (*cli_commands.OBJECTIVE_NAMES, "_quadratic"))
    code = cli.main(["optimize", "--space", "run1", "--trials", "5", "--workers", "1", "--objective", "_quadratic",
                     "--study", str(tmp_path / "cli"), "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert list(summary)[:4] == ["seed_distance_m", "best_distance_m", "trials_completed", "best_params_file"]
    assert summary["trials_completed"] == 5 and Path(summary["best_params_file"]).exists()
    assert math.isfinite(summary["best_distance_m"])


def test_cli_optimize_text_shows_the_score_of_a_study_that_is_not_on_distance(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli_commands, "OBJECTIVE_NAMES", (*cli_commands.OBJECTIVE_NAMES, "_quadratic"))
    args = ["optimize", "--space", "run1", "--trials", "4", "--workers", "1", "--objective", "_quadratic",
            "--study", str(tmp_path / "text")]
    assert cli.main(args) == 0
    lines = capsys.readouterr().out.splitlines()
    assert cli.main([*args, "--json"]) == 0  # the finished study again: its summary as JSON
    best = json.loads(capsys.readouterr().out)["best_value"]
    shown = [line for line in lines if line.startswith("best score (_quadratic)")]
    assert len(shown) == 1 and float(shown[0].split()[-1]) == pytest.approx(best, rel=1e-3)


def test_interrupt_queues_the_trials_in_flight_again(tmp_path: Path) -> None:
    """Ctrl-C (SIGINT) mid-study: the trials in flight are failed and queued again; the resume runs them first."""
    study_dir, trials, process = _study_in_flight(tmp_path / "interrupted", complete=4)
    try:
        process.send_signal(signal.SIGINT)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    before = _trial_states(study_dir)
    # the trials in flight were failed and queued again; one caught inside Optuna's own ask or tell may
    # still read RUNNING, which the resume queues again (as after a kill)
    assert before.get("FAIL", 0) + before.get("RUNNING", 0) >= 1
    assert before.get("WAITING", 0) == before.get("FAIL", 0) and before.get("RUNNING", 0) <= 1
    summary = run_study(StudyConfig("run2", trials, study_dir, objective="_quadratic_slow", workers=1,
                                    progress=False))
    after = _trial_states(study_dir)
    assert summary["trials_completed"] == after["COMPLETE"] == trials
    assert after.get("WAITING", 0) == 0 and after.get("RUNNING", 0) == 0
    assert len(summary["trials_requeued_on_resume"]) == before.get("RUNNING", 0)
    assert summary["seed_distance_m"] is not None


def test_local_workers_give_the_same_study_whichever_finishes_first(tmp_path: Path) -> None:
    """Two runs on 2 local workers propose the same candidates: results are told in the order asked."""
    import optuna

    def proposals(folder: Path) -> list[dict[str, float]]:
        run_study(StudyConfig("run3", 24, folder, objective="_quadratic_slow", workers=2, progress=False,
                              outputs=False))
        storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(folder / JOURNAL_FILE)))
        trials = optuna.load_study(study_name="omnikick", storage=storage).get_trials()
        return [t.params for t in sorted(trials, key=lambda t: t.number)]

    assert proposals(tmp_path / "a") == proposals(tmp_path / "b")


def _in_the_way(folder: Path, name: str) -> None:
    (folder / name).mkdir(parents=True)


#: Damaged or blocked study folders: how each is made, and what the one error line must name.
BROKEN_FOLDERS = {
    "the folder is a file": (lambda d: d.write_text("x"), "cannot create the study folder"),
    "the folder is under a file": (lambda d: (d.parent / "file").write_text("x"), "cannot create the study folder"),
    "journal of random bytes": (lambda d: (d.mkdir(), (d / JOURNAL_FILE).write_bytes(bytes(range(256)) * 8)),
                                "cannot read the study journal"),
    "journal of text lines": (lambda d: (d.mkdir(), (d / JOURNAL_FILE).write_text("hello\nworld\n")),
                              "cannot read the study journal"),
    "journal of unknown records": (lambda d: (d.mkdir(), (d / JOURNAL_FILE).write_text('{"op_code": 99}\n')),
                                   "cannot read the study journal"),
    "journal is a folder": (lambda d: _in_the_way(d, JOURNAL_FILE), "cannot read the study journal"),
    "journal lock is a folder": (lambda d: _in_the_way(d, JOURNAL_FILE + ".lock"), "journal.log.lock"),
    "folder lock is a folder": (lambda d: _in_the_way(d, "study.lock"), "cannot lock the study folder"),
    "summary is a folder": (lambda d: _in_the_way(d, "summary.json"), "in the way"),
    "best parameters are a folder": (lambda d: _in_the_way(d, "best_params.toml"), "in the way"),
}


@pytest.mark.parametrize("case", sorted(BROKEN_FOLDERS))
def test_a_broken_study_folder_is_one_error_line_and_nothing_runs(case: str, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    make, words = BROKEN_FOLDERS[case]
    study = tmp_path / "study"
    make(study)
    if case == "the folder is under a file":
        study = tmp_path / "file" / "study"
    before = sorted(p.name for p in tmp_path.rglob("*"))
    code = cli.main(["optimize", "--space", "run3", "--trials", "1", "--study", str(study)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("omnikick: error: ") and err.count("\n") == 1 and words in err, err
    assert "Traceback" not in err
    # nothing evaluated: no journal record, summary or parameters written
    new = [p for p in tmp_path.rglob("*") if p.name not in before]
    assert all(p.name == "study.lock" or (p.name == JOURNAL_FILE and p.stat().st_size == 0) for p in new), new


def test_a_trial_killed_inside_ask_is_not_queued_again() -> None:
    from optuna.trial import TrialState

    from omnikick.optimize.storage import requeue

    study = optuna.create_study(direction="maximize")
    names = ("kick.duration_s", "kick.percent")
    half = study.ask()  # as if killed after its first parameter was written
    half.suggest_float("kick.duration_s", 0.1, 1.0)
    whole = study.ask()
    whole.set_user_attr("role", "seed")
    for name in names:
        whole.suggest_float(name, 0.1, 1.0)
    requeue(study, half, names)
    requeue(study, whole, names)
    trials = study.get_trials(deepcopy=False)
    assert [t.state for t in trials[:2]] == [TrialState.FAIL, TrialState.FAIL]
    queued = [t for t in trials if t.state == TrialState.WAITING]
    assert len(queued) == 1 and queued[0].user_attrs == {"requeued_from": whole.number, "role": "seed"}
    assert queued[0].system_attrs["fixed_params"] == whole.params
