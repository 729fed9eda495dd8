"""Studies shared by several processes on a real PostgreSQL server (the fixture starts one on 127.0.0.1).

Peers are separate ``python`` processes, each with its own study folder of the same name
(so the same RDB study), evaluating the synthetic ``_quadratic_slow`` objective. Checked:
the study ends with exactly the trials asked, no candidate evaluated twice, no trial left
RUNNING, and a SIGKILLed peer's trials are failed by its heartbeat's silence and run again.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import pytest

from omnikick.optimize.spaces import get_space

optuna = pytest.importorskip("optuna")
pytest.importorskip("psycopg")


def _peer(storage: str, folder: Path, trials: int, workers: int = 2,
          objective: str = "_quadratic_slow") -> subprocess.Popen[bytes]:
    script = textwrap.dedent(f"""
        from pathlib import Path
        from omnikick.optimize.config import StudyConfig
        from omnikick.optimize.study import run_study
        run_study(StudyConfig("run2", {trials}, Path({str(folder)!r}), objective={objective!r},
                              workers={workers}, storage={storage!r}, progress=False, outputs=False))
    """)
    return subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _finish(peer: subprocess.Popen[bytes], timeout_s: float = 180.0) -> None:
    _, err = peer.communicate(timeout=timeout_s)
    assert peer.returncode == 0, err.decode()[-3000:]


def _kill_left(*peers: subprocess.Popen[bytes] | None) -> None:
    """Kill the peers a failed test left running."""
    for proc in peers:
        if proc is not None and proc.poll() is None:
            proc.kill()


def _trials(storage: str, name: str) -> list[optuna.trial.FrozenTrial]:
    return optuna.load_study(study_name=f"omnikick-{name}", storage=storage.replace(
        "postgresql://", "postgresql+psycopg://")).get_trials(deepcopy=False)


def _states(trials: list[optuna.trial.FrozenTrial]) -> Counter[str]:
    return Counter(t.state.name for t in trials)


def _evaluated(trials: list[optuna.trial.FrozenTrial]) -> list[tuple[float, ...]]:
    """The parameter vectors of the COMPLETE trials."""
    return [tuple(sorted(t.params.items())) for t in trials if t.state.name == "COMPLETE"]


def test_the_documented_url_runs_a_study(postgres_url: str, tmp_path: Path) -> None:
    """``--storage postgresql://user@host/db`` as the README writes it, with the postgres extra's driver."""
    from omnikick.optimize.config import StudyConfig
    from omnikick.optimize.study import run_study

    summary = run_study(StudyConfig("run1", 5, tmp_path / "solo", objective="_quadratic", workers=1,
                                    storage=postgres_url, progress=False, outputs=False))
    assert summary["trials_completed"] == 5
    assert _states(_trials(postgres_url, "solo")) == Counter({"COMPLETE": 5})


def test_two_peers_never_exceed_the_count_or_evaluate_twice(postgres_url: str, tmp_path: Path) -> None:
    trials = 16
    peers = [_peer(postgres_url, tmp_path / f"machine{k}" / "shared", trials) for k in (1, 2)]
    for peer in peers:
        _finish(peer)
    study = _trials(postgres_url, "shared")
    states = _states(study)
    assert states["COMPLETE"] == trials and states["RUNNING"] == 0 and states["WAITING"] == 0
    evaluated = _evaluated(study)
    assert len(set(evaluated)) == len(evaluated), "a candidate was evaluated twice"
    assert sum(t.user_attrs.get("role") == "seed" for t in study if t.state.name == "COMPLETE") == 1
    runners = {t.user_attrs.get("runner") for t in study if t.state.name == "COMPLETE"}
    assert len(runners) == 2, "both peers evaluated"


def test_a_killed_peers_trials_are_run_again_by_the_survivor(postgres_url: str, tmp_path: Path) -> None:
    trials = 24
    victim = _peer(postgres_url, tmp_path / "victim" / "killed", trials)
    survivor = None
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # the victim has trials in flight
            time.sleep(0.3)
            try:
                running = [t for t in _trials(postgres_url, "killed") if t.state.name == "RUNNING"]
            except KeyError:  # the study does not exist yet
                continue
            if running and _states(_trials(postgres_url, "killed"))["COMPLETE"] >= 3:
                break
        victim.send_signal(signal.SIGKILL)
        victim.wait(timeout=10)
        left = {t.number for t in _trials(postgres_url, "killed") if t.state.name == "RUNNING"}
        assert left, "the kill left trials in flight"
        survivor = _peer(postgres_url, tmp_path / "survivor" / "killed", trials)
        _finish(survivor)
    finally:
        _kill_left(victim, survivor)
    study = _trials(postgres_url, "killed")
    states = _states(study)
    assert states["COMPLETE"] == trials and states["RUNNING"] == 0
    by_number = {t.number: t for t in study}
    names = set(get_space("run2").names)
    for number in left:  # each trial the kill left was failed and its parameters evaluated by the survivor
        assert by_number[number].state.name == "FAIL"
        params = by_number[number].params
        if set(params) == names:
            assert tuple(sorted(params.items())) in set(_evaluated(study))
        else:  # killed inside ``ask``: some or none of its parameters, never a candidate, not queued again
            assert not any(t.user_attrs.get("requeued_from") == number for t in study)
    evaluated = _evaluated(study)
    assert len(set(evaluated)) == len(evaluated)


