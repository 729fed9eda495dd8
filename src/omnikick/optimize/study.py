"""A stored, resumable, parallel CMA-ES study over a parameter space (DESIGN §6, paper §6).

The study is Optuna's: :class:`optuna.samplers.CmaEsSampler` (seeded, its mean
starting at the seed parameters) for one objective, NSGA-II for the Pareto
objective. This process is the only one that talks to the storage; it asks the
sampler for candidates and tells it their values (Optuna's ask-and-tell
interface) while the evaluations run elsewhere: inline (``workers=1``), in a
local process pool, or on an existing Dask distributed cluster. The evaluation
is the pure function :func:`omnikick.optimize.objectives.evaluate`.

Storage: by default an Optuna journal file, ``journal.log`` in the study folder
(an append-only log, fsync'ed per record); ``storage="postgresql://…"`` (any RDB
URL) shares a study between machines, under the name ``omnikick-<study folder
name>`` (:func:`study_name`); each machine has its own study folder of that name.

Crash safety. A study folder is held by one process at a time (an exclusive
``flock`` on ``study.lock``, released by the kernel when the process dies). On
start, with the lock held:

* a journal record cut short by a kill (a last line without its newline) is
  dropped, and a journal lock file left by a dead writer is removed;
* every trial this study folder left RUNNING (user attribute ``runner``) is told
  FAIL and its parameters are enqueued again, so the candidate is evaluated
  and no trial stays stuck as running;
* the run continues until the study holds ``trials`` COMPLETE trials in all, so
  a killed and resumed study ends with exactly as many as were asked.

Trial 0 is the seed: the starting parameters exactly as given (user attribute
``role = "seed"``), so ``seed_distance_m`` comes from the study itself.

Outputs in the study folder: ``best_params.toml`` (loadable by ``omnikick kick
--params``), ``summary.json`` and ``convergence.png`` (matplotlib, if installed).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import threading
import time
import warnings
import zlib
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omnikick._optional import require
from omnikick.errors import OmnikickError
from omnikick.kick.parameters import KickParameters, default_parameters, parameters_to_dict
from omnikick.optimize.backends import Timing, make_backend
from omnikick.optimize.config import BEST_PARAMS_FILE, SUMMARY_FILE, StudyConfig
from omnikick.optimize.objectives import (
    DEFAULT_CONTROL_DT_S,
    EvalTask,
    Objective,
    constraint_of,
    get_objective,
)
from omnikick.optimize.spaces import ParameterSpace, get_space
from omnikick.optimize.storage import (
    GRACE_S,
    HEARTBEAT_S,
    check_config,
    folder_lock,
    open_storage,
    queue_again,
    recover_stale_trials,
    requeue,
    runner_id,
    study_name,
)
from omnikick.optimize.summary import plain_metrics, summarize, trial_metrics
from omnikick.robot.servos import servo_profile

if TYPE_CHECKING:
    import optuna


_MAX_CONSECUTIVE_ERRORS = 5  # evaluations that raise unexpectedly in a row before the study gives up


def _sampler(config: StudyConfig, objective: Objective, space: ParameterSpace, base: KickParameters,
             seed: int) -> Any:
    import optuna

    if objective.multi:
        def constraints(trial: optuna.trial.FrozenTrial) -> Sequence[float]:
            return (float(trial_metrics(trial).get("constraint", 1.0)),)

        return optuna.samplers.NSGAIISampler(population_size=config.popsize or 20, seed=seed,
                                             constraints_func=constraints)
    with warnings.catch_warnings():
        # x0 (the seed parameters as the initial mean) is deprecated in Optuna 4.9 and due to go in 6.0;
        # pyproject pins optuna < 6. Without x0 CMA-ES would start in the middle of the bounds.
        warnings.simplefilter("ignore", FutureWarning)
        return optuna.samplers.CmaEsSampler(x0=space.from_parameters(base), seed=seed, popsize=config.popsize,
                                            n_startup_trials=1, warn_independent_sampling=False)


def _progress_bar(config: StudyConfig, initial: int) -> Any:
    from tqdm import tqdm

    return tqdm(total=config.trials, initial=min(initial, config.trials), unit="trial", file=sys.stderr,
                desc=f"optimize {config.space}", disable=None if config.progress else True, dynamic_ncols=True)


def _n_complete(study: optuna.Study) -> int:
    from optuna.trial import TrialState

    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def run_study(config: StudyConfig) -> dict[str, Any]:
    """Run (or resume) the study of ``config`` until it holds ``config.trials`` COMPLETE trials; the summary.

    The summary has the keys of :data:`SUMMARY_KEYS` first; see the module doc for
    the files written. Raises :class:`OmnikickError` for a folder in use, an
    unreadable storage, a study folder started with another configuration, or a
    study whose evaluations keep failing.
    """
    optuna = require("optuna", "optimize", "omnikick optimize")
    from optuna.distributions import FloatDistribution

    space, objective = get_space(config.space), get_objective(config.objective)
    base = config.params or default_parameters()
    try:
        config.study_dir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OmnikickError(f"cannot create the study folder {config.study_dir}: {error}") from None
    for name in (SUMMARY_FILE, BEST_PARAMS_FILE):  # found now, not after the last trial
        result = config.study_dir / name
        if result.exists() and not result.is_file():
            raise OmnikickError(f"{result} is in the way of the study's {name} (it is not a file); "
                                "move it away or choose another --study")
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    started = time.perf_counter()
    try:
        with folder_lock(config.study_dir):
            storage = open_storage(config)
            runner = runner_id(config.study_dir)
            # peers on one RDB seed their samplers apart, or they would propose the same candidates in step
            seed = config.seed if config.storage is None else (config.seed + zlib.crc32(runner.encode())) % 2**32
            study = optuna.create_study(study_name=study_name(config), storage=storage, load_if_exists=True,
                                        sampler=_sampler(config, objective, space, base, seed),
                                        directions=list(objective.directions))
            check_config(study, {"space": space.name, "objective": objective.name, "seed": config.seed,
                                  "robust": config.robust, "direction_deg": float(config.direction_deg),
                                  "base_params": parameters_to_dict(base),
                                  "servos": [dataclasses.asdict(servo_profile(s)) for s in config.servos],
                                  # only when set, so that the folders of studies before it resume
                                  **({"extra_directions_deg": list(config.extra_directions_deg)}
                                     if config.extra_directions_deg else {}),
                                  **({"control_dts_s": list(config.control_dts_s)}
                                     if config.control_dts_s != (DEFAULT_CONTROL_DT_S,) else {})}, config.study_dir)
            requeued = recover_stale_trials(study, runner, local_storage=config.storage is None,
                                            names=space.names)
            if not study.get_trials(deepcopy=False):
                study.enqueue_trial(space.from_parameters(base), user_attrs={"role": "seed"})
            distributions = {d.name: FloatDistribution(d.low, d.high) for d in space.dimensions}
            if not objective.multi:
                require("cmaes", "optimize", "the CMA-ES sampler")  # imported here, not inside the timed loop
            timing = Timing()
            _optimize(config, study, space, objective, base, distributions, runner, timing)
            wall_s = time.perf_counter() - started
            summary = summarize(config, study, space, objective, base, timing, wall_s, requeued)
    finally:
        optuna.logging.set_verbosity(verbosity)
    return summary


def _optimize(config: StudyConfig, study: optuna.Study, space: ParameterSpace, objective: Objective,
              base: KickParameters, distributions: dict[str, Any], runner: str, timing: Timing) -> None:
    """The ask-evaluate-tell loop, ``backend.capacity`` evaluations in flight.

    Results are told in the order the trials were asked (a result that comes early waits for the
    ones before it), one at a time with the next trial asked after each, so the sampler sees the
    same history at every ask whichever worker finishes first. On a
    shared RDB, :class:`_SharedStudy` keeps the peers from exceeding ``config.trials`` or
    evaluating a candidate twice, and fails (and re-queues) the trials of a peer whose heartbeat
    stopped. Interrupted (Ctrl-C, SIGTERM, an error), every trial still in flight is failed and
    its parameters queued again, so the next run evaluates it.
    """
    from optuna.trial import TrialState

    base_dict = parameters_to_dict(base)
    bounds = {d.name: (d.low, d.high) for d in space.dimensions}
    shared = _SharedStudy(study, config.trials, runner, space.names) if config.storage is not None else None
    complete = _n_complete(study)
    if complete >= config.trials and shared is None:
        return
    backend = make_backend(config)
    pending: dict[Any, Any] = {}  # handle -> trial, in the order asked
    results: dict[Any, Any] = {}  # handle -> outcome, for trials that finished before an earlier one
    errors: list[str] = []
    bar = _progress_bar(config, complete)
    best: float | None = None
    heartbeat = shared.beat(pending) if shared is not None else None
    try:
        while True:
            if shared is not None:
                shared.fail_stale()
            complete = _n_complete(study)
            if complete >= config.trials and not pending:
                break
            while len(pending) < backend.capacity:
                if shared is None:
                    if complete + len(pending) >= config.trials:
                        break
                elif not shared.room():
                    break
                with timing.machinery():
                    trial = study.ask(distributions)
                    if shared is not None:  # a shared RDB: mark the trial as this folder's, then check it
                        trial.set_user_attr("runner", runner)
                        if not shared.claim(trial):
                            continue
                values = {name: float(trial.params[name]) for name in space.names}
                is_seed = trial.user_attrs.get("role") == "seed"
                task = EvalTask(objective.name, values, {} if is_seed else space.overrides(values), base_dict,
                                bounds, float(config.direction_deg), config.seed, config.robust,
                                tuple(config.servos), config.extra_directions_deg, config.control_dts_s)
                pending[backend.submit(task)] = trial
            if not pending:  # only a peer's trials are in flight: wait for them (or for their heartbeat to stop)
                time.sleep(_PEER_POLL_S)
                continue
            if next(iter(pending)) not in results:
                for handle, outcome in backend.wait(list(pending)):
                    results[handle] = outcome
            # Tell the oldest trial once it is done, then ask its successor: the k-th ask always comes right
            # after trial k - capacity was told, with no later result told, whichever worker finished first.
            if next(iter(pending)) in results:
                handle = next(iter(pending))
                trial, outcome = pending[handle], results.pop(handle)  # stays pending until it is told
                with timing.machinery():
                    if isinstance(outcome, BaseException):
                        trial.set_user_attr("error", f"{type(outcome).__name__}: {outcome}")
                        study.tell(trial, state=TrialState.FAIL)
                        errors.append(f"{type(outcome).__name__}: {outcome}")
                    else:
                        # one attribute, so one journal record (each is fsync'ed)
                        trial.set_user_attr("metrics", {**plain_metrics(outcome.metrics), "eval_wall_s": outcome.wall_s,
                                                        "constraint": constraint_of(outcome.metrics)})
                        study.tell(trial, list(outcome.values) if objective.multi else outcome.values[0])
                        timing.eval_s.append(outcome.wall_s)
                        timing.told += 1
                        errors.clear()
                        score = outcome.values[0]
                        better = best is None or (score > best if objective.directions[0] == "maximize"
                                                  else score < best)
                        best = score if better else best
                    del pending[handle]
                    complete = _n_complete(study)
                bar.n = min(complete, config.trials)
                if best is not None:
                    bar.set_postfix_str(f"best {objective.value_names[0]}={best:.4g}", refresh=False)
                bar.refresh()
                if len(errors) >= _MAX_CONSECUTIVE_ERRORS:
                    raise OmnikickError(f"{len(errors)} evaluations in a row failed; last: {errors[-1]}")
    finally:
        if heartbeat is not None:
            heartbeat.set()
        bar.close()
        for trial in pending.values():  # interrupted: no trial of this process stays RUNNING or is lost
            try:
                requeue(study, trial, space.names)
            except Exception:  # noqa: BLE001 - best effort while already failing; the next run recovers it
                pass
        backend.close()


#: How often a process whose own evaluations are done looks at its peers' trials again [s].
_PEER_POLL_S = 1.0


class _SharedStudy:
    """The rules of a study shared by several processes on one RDB.

    * **Quota**: a process asks for a trial only while COMPLETE + RUNNING trials (every
      peer's) are fewer than ``trials``, and keeps an asked trial only if fewer than
      ``trials`` COMPLETE or RUNNING trials have a lower number; a surplus trial (two peers
      asked at once) is failed unevaluated. Trial numbers come from the database, so every
      peer agrees on the order.
    * **No candidate twice**: a trial whose parameters equal those of a COMPLETE or RUNNING
      trial with a lower number (two peers got the same queued seed, or their samplers the
      same candidate) is failed unevaluated.
    * **Heartbeat**: each process stamps the study's user attribute ``alive:<runner>`` with
      the time every :data:`~omnikick.optimize.storage.HEARTBEAT_S`, from before its first
      trial. A RUNNING trial of a peer whose stamp is older than
      :data:`~omnikick.optimize.storage.GRACE_S` (the peer was killed), or one that no
      process claimed within that time (killed between asking and claiming it), is failed
      by whichever survivor sees it first (the database's row lock makes that one process)
      and its parameters are queued again, so a survivor evaluates them.
    """

    def __init__(self, study: optuna.Study, trials: int, runner: str, names: Sequence[str]) -> None:
        self.study, self.trials, self.runner, self.names = study, trials, runner, names
        self._checked = 0.0
        self._stamp()

    def _active(self) -> list[Any]:
        from optuna.trial import TrialState

        return self.study.get_trials(deepcopy=False, states=(TrialState.COMPLETE, TrialState.RUNNING))

    def room(self) -> bool:
        """Whether a new trial may be asked now."""
        return len(self._active()) < self.trials

    def claim(self, trial: Any) -> bool:
        """Keep ``trial`` (True) or fail it unevaluated as surplus or duplicate (False)."""
        earlier = [t for t in self._active() if t.number < trial.number]
        reason = None
        if len(earlier) >= self.trials:
            reason = "surplus"
        elif any(t.params == trial.params for t in earlier):
            reason = "duplicate"
        if reason is None:
            return True
        from optuna.trial import TrialState

        trial.set_user_attr("discarded", reason)
        self.study.tell(trial, state=TrialState.FAIL)
        return False

    def _stamp(self) -> None:
        self.study.set_user_attr(f"alive:{self.runner}", time.time())

    def fail_stale(self) -> None:
        """Fail and queue again the RUNNING trials of peers that stopped stamping; at most once a heartbeat."""
        from optuna.trial import TrialState

        now = time.monotonic()
        if now - self._checked < HEARTBEAT_S:
            return
        self._checked = now
        stamps = self.study.user_attrs
        wall = time.time()
        storage: Any = self.study._storage  # noqa: SLF001 - a conditional state change is a storage operation
        for trial in self.study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
            owner = trial.user_attrs.get("runner")
            if owner == self.runner:
                continue
            started = trial.datetime_start.timestamp() if trial.datetime_start is not None else wall
            last = stamps.get(f"alive:{owner}", started) if owner is not None else started
            if wall - float(last) <= GRACE_S:
                continue
            try:  # only the one process whose update finds the trial still RUNNING queues it again
                failed = storage.set_trial_state_values(trial._trial_id, state=TrialState.FAIL)  # noqa: SLF001
            except optuna_update_finished_error():
                failed = False
            if failed:  # (a peer killed inside ``ask`` may leave a trial with some or none of its parameters)
                queue_again(self.study, trial, self.names, lost_runner=owner or "unclaimed")

    def beat(self, pending: dict[Any, Any]) -> threading.Event:
        """Start the thread that stamps this process alive; set the returned event to stop it."""
        stop = threading.Event()

        def run() -> None:
            while not stop.wait(HEARTBEAT_S / 2):
                try:
                    self._stamp()
                except Exception:  # noqa: BLE001 - a lost database shows in the main loop
                    pass

        threading.Thread(target=run, name="omnikick-heartbeat", daemon=True).start()
        return stop


def optuna_update_finished_error() -> type[Exception]:
    """Optuna's error for changing a trial that is no longer RUNNING (another process did it first)."""
    import optuna

    return optuna.exceptions.UpdateFinishedTrialError


# -- summary -------------------------------------------------------------------------------------


def measure_study_overhead(null_trials: int = 40, real_trials: int = 8, workers: int = 2,
                           folder: Path | None = None,
                           on_progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Evaluations per second of a real ``run3`` study and the study machinery's cost per trial.

    * ``study_overhead_s_per_trial``: wall time per trial of the whole study loop
      (CMA-ES ask, tell, user attributes, journal writes with fsync, counting)
      with the trivial ``_null`` objective, evaluated inline.
    * ``study_evals_per_s``: COMPLETE trials per second of a real ``run3`` study
      from the package defaults with ``workers`` processes (pool start-up included).
    * ``eval_wall_s_mean``: mean wall time of one real evaluation in a worker.
    * ``storage_overhead_fraction``: the first over the last (goal: below 0.1).
    """
    import tempfile

    say = on_progress or (lambda _message: None)
    with tempfile.TemporaryDirectory(prefix="omnikick-bench-", dir=folder) as scratch:
        say(f"study machinery: {null_trials} trials with a trivial objective")
        start = time.perf_counter()
        run_study(StudyConfig("run3", null_trials, Path(scratch) / "null", objective="_null", workers=1,
                              progress=False, outputs=False))
        null_s = (time.perf_counter() - start) / null_trials
        say(f"real study: {real_trials} kick episodes on {workers} workers")
        real = run_study(StudyConfig("run3", real_trials, Path(scratch) / "real", workers=workers, progress=False,
                                     outputs=False))
    episode_s = float(real["eval_wall_s_mean"])
    return {
        "study_overhead_s_per_trial": null_s,
        "study_evals_per_s": real["evals_per_s"],
        "study_workers": workers,
        "eval_wall_s_mean": episode_s,
        "storage_overhead_fraction": null_s / episode_s if episode_s > 0 else math.nan,
        "in_study_overhead_fraction": real["storage_overhead_fraction"],
    }
