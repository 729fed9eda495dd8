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

import fcntl
import json
import math
import multiprocessing
import os
import socket
import sys
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

from omnikick._optional import require
from omnikick.errors import OmnikickError, ParameterError
from omnikick.kick.parameters import KickParameters, default_parameters, parameters_to_dict, save_parameters
from omnikick.optimize.objectives import (
    EvalResult,
    EvalTask,
    Objective,
    constraint_of,
    evaluate,
    get_objective,
    perturbations_available,
)
from omnikick.optimize.spaces import ParameterSpace, get_space

if TYPE_CHECKING:
    import optuna

JOURNAL_FILE = "journal.log"
LOCK_FILE = "study.lock"
BEST_PARAMS_FILE = "best_params.toml"
SUMMARY_FILE = "summary.json"
CONVERGENCE_PLOT = "convergence.png"
STUDY_NAME = "omnikick"
#: The keys DESIGN §7 fixes for ``omnikick optimize --json``, printed first.
SUMMARY_KEYS: tuple[str, ...] = ("seed_distance_m", "best_distance_m", "trials_completed", "best_params_file")
_MAX_CONSECUTIVE_ERRORS = 5  # evaluations that raise unexpectedly in a row before the study gives up
_MAX_POOL_RESTARTS = 3  # a worker process that dies breaks the pool; rebuild it at most this often
_ORPHAN_AGE = timedelta(minutes=10)  # an RDB trial RUNNING this long without a runner is taken as orphaned
_CONVERGED_FRACTION = 0.95  # "evaluations to reach 95 % of the final best"
_CONFIG_KEYS = ("space", "objective", "seed", "robust", "direction_deg", "base_params")


@dataclass
class StudyConfig:
    """What to optimize and how; the defaults are the command line's.

    Attributes:
        space: Parameter space name (:data:`~omnikick.optimize.spaces.SPACES`).
        trials: Total COMPLETE trials the study must hold at the end (the seed trial included).
        study_dir: The study folder (storage, lock, outputs); created if missing.
        objective: Objective name (:data:`~omnikick.optimize.objectives.OBJECTIVES`).
        seed: Seed of the sampler and of the simulator.
        robust: Episodes per candidate (K of ``--robust``), >= 1.
        workers: Evaluations in flight: local processes (default: all cores), or
            Dask tasks (default: the cluster's threads).
        storage: An RDB URL; None for the journal file in ``study_dir``.
        dask_address: Address of an existing Dask scheduler, or None for local evaluation.
        params: The seed (starting) parameters; package defaults if None.
        direction_deg: Kick direction [deg]; the ball is where the planner puts it.
        popsize: CMA-ES population (NSGA-II: generation size); the sampler's default if None.
        progress: Show a tqdm progress bar on stderr (when stderr is a terminal).
        outputs: Write best parameters, summary and plot into ``study_dir``.

    """

    space: str
    trials: int
    study_dir: Path
    objective: str = "distance"
    seed: int = 0
    robust: int = 1
    workers: int | None = None
    storage: str | None = None
    dask_address: str | None = None
    params: KickParameters | None = None
    direction_deg: float = 0.0
    popsize: int | None = None
    progress: bool = True
    outputs: bool = True

    def __post_init__(self) -> None:
        self.study_dir = Path(self.study_dir)
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise ParameterError(f"trials must be an integer >= 1, got {self.trials!r}", field="trials")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}", field="seed")
        if self.robust < 1:
            raise ParameterError(f"robust episodes must be >= 1, got {self.robust}", field="robust")
        if self.workers is not None and self.workers < 1:
            raise ParameterError(f"workers must be >= 1, got {self.workers}", field="workers")
        if self.popsize is not None and self.popsize < 2:
            raise ParameterError(f"population size must be >= 2, got {self.popsize}", field="popsize")
        if not math.isfinite(self.direction_deg):
            raise ParameterError(f"direction must be finite, got {self.direction_deg}", field="direction_deg")
        get_space(self.space)
        get_objective(self.objective)


@dataclass
class _Timing:
    """Wall time spent in the study machinery (ask, tell, attributes, counting) and in evaluations [s]."""

    machinery_s: float = 0.0
    eval_s: list[float] = field(default_factory=list)
    told: int = 0

    @contextmanager
    def machinery(self) -> Iterator[None]:
        start = time.perf_counter()
        try:
            yield
        finally:
            self.machinery_s += time.perf_counter() - start


