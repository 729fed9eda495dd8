"""Where a study's evaluations run: inline, in a local process pool, or on a Dask cluster.

Each backend takes :class:`~omnikick.optimize.objectives.EvalTask` s and hands back
their results as they finish; the ask/tell loop of :mod:`omnikick.optimize.study` is
the only caller.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Protocol

from omnikick._optional import require
from omnikick.errors import OmnikickError, one_line
from omnikick.optimize.config import StudyConfig
from omnikick.optimize.objectives import (
    EvalResult,
    EvalTask,
    evaluate,
)
from omnikick.runs.parallel import shut_down, worker_init

_MAX_POOL_RESTARTS = 3  # a worker process that dies breaks the pool; rebuild it at most this often


@dataclass
class Timing:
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


class Backend(Protocol):
    capacity: int
    name: str

    def submit(self, task: EvalTask) -> Any: ...

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, EvalResult | BaseException]]: ...

    def close(self) -> None: ...


class InlineBackend:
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


class PoolBackend:
    """Evaluate in ``workers`` local processes (spawned: no state is shared with this process's threads)."""

    name = "processes"

    def __init__(self, workers: int) -> None:
        self.capacity = workers
        self._restarts = 0
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        return ProcessPoolExecutor(max_workers=self.capacity, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=worker_init,
                                   initargs=(os.getpid(),))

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
        shut_down(self._pool)


#: The loggers of a Dask client process (its connection and reconnection logic).
_DASK_CLIENT_LOGGERS = ("distributed.client", "distributed.comm", "distributed.core", "distributed.batched")


class DaskBackend:
    """Evaluate on an existing Dask distributed cluster (``client.submit`` of the pure evaluation function)."""

    name = "dask"

    def __init__(self, address: str, workers: int | None) -> None:
        distributed = require("distributed", "optimize", "--dask")
        self._distributed, self._address = distributed, address
        try:
            self._client = distributed.Client(address, timeout="20s", set_as_default=False)
        except (OSError, TimeoutError, ValueError) as error:
            raise OmnikickError(f"cannot connect to the Dask scheduler at {address}: {one_line(error)}") from None
        self._finished = distributed.as_completed(loop=self._client.loop)  # each submitted future once done
        threads = sum(self._client.nthreads().values())
        self.capacity = workers or max(threads, 1)
        # a lost scheduler is this backend's one error line (wait); the client's own reconnect attempts
        # would log a traceback of their failure first, so its loggers are quiet until close
        self._log_levels = {name: logging.getLogger(name).level for name in _DASK_CLIENT_LOGGERS}
        for name in _DASK_CLIENT_LOGGERS:
            logging.getLogger(name).setLevel(logging.CRITICAL)

    def submit(self, task: EvalTask) -> Any:
        future = self._client.submit(evaluate, task, pure=False)
        self._finished.add(future)
        return future

    def wait(self, handles: Sequence[Any]) -> list[tuple[Any, EvalResult | BaseException]]:
        """The evaluations that finished; a lost scheduler (or its connection) is one :class:`OmnikickError`.

        An evaluation that raised is a failed trial; a future the cluster cancelled or lost,
        or a broken connection, means the scheduler is gone: the study stops, and its trials
        in flight are queued again for the next run.
        """
        import asyncio
        import concurrent.futures

        comm_closed = self._distributed.comm.CommClosedError
        try:
            done = [next(self._finished)]
            done += self._finished.next_batch(block=False) if not self._finished.is_empty() else []
            out: list[tuple[Any, EvalResult | BaseException]] = []
            for future in done:
                if future.status == "finished":
                    out.append((future, future.result()))
                elif future.status == "error":
                    error = future.exception()
                    out.append((future, error if isinstance(error, BaseException) else OmnikickError(str(error))))
                else:  # "cancelled" or "lost": the scheduler dropped it
                    raise comm_closed(f"the scheduler {future.status} an evaluation")
        except (comm_closed, OSError, TimeoutError, asyncio.CancelledError, concurrent.futures.CancelledError) as error:
            text = one_line(error)  # Dask's cancellation texts span several lines
            detail = f"{type(error).__name__}: {text}" if text else type(error).__name__
            raise OmnikickError(f"lost the Dask scheduler at {self._address} ({detail}); the trials in flight "
                                "are queued again, run the same command to resume") from None
        return out

    def close(self) -> None:
        try:
            self._client.close(timeout=5)
        except Exception:  # noqa: BLE001 - a client of a dead scheduler may fail to close; nothing is lost
            pass
        finally:
            for name, level in self._log_levels.items():
                logging.getLogger(name).setLevel(level)


def make_backend(config: StudyConfig) -> Backend:
    if config.dask_address:
        return DaskBackend(config.dask_address, config.workers)
    workers = config.workers or os.cpu_count() or 1
    return InlineBackend() if workers == 1 else PoolBackend(workers)


# -- storage, lock, recovery ---------------------------------------------------------------------