def test_a_live_peer_with_long_evaluations_keeps_its_trials(postgres_url: str, tmp_path: Path) -> None:
    """Evaluations longer than the heartbeat's grace: the peers' heartbeats keep each other's trials theirs.

    Without the heartbeat the second peer took the first one's running trials for a dead peer's,
    failed and queued them again, and the first one failed when it told its result.
    """
    from omnikick.optimize.objectives import SYNTHETIC_LONG_S
    from omnikick.optimize.storage import GRACE_S

    assert SYNTHETIC_LONG_S > GRACE_S + 2.0
    trials = 4
    first = _peer(postgres_url, tmp_path / "first" / "long", trials, objective="_quadratic_long")
    second = None
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # the first peer's evaluations have started
            time.sleep(0.3)
            try:
                if sum(t.state.name == "RUNNING" for t in _trials(postgres_url, "long")) >= 2:
                    break
            except KeyError:
                continue
        second = _peer(postgres_url, tmp_path / "second" / "long", trials, objective="_quadratic_long")
        _finish(first, timeout_s=120)
        _finish(second, timeout_s=120)
    finally:
        _kill_left(first, second)
    study = _trials(postgres_url, "long")
    states = _states(study)
    assert states["COMPLETE"] == trials and states["RUNNING"] == 0 and states["WAITING"] == 0
    assert not [t.number for t in study if "lost_runner" in t.user_attrs], "a live peer's trial was taken for lost"
    assert all("discarded" in t.user_attrs for t in study if t.state.name == "FAIL")  # only unevaluated duplicates


@pytest.mark.parametrize(("trials", "reason"), [(8, "duplicate"), (1, "surplus")])
def test_a_claim_discards_a_second_identical_candidate_and_one_beyond_the_count(postgres_url: str, trials: int,
                                                                               reason: str) -> None:
    """The later of two peers' identical candidates is failed unevaluated: a duplicate, or beyond the count.

    Two peers whose samplers stand in the same state ask the same candidate, as seeded CMA-ES peers can.
    """
    from omnikick.optimize.study import _SharedStudy

    storage = optuna.storages.RDBStorage(postgres_url.replace("postgresql://", "postgresql+psycopg://"))
    name = f"claims-{reason}"
    optuna.create_study(study_name=name, storage=storage, direction="maximize")
    peers = [optuna.load_study(study_name=name, storage=storage, sampler=optuna.samplers.RandomSampler(seed=3))
             for _ in range(2)]
    space = {"x": optuna.distributions.FloatDistribution(0.0, 1.0)}
    asked = [peer.ask(space) for peer in peers]
    assert asked[0].params == asked[1].params and asked[0].number < asked[1].number
    claims = []
    for peer, trial, runner in zip(peers, asked, ("A", "B"), strict=True):
        trial.set_user_attr("runner", runner)
        claims.append(_SharedStudy(peer, trials, runner, tuple(space)).claim(trial))
    assert claims == [True, False]
    later = peers[0].get_trials(deepcopy=False)[asked[1].number]
    assert later.state.name == "FAIL" and later.user_attrs["discarded"] == reason


def test_a_trial_nobody_claimed_goes_stale_and_a_live_peers_does_not(postgres_url: str,
                                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """A peer killed inside ``ask`` leaves a RUNNING trial without a runner: failed and queued again after the grace.

    A trial of a peer that stamps itself alive stays RUNNING. (The clock is moved past the grace.)
    """
    from omnikick.optimize import study as study_module
    from omnikick.optimize.storage import GRACE_S

    storage = optuna.storages.RDBStorage(postgres_url.replace("postgresql://", "postgresql+psycopg://"))
    name = "stale-unclaimed"
    study = optuna.create_study(study_name=name, storage=storage, direction="maximize",
                                sampler=optuna.samplers.RandomSampler(seed=5))
    space = {"x": optuna.distributions.FloatDistribution(0.0, 1.0)}
    orphan = study.ask(space)  # its peer died before it set "runner"
    alive = study.ask(space)
    alive.set_user_attr("runner", "B")
    later = time.time() + GRACE_S + 5.0
    study.set_user_attr("alive:B", later)  # peer B stamps itself alive at that time
    monkeypatch.setattr(study_module.time, "time", lambda: later)
    study_module._SharedStudy(study, 8, "A", tuple(space)).fail_stale()  # noqa: SLF001 - the rule under test
    trials = study.get_trials(deepcopy=False)
    assert trials[orphan.number].state.name == "FAIL" and trials[alive.number].state.name == "RUNNING"
    (queued,) = [t for t in trials if t.state.name == "WAITING"]
    assert queued.system_attrs["fixed_params"] == orphan.params and queued.user_attrs["lost_runner"] == "unclaimed"
