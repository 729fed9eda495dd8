"""A study's storage: the folder lock, the journal file or an RDB, and the repair of trials a crash left behind."""

from __future__ import annotations

import fcntl
import json
import os
import socket
from collections.abc import Collection, Iterator
from contextlib import contextmanager
from datetime import datetime, timedelta
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omnikick._optional import require
from omnikick.errors import OmnikickError
from omnikick.optimize.config import CONFIG_KEYS, JOURNAL_FILE, LOCK_FILE, STUDY_NAME, StudyConfig

if TYPE_CHECKING:
    import optuna


#: A peer's heartbeat period on a shared RDB [s], and the silence after which the others take it for dead [s].
HEARTBEAT_S = 2.0
GRACE_S = 10.0
_ORPHAN_AGE = timedelta(minutes=10)  # an RDB trial RUNNING this long without a runner is taken as orphaned


@contextmanager
def folder_lock(study_dir: Path) -> Iterator[None]:
    """Hold ``study_dir/study.lock`` exclusively, or raise :class:`OmnikickError` if another process does."""
    path = study_dir / LOCK_FILE
    try:
        descriptor = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as error:
        raise OmnikickError(f"cannot lock the study folder {study_dir}: {error.strerror or error}: {path}; "
                            "it must be a folder omnikick can write in") from None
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


def rdb_url(url: str) -> str:
    """``url`` with PostgreSQL's driver named: ``postgresql://…`` (or ``postgres://…``) → ``postgresql+psycopg://…``.

    SQLAlchemy 2.0 maps a bare ``postgresql://`` to psycopg2 and 2.1 to psycopg 3; the
    ``postgres`` extra installs psycopg 3, so the driver is named whatever SQLAlchemy is installed.
    """
    for bare in ("postgresql://", "postgres://"):
        if url.startswith(bare):
            return "postgresql+psycopg://" + url[len(bare):]
    return url


def open_storage(config: StudyConfig) -> Any:
    """The study's storage: the folder's journal file, or the RDB of ``config.storage``.

    Peers on an RDB watch each other through heartbeats (:class:`omnikick.optimize.study._SharedStudy`).
    """
    optuna = require("optuna", "optimize", "omnikick optimize")
    if config.storage:
        try:
            return optuna.storages.RDBStorage(rdb_url(config.storage))
        except Exception as error:  # sqlalchemy raises many kinds for a bad URL or an unreachable server
            raise OmnikickError(f"cannot open the study storage {config.storage}: "
                                f"{type(error).__name__}: {error}") from None
    journal = config.study_dir / JOURNAL_FILE
    try:
        repair_journal(journal)
        backend = optuna.storages.journal.JournalFileBackend(str(journal))
        Path(str(journal) + ".lock").unlink(missing_ok=True)  # a writer killed inside append_logs left it
        return optuna.storages.JournalStorage(backend)  # reads the whole journal
    except Exception as error:  # OSError, or Optuna's json / assertion errors for a file not its journal
        if isinstance(error, OSError) and error.strerror:
            reason = f"{error.strerror}: {error.filename}"
        else:
            reason = f"{type(error).__name__}: {error}"
        raise OmnikickError(f"cannot read the study journal {journal} ({reason}): it is damaged or not an "
                            "omnikick study; move it away to start the study afresh, or choose another --study"
                            ) from None


def study_name(config: StudyConfig) -> str:
    """The Optuna study name: ``omnikick`` in the folder's own journal; ``omnikick-<folder name>`` in an RDB.

    Machines that share one study through an RDB use study folders of the same name.
    """
    return STUDY_NAME if config.storage is None else f"{STUDY_NAME}-{config.study_dir.resolve().name}"


def runner_id(study_dir: Path) -> str:
    return f"{socket.gethostname()}:{study_dir.resolve()}"


def queue_again(study: optuna.Study, trial: Any, names: Collection[str], **attrs: Any) -> None:
    """Queue the parameters of the failed ``trial`` again (its seed role kept), if it holds all of ``names``.

    A trial killed inside ``ask`` holds only some of the space's parameters (its storage writes
    them one by one), or none: it was never a candidate, and queued, its first coordinates would
    run with fresh others. Such a trial stays failed, and the sampler proposes anew.
    """
    if not set(names) <= set(trial.params):
        return
    attrs = {"requeued_from": trial.number, **attrs}
    if trial.user_attrs.get("role") == "seed":
        attrs["role"] = "seed"
    study.enqueue_trial(trial.params, user_attrs=attrs, skip_if_exists=False)


def requeue(study: optuna.Study, trial: Any, names: Collection[str]) -> None:
    """Fail the RUNNING ``trial`` and queue its parameters again (:func:`queue_again`), for a later run."""
    from optuna.trial import TrialState

    study.tell(trial.number, state=TrialState.FAIL)
    queue_again(study, trial, names)


def recover_stale_trials(study: optuna.Study, runner: str, local_storage: bool,
                         names: Collection[str]) -> list[int]:
    """Fail the RUNNING trials a dead process left and enqueue their parameters again; returns their numbers.

    With the folder-local journal every RUNNING trial is stale (the caller holds
    the folder lock). With a shared RDB only the trials of ``runner`` are, and
    those older than ``_ORPHAN_AGE`` that no runner claimed. Only a trial holding every
    parameter of the space's ``names`` is queued again (:func:`queue_again`).
    """
    from optuna.trial import TrialState

    stale = []
    now = datetime.now()
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        owner = trial.user_attrs.get("runner")
        orphan = owner is None and trial.datetime_start is not None and now - trial.datetime_start > _ORPHAN_AGE
        if local_storage or owner == runner or orphan:
            requeue(study, trial, names)
            stale.append(trial.number)
    return stale


# -- the study -----------------------------------------------------------------------------------


def check_config(study: optuna.Study, expected: dict[str, Any], study_dir: Path) -> None:
    stored = {key: study.user_attrs[key] for key in CONFIG_KEYS if key in study.user_attrs}
    if not stored:
        for key, value in expected.items():
            study.set_user_attr(key, value)
        return
    for key in sorted(stored.keys() - expected.keys()):  # an option set then and not now (only set when used)
        raise OmnikickError(f"study {study_dir} was started with {key} = {stored[key]!r}; "
                            "resume with the same options or choose another --study")
    for key, value in expected.items():
        if json.dumps(stored.get(key), sort_keys=True) == json.dumps(value, sort_keys=True):
            continue
        if key == "base_params":
            raise OmnikickError(f"study {study_dir} was started from other seed parameters (--params); "
                                "resume with the same ones or choose another --study")
        raise OmnikickError(f"study {study_dir} was started with {key} = {stored.get(key)!r}, not {value!r}; "
                            "resume with the same options or choose another --study")
