"""Running independent jobs (kick episodes) in worker processes, results as they finish."""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any, TypeVar

R = TypeVar("R")


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is the parent's to handle."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def map_unordered(fn: Callable[..., R], arguments: Sequence[tuple[Any, ...]], workers: int) -> Iterator[tuple[int, R]]:
    """``(i, fn(*arguments[i]))`` as each finishes, in ``workers`` processes (1: in this process).

    Leaving the iteration (also by Ctrl-C) cancels the calls not yet started.
    """
    if workers <= 1 or len(arguments) <= 1:
        for i, args in enumerate(arguments):
            yield i, fn(*args)
        return
    pool = ProcessPoolExecutor(max_workers=min(workers, len(arguments)), initializer=_ignore_sigint)
    try:
        futures: dict[Future[R], int] = {pool.submit(fn, *args): i for i, args in enumerate(arguments)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield futures[future], future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