# -- evaluation backends -------------------------------------------------------------------------
class _Backend(Protocol):
    capacity: int
    name: str

    def submit(self, task: EvalTask) -> Any: ...

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, EvalResult | BaseException]]: ...

    def close(self) -> None: ...


class _Inline:
    """Evaluate in this process, one at a time."""

    name = "inline"

    def __init__(self) -> None:
        self.capacity = 1
        self._tasks: dict[int, EvalTask] = {}
        self._next = 0

    def submit(self, task: EvalTask) -> int:
        self._next += 1
        self._tasks[self._next] = task
        return self._next

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, EvalResult | BaseException]]:
        handle = handles[0]
        task = self._tasks.pop(handle)
        try:
            return [(handle, evaluate(task))]
        except (KeyboardInterrupt, SystemExit):
            raise
        except Exception as error:  # reported as a failed trial, like a worker's exception
            return [(handle, error)]

    def close(self) -> None:
        self._tasks.clear()


_PARENT_POLL_S = 0.5  # how often a worker process checks that the study process is still alive [s]


def _exit_with_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(_PARENT_POLL_S)
    os._exit(1)  # the study process died (e.g. SIGKILL): its evaluations are of no use to anyone


def _init_worker() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle, and the worker exits when its parent dies.

    A pool worker holds both ends of the pool's task queue, so it would wait for
    tasks forever after a killed parent; a daemon thread watches the parent instead.
    """
    import signal
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), name="omnikick-parent-watch",
                     daemon=True).start()


class _Pool:
    """Evaluate in ``workers`` local processes (spawned: no state is shared with this process's threads)."""

    name = "processes"

    def __init__(self, workers: int) -> None:
        self.capacity = workers
        self._restarts = 0
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.capacity, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_worker)

    def submit(self, task: EvalTask) -> Future[EvalResult]:
        return self._pool.submit(evaluate, task)

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, EvalResult | BaseException]]:
        done, _ = wait_futures(handles, return_when=FIRST_COMPLETED)
        out: list[tuple[Any, EvalResult | BaseException]] = []
        broken = False
        for future in done:
            error = future.exception()
            out.append((future, error if error is not None else future.result()))
            broken = broken or isinstance(error, BrokenProcessPool)
        if broken:  # a worker died (e.g. killed): every pending evaluation is lost with the pool
            self._restarts += 1
            if self._restarts > _MAX_POOL_RESTARTS:
                raise OmnikickError(f"the evaluation worker processes died {self._restarts} times; giving up")
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new_pool()
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


class _Dask:
    """Evaluate on an existing Dask distributed cluster (``client.submit`` of the pure evaluation function)."""

    name = "dask"

    def __init__(self, address: str, workers: int | None) -> None:
        distributed = require("distributed", "optimize", "--dask")
        try:
            self._client = distributed.Client(address, timeout="20s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as error:
            raise OmnikickError(f"cannot connect to the Dask scheduler at {address}: {error}") from None
        self._finished = distributed.as_completed(loop=self._client.loop)  # each submitted future once done
        threads = sum(self._client.nthreads().values())
        self.capacity = workers or max(threads, 1)

    def submit(self, task: EvalTask) -> Any:
        future = self._client.submit(evaluate, task, pure=False)
        self._finished.add(future)
        return future

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, EvalResult | BaseException]]:
        done = [next(self._finished)]
        done += self._finished.next_batch(block=False) if not self._finished.is_empty() else []
        out: list[tuple[Any, EvalResult | BaseException]] = []
        for future in done:
            if future.status == "finished":
                out.append((future, future.result()))
            else:
                error = future.exception()
                out.append((future, error if isinstance(error, BaseException) else OmnikickError(str(error))))
        return out

    def close(self) -> None:
        self._client.close()


def _backend(config: StudyConfig) -> _Backend:
    if config.dask_address:
        return _Dask(config.dask_address, config.workers)
    workers = config.workers or os.cpu_count() or 1
    return _Inline() if workers == 1 else _Pool(workers)


