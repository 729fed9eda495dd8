"""Running independent jobs (kick episodes) in worker processes, results as they finish.

Worker processes never outlive the process that started them, however it dies (Ctrl-C,
SIGTERM, SIGKILL): a pool worker holds both ends of the pool's task queue and would
otherwise wait for tasks for good. :func:`worker_init` is every pool's initializer.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

R = TypeVar("R")


#: How often a worker checks that its parent is still alive [s].
PARENT_POLL_S = 0.5
_PR_SET_PDEATHSIG = 1  # prctl(2): the signal the kernel sends this process when its parent thread dies


def _watch_parent(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)  # the parent is gone: nobody will read this worker's results


def worker_init(parent: int) -> None:
    """Pool-worker initializer: ignore Ctrl-C (the parent's to handle) and exit when process ``parent`` dies.

    ``parent`` is the pid the pool's creator passes (``initargs=(os.getpid(),)``), so a parent that
    died before this worker got here is noticed too. On Linux the kernel also kills the worker
    at once (``PR_SET_PDEATHSIG``); elsewhere a daemon thread polls every :data:`PARENT_POLL_S`.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            pass  # no prctl: the thread below still does it
    if os.getppid() != parent:
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), name="omnikick-parent-watch", daemon=True).start()


def shut_down(pool: ProcessPoolExecutor) -> None:
    """Let the calls in flight finish (those not started are cancelled); interrupted, end the workers now.

    A second Ctrl-C while the first one's calls finish would otherwise cut the shutdown short: the
    workers would wait for work that never comes and this process, at exit, for them, for good.
    Killed, they take their calls with them; what they had finished is the caller's already.
    """
    try:
        pool.shutdown(wait=True, cancel_futures=True)
    except BaseException:
        for process in list((getattr(pool, "_processes", None) or {}).values()):
            process.kill()
        pool.shutdown(wait=False, cancel_futures=True)
        raise


def map_unordered(fn: Callable[..., R], arguments: Sequence[tuple[Any, ...]], workers: int) -> Iterator[tuple[int, R]]:
    """``(i, fn(*arguments[i]))`` as each finishes, in ``workers`` processes (1: in this process).

    Leaving the iteration (also by Ctrl-C) cancels the calls not yet started.
    """
    if workers <= 1 or len(arguments) <= 1:
        for i, args in enumerate(arguments):
            yield i, fn(*args)
        return
    # spawned, not forked: this process has threads (the pool's own, numba's), and a fork copies
    # their locks in whatever state they are (Python 3.12+ warns of it); a spawned worker is its
    # pool creator's child all the same, as worker_init requires
    pool = ProcessPoolExecutor(max_workers=min(workers, len(arguments)), initializer=worker_init,
                               initargs=(os.getpid(),), mp_context=multiprocessing.get_context("spawn"))
    try:
        futures: dict[Future[R], int] = {pool.submit(fn, *args): i for i, args in enumerate(arguments)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield futures[future], future.result()
    finally:
        shut_down(pool)
