"""Studies on a real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1.

The cluster is started for each test and stopped after it. Checked: a study runs its
evaluations on the cluster and completes; a scheduler that dies mid-study ends the run
with one clear error, its trials in flight queued again (none left RUNNING, none failed
as an evaluation), and the study resumes to the full count.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import pytest

distributed = pytest.importorskip("distributed")
optuna = pytest.importorskip("optuna")

from omnikick.errors import OmnikickError  # noqa: E402
from omnikick.optimize.config import JOURNAL_FILE, StudyConfig  # noqa: E402
from omnikick.optimize.study import run_study  # noqa: E402


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _dask_command() -> list[str]:
    """The ``dask`` command of this environment."""
    return [str(Path(sys.executable).parent / "dask")]


class Cluster:
    def __init__(self) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        dask = _dask_command()
        self.scheduler = subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", str(self.port),
                                           "--no-dashboard"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self.workers = [subprocess.Popen([*dask, "worker", self.address, "--nthreads", "1", "--nworkers", "1",
                                          "--no-dashboard", "--host", "127.0.0.1"],
                                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(2)]
        with distributed.Client(self.address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)

    def stop(self) -> None:
        for proc in (*self.workers, self.scheduler):
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
                proc.wait(timeout=10)


@pytest.fixture
def cluster() -> Iterator[Cluster]:
    c = Cluster()
    try:
        yield c
    finally:
        c.stop()


def _states(study_dir: Path) -> Counter[str]:
    """Trials per state; none while the journal exists but the study is not yet written to it."""
    storage = optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(study_dir / JOURNAL_FILE)))
    try:
        study = optuna.load_study(study_name="omnikick", storage=storage)
    except KeyError:  # the study process has opened the journal but not yet created the study (seen in CI)
        return Counter()
    return Counter(t.state.name for t in study.get_trials())


def test_a_study_runs_on_the_cluster(cluster: Cluster, tmp_path: Path) -> None:
    summary = run_study(StudyConfig("run2", 8, tmp_path / "study", objective="_quadratic_slow",
                                    dask_address=cluster.address, progress=False, outputs=False))
    assert summary["backend"] == "dask" and summary["trials_completed"] == 8
    assert _states(tmp_path / "study") == Counter({"COMPLETE": 8})


def test_a_lost_scheduler_is_one_error_and_its_trials_are_queued_again(cluster: Cluster, tmp_path: Path) -> None:
    study_dir, trials = tmp_path / "study", 40

    def kill_the_scheduler() -> None:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            time.sleep(0.2)
            if (study_dir / JOURNAL_FILE).exists() and _states(study_dir)["COMPLETE"] >= 4:
                break
        cluster.scheduler.send_signal(signal.SIGKILL)

    killer = threading.Thread(target=kill_the_scheduler)
    killer.start()
    with pytest.raises(OmnikickError, match="lost the Dask scheduler") as error:
        run_study(StudyConfig("run2", trials, study_dir, objective="_quadratic_slow", dask_address=cluster.address,
                              progress=False, outputs=False))
    killer.join()
    assert "\n" not in str(error.value)
    states = _states(study_dir)
    assert states["RUNNING"] == 0 and states["WAITING"] >= 1 and 4 <= states["COMPLETE"] < trials
    summary = run_study(StudyConfig("run2", trials, study_dir, objective="_quadratic_slow", workers=1,
                                    progress=False, outputs=False))
    after = _states(study_dir)
    assert summary["trials_completed"] == after["COMPLETE"] == trials and after["RUNNING"] == 0
    assert after["WAITING"] == 0  # the queued trials were the first the resume ran


def test_the_command_says_a_lost_scheduler_in_one_line(cluster: Cluster, tmp_path: Path) -> None:
    """``omnikick optimize --dask``: the scheduler killed mid-study; stderr is the one error line, exit 2.

    (The Dask client's own reconnect attempts logged a 34-line traceback before it.)
    """
    study_dir = tmp_path / "study"
    command = [str(Path(sys.executable).parent / "omnikick"), "optimize", "--space", "run1", "--trials", "300",
               "--dask", cluster.address, "--study", str(study_dir)]
    run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline and run.poll() is None:
            time.sleep(0.3)
            if (study_dir / JOURNAL_FILE).exists() and _states(study_dir)["COMPLETE"] >= 2:
                break
        cluster.scheduler.send_signal(signal.SIGKILL)
        _, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 2, err
    lines = [line for line in err.splitlines() if not line.startswith("omnikick: first run:")]  # a cold cache's notice
    assert len(lines) == 1 and lines[0].startswith("omnikick: error: lost the Dask scheduler"), err[-3000:]