# -- storage, lock, recovery ---------------------------------------------------------------------
@contextmanager
def _folder_lock(study_dir: Path) -> Iterator[None]:
    """Hold ``study_dir/study.lock`` exclusively, or raise :class:`OmnikickError` if another process does."""
    path = study_dir / LOCK_FILE
    descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(descriptor, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(descriptor, 64, 0).decode(errors="replace").strip() or "unknown"
            raise OmnikickError(f"study folder {study_dir} is in use by another omnikick process (pid {holder}); "
                                "wait for it or choose another --study") from None
        os.ftruncate(descriptor, 0)
        os.pwrite(descriptor, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(descriptor)  # releases the lock


def repair_journal(path: Path) -> int:
    """Drop a last journal record cut short by a kill (no final newline); returns the bytes removed.

    Optuna's journal reader skips such a line while it is last, but a record
    appended after it would be glued onto it and make the whole file unreadable.
    Only call this while holding the study folder's lock.
    """
    if not path.exists():
        return 0
    with open(path, "rb+") as stream:
        size = stream.seek(0, os.SEEK_END)
        if size == 0:
            return 0
        stream.seek(size - 1)
        if stream.read(1) == b"\n":
            return 0
        block = min(size, 1 << 20)
        while True:
            stream.seek(size - block)
            cut = stream.read(block).rfind(b"\n")
            if cut >= 0 or block == size:
                break
            block = min(size, block * 2)
        keep = size - block + cut + 1 if cut >= 0 else 0
        stream.truncate(keep)
        stream.flush()
        os.fsync(stream.fileno())
    return size - keep


def _storage(config: StudyConfig) -> Any:
    optuna = require("optuna", "optimize", "omnikick optimize")
    if config.storage:
        try:
            return optuna.storages.RDBStorage(config.storage)
        except Exception as error:  # sqlalchemy raises many kinds for a bad URL or an unreachable server
            raise OmnikickError(f"cannot open the study storage {config.storage}: "
                                f"{type(error).__name__}: {error}") from None
    journal = config.study_dir / JOURNAL_FILE
    repair_journal(journal)
    backend = optuna.storages.journal.JournalFileBackend(str(journal))
    Path(str(journal) + ".lock").unlink(missing_ok=True)  # a writer killed inside append_logs left it
    return optuna.storages.JournalStorage(backend)


def study_name(config: StudyConfig) -> str:
    """The Optuna study name: ``omnikick`` in the folder's own journal; ``omnikick-<folder name>`` in an RDB.

    Machines that share one study through an RDB use study folders of the same name.
    """
    return STUDY_NAME if config.storage is None else f"{STUDY_NAME}-{config.study_dir.resolve().name}"


def _runner_id(study_dir: Path) -> str:
    return f"{socket.gethostname()}:{study_dir.resolve()}"


def recover_stale_trials(study: optuna.Study, runner: str, local_storage: bool) -> list[int]:
    """Fail the RUNNING trials a dead process left and enqueue their parameters again; returns their numbers.

    With the folder-local journal every RUNNING trial is stale (the caller holds
    the folder lock). With a shared RDB only the trials of ``runner`` are, and
    those older than ``_ORPHAN_AGE`` that no runner claimed.
    """
    from optuna.trial import TrialState

    stale = []
    now = datetime.now()
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        owner = trial.user_attrs.get("runner")
        orphan = owner is None and trial.datetime_start is not None and now - trial.datetime_start > _ORPHAN_AGE
        if local_storage or owner == runner or orphan:
            study.tell(trial.number, state=TrialState.FAIL)
            attrs: dict[str, Any] = {"requeued_from": trial.number}
            if trial.user_attrs.get("role") == "seed":
                attrs["role"] = "seed"
            study.enqueue_trial(trial.params, user_attrs=attrs, skip_if_exists=False)
            stale.append(trial.number)
    return stale


# -- the study -----------------------------------------------------------------------------------
def _sampler(config: StudyConfig, objective: Objective, space: ParameterSpace, base: KickParameters) -> Any:
    import optuna

    if objective.multi:
        def constraints(trial: optuna.trial.FrozenTrial) -> Sequence[float]:
            return (float(_metrics(trial).get("constraint", 1.0)),)

        return optuna.samplers.NSGAIISampler(population_size=config.popsize or 20, seed=config.seed,
                                             constraints_func=constraints)
    with warnings.catch_warnings():
        # x0 (the seed parameters as the initial mean) is deprecated in Optuna 4.9 and due to go in 6.0;
        # pyproject pins optuna < 6. Without x0 CMA-ES would start in the middle of the bounds.
        warnings.simplefilter("ignore", FutureWarning)
        return optuna.samplers.CmaEsSampler(x0=space.from_parameters(base), seed=config.seed, popsize=config.popsize,
                                            n_startup_trials=1, warn_independent_sampling=False)


def _check_config(study: optuna.Study, expected: dict[str, Any], study_dir: Path) -> None:
    stored = {key: study.user_attrs[key] for key in _CONFIG_KEYS if key in study.user_attrs}
    if not stored:
        for key, value in expected.items():
            study.set_user_attr(key, value)
        return
    for key, value in expected.items():
        if json.dumps(stored.get(key), sort_keys=True) == json.dumps(value, sort_keys=True):
            continue
        if key == "base_params":
            raise OmnikickError(f"study {study_dir} was started from other seed parameters (--params); "
                                "resume with the same ones or choose another --study")
        raise OmnikickError(f"study {study_dir} was started with {key} = {stored.get(key)!r}, not {value!r}; "
                            "resume with the same options or choose another --study")


def _plain(metrics: dict[str, Any]) -> dict[str, Any]:
    """Metrics as JSON-safe user attributes: non-finite floats become None."""
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        if isinstance(value, float) and not math.isfinite(value):
            out[key] = None
        elif isinstance(value, bool | int | float | str) or value is None:
            out[key] = value
    return out


def _metrics(trial: Any) -> dict[str, Any]:
    """The metrics a trial's evaluation stored (empty for a trial not evaluated)."""
    value = trial.user_attrs.get("metrics")
    return value if isinstance(value, dict) else {}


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
    verbosity = optuna.logging.get_verbosity()
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    started = time.perf_counter()
    try:
        with _folder_lock(config.study_dir):
            storage = _storage(config)
            study = optuna.create_study(study_name=study_name(config), storage=storage, load_if_exists=True,
                                        sampler=_sampler(config, objective, space, base),
                                        directions=list(objective.directions))
            _check_config(study, {"space": space.name, "objective": objective.name, "seed": config.seed,
                                  "robust": config.robust, "direction_deg": float(config.direction_deg),
                                  "base_params": parameters_to_dict(base)}, config.study_dir)
            runner = _runner_id(config.study_dir)
            requeued = recover_stale_trials(study, runner, local_storage=config.storage is None)
            if not study.get_trials(deepcopy=False):
                study.enqueue_trial(space.from_parameters(base), user_attrs={"role": "seed"})
            distributions = {d.name: FloatDistribution(d.low, d.high) for d in space.dimensions}
            if not objective.multi:
                require("cmaes", "optimize", "the CMA-ES sampler")  # imported here, not inside the timed loop
            timing = _Timing()
            _optimize(config, study, space, objective, base, distributions, runner, timing)
            wall_s = time.perf_counter() - started
            summary = _summarize(config, study, space, objective, base, timing, wall_s, requeued)
    finally:
        optuna.logging.set_verbosity(verbosity)
    return summary


def _optimize(config: StudyConfig, study: optuna.Study, space: ParameterSpace, objective: Objective,
              base: KickParameters, distributions: dict[str, Any], runner: str, timing: _Timing) -> None:
    """The ask-evaluate-tell loop, ``backend.capacity`` evaluations in flight."""
    from optuna.trial import TrialState

    base_dict = parameters_to_dict(base)
    bounds = {d.name: (d.low, d.high) for d in space.dimensions}
    complete = _n_complete(study)
    if complete >= config.trials:
        return
    backend = _backend(config)
    pending: dict[Any, Any] = {}
    errors: list[str] = []
    bar = _progress_bar(config, complete)
    best: float | None = None
    try:
        while True:
            while len(pending) < backend.capacity and complete + len(pending) < config.trials:
                with timing.machinery():
                    trial = study.ask(distributions)
                    if config.storage is not None:  # a shared RDB: mark the trial as this folder's
                        trial.set_user_attr("runner", runner)
                values = {name: float(trial.params[name]) for name in space.names}
                is_seed = trial.user_attrs.get("role") == "seed"
                task = EvalTask(objective.name, values, {} if is_seed else space.overrides(values), base_dict,
                                bounds, float(config.direction_deg), config.seed, config.robust)
                pending[backend.submit(task)] = trial
            if not pending:
                break
            for handle, outcome in backend.wait(list(pending)):
                trial = pending.pop(handle)
                with timing.machinery():
                    if isinstance(outcome, BaseException):
                        trial.set_user_attr("error", f"{type(outcome).__name__}: {outcome}")
                        study.tell(trial, state=TrialState.FAIL)
                        errors.append(f"{type(outcome).__name__}: {outcome}")
                    else:
                        # one attribute, so one journal record (each is fsync'ed)
                        trial.set_user_attr("metrics", {**_plain(outcome.metrics), "eval_wall_s": outcome.wall_s,
                                                        "constraint": constraint_of(outcome.metrics)})
                        study.tell(trial, list(outcome.values) if objective.multi else outcome.values[0])
                        timing.eval_s.append(outcome.wall_s)
                        timing.told += 1
                        errors.clear()
                        score = outcome.values[0]
                        better = best is None or (score > best if objective.directions[0] == "maximize"
                                                  else score < best)
                        best = score if better else best
                    complete = _n_complete(study)
                bar.n = min(complete, config.trials)
                if best is not None:
                    bar.set_postfix_str(f"best {objective.value_names[0]}={best:.4g}", refresh=False)
                bar.refresh()
                if len(errors) >= _MAX_CONSECUTIVE_ERRORS:
                    raise OmnikickError(f"{len(errors)} evaluations in a row failed; last: {errors[-1]}")
    finally:
        bar.close()
        for trial in pending.values():  # interrupted: no trial of this process stays RUNNING
            try:
                study.tell(trial, state=TrialState.FAIL)
            except Exception:  # noqa: BLE001 - best effort while already failing; the next run recovers it
                pass
        backend.close()


# -- summary -------------------------------------------------------------------------------------
def evals_to_fraction(scores: Sequence[float], maximize: bool, fraction: float = _CONVERGED_FRACTION) -> int | None:
    """Evaluations (1-based) until the best-so-far first comes within ``1 - fraction`` of the final best.

    Maximizing, the threshold is ``best - (1 - fraction)·|best|`` (``0.95·best``
    for a positive best); minimizing, ``best + (1 - fraction)·|best|``. None if
    ``scores`` is empty.
    """
    if not scores:
        return None
    final = max(scores) if maximize else min(scores)
    margin = (1.0 - fraction) * abs(final)
    for index, score in enumerate(scores, start=1):
        if (score >= final - margin) if maximize else (score <= final + margin):
            return index
    return len(scores)


def pareto_front(points: Sequence[Sequence[float]], directions: Sequence[str]) -> list[int]:
    """Indices of the non-dominated ``points`` (each (m,)) for the given "maximize"/"minimize" directions."""
    signs = [-1.0 if d == "maximize" else 1.0 for d in directions]
    costs = [[s * v for s, v in zip(signs, p, strict=True)] for p in points]
    front = []
    for i, a in enumerate(costs):
        dominated = any(all(b_k <= a_k for a_k, b_k in zip(a, b, strict=True)) and b != a
                        for j, b in enumerate(costs) if j != i)
        if not dominated:
            front.append(i)
    return front


def _params_of(trial: Any, space: ParameterSpace, base: KickParameters) -> KickParameters:
    """The parameters a trial evaluated: the seed trial's are the seed parameters exactly."""
    if trial.user_attrs.get("role") == "seed":
        return base
    return space.to_parameters({name: trial.params[name] for name in space.names}, base)


def _summarize(config: StudyConfig, study: optuna.Study, space: ParameterSpace, objective: Objective,
               base: KickParameters, timing: _Timing, wall_s: float, requeued: list[int]) -> dict[str, Any]:
    from optuna.trial import TrialState

    trials = sorted(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)), key=lambda t: t.number)
    failed = len(study.get_trials(deepcopy=False, states=(TrialState.FAIL,)))
    running = len(study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)))
    maximize = objective.directions[0] == "maximize"
    seed_trials = [t for t in trials if t.user_attrs.get("role") == "seed"]
    seed_distance = _metrics(seed_trials[0]).get("ball_distance_m") if seed_trials else None
    front: list[dict[str, Any]] = []
    if objective.multi:
        feasible = [t for t in trials if float(_metrics(t).get("constraint", 1.0)) <= 0.0]
        indices = pareto_front([t.values for t in feasible], objective.directions)
        members = sorted((feasible[i] for i in indices), key=lambda t: -float(t.values[0]))
        front = [{"trial": t.number, **dict(zip(objective.value_names, t.values, strict=True)),
                  "params": {name: t.params[name] for name in space.names}} for t in members]
        best = members[0] if members else None
    else:
        best = study.best_trial if trials else None
    scores = [float(t.values[0]) for t in trials]
    evals95 = evals_to_fraction(scores, maximize)
    best_file = config.study_dir / BEST_PARAMS_FILE
    mean_eval = sum(timing.eval_s) / len(timing.eval_s) if timing.eval_s else math.nan
    overhead = timing.machinery_s / timing.told if timing.told else math.nan
    summary: dict[str, Any] = {
        "seed_distance_m": seed_distance,
        "best_distance_m": _metrics(best).get("ball_distance_m") if best is not None else None,
        "trials_completed": len(trials),
        "best_params_file": str(best_file) if best is not None and config.outputs else None,
        "space": space.name,
        "dimensions": space.size,
        "objective": objective.name,
        "robust_episodes": config.robust,
        "perturbations": perturbations_available() if config.robust > 1 else False,
        "best_trial": best.number if best is not None else None,
        "best_value": list(best.values) if best is not None and objective.multi else
        (best.values[0] if best is not None else None),
        "best_params": {name: best.params[name] for name in space.names} if best is not None else None,
        "best_is_seed": bool(best is not None and best.user_attrs.get("role") == "seed"),
        "best_metrics": _metrics(best) if best is not None else None,
        "evals_to_95pct": evals95,
        "episodes_to_95pct": evals95 * config.robust if evals95 is not None else None,
        "trials_failed": failed,
        "trials_running": running,
        "trials_requeued_on_resume": requeued,
        "wall_time_s": wall_s,
        "evals_this_run": timing.told,
        "evals_per_s": timing.told / wall_s if wall_s > 0 and timing.told else 0.0,
        "eval_wall_s_mean": mean_eval,
        "storage_overhead_s_per_trial": overhead,
        "storage_overhead_fraction": overhead / mean_eval if timing.told and mean_eval > 0 else math.nan,
        "storage": config.storage or str(config.study_dir / JOURNAL_FILE),
        "backend": "dask" if config.dask_address else ("inline" if (config.workers or os.cpu_count() or 1) == 1
                                                       else "processes"),
        "study_dir": str(config.study_dir),
        "direction_deg": float(config.direction_deg),
        "seed": config.seed,
        "replay": f"omnikick kick --direction {config.direction_deg:g} --params {best_file} --seed {config.seed}",
    }
    if objective.multi:
        summary["pareto_front"] = front
    if config.outputs:
        if best is not None:
            try:
                save_parameters(_params_of(best, space, base), best_file)
            except OSError as error:
                raise OmnikickError(f"cannot write {best_file}: {error}") from None
        summary["convergence_plot"] = _plot_convergence(config.study_dir / CONVERGENCE_PLOT, scores, maximize,
                                                        objective, seed_distance, evals95)
        from omnikick.sweep import write_json_atomic

        try:
            write_json_atomic(config.study_dir / SUMMARY_FILE, summary)
        except OSError as error:
            raise OmnikickError(f"cannot write {config.study_dir / SUMMARY_FILE}: {error}") from None
    return summary


def _plot_convergence(path: Path, scores: Sequence[float], maximize: bool, objective: Objective,
                      seed_value: float | None, evals95: int | None) -> str | None:
    """Each trial's score and the best so far against evaluations; None if matplotlib is missing."""
    try:
        matplotlib = require("matplotlib", "plot", "the convergence plot")
    except OmnikickError:
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    running: list[float] = []
    for score in scores:
        running.append(score if not running else (max if maximize else min)(running[-1], score))
    figure, axes = plt.subplots(figsize=(7, 4))
    evals = range(1, len(scores) + 1)
    axes.scatter(evals, scores, s=10, alpha=0.5, label="trial")
    axes.plot(evals, running, color="C3", label="best so far")
    if seed_value is not None and objective.name in ("distance", "pareto", "_quadratic"):
        axes.axhline(seed_value, color="grey", linestyle=":", label="seed")
    if evals95 is not None:
        axes.axvline(evals95, color="C2", linestyle="--", label=f"95 % of best ({evals95} evals)")
    unit = {"ball_distance_m": "ball distance [m]", "direction_error_deg": "direction error [deg]",
            "kick_duration_s": "kick duration [s]", "energy_j": "energy [J]"}
    axes.set_xlabel("evaluations")
    axes.set_ylabel(f"score: {unit.get(objective.value_names[0], objective.value_names[0])}")
    axes.set_title(f"{objective.name}: convergence (penalized trials below 0)" if objective.name == "distance"
                   else f"{objective.name}: convergence")
    axes.legend(loc="best", fontsize="small")
    axes.grid(alpha=0.3)
    figure.tight_layout()
    try:
        figure.savefig(path, dpi=110)
    except OSError as error:
        raise OmnikickError(f"cannot write {path}: {error}") from None
    finally:
        plt.close(figure)
    return str(path)


# -- benchmark -----------------------------------------------------------------------------------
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
