"""Pool workers never outlive the process that started them, however it dies."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

PARENT = """
import sys, time
from omnikick.runs.parallel import map_unordered
for _ in map_unordered(time.sleep, [(60,), (60,)], 2):
    pass
"""


def _children(pid: int) -> list[int]:
    """The pids whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", encoding="ascii") as stat:
                    fields = stat.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry))
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _started_workers(parent: subprocess.Popen[str] | subprocess.Popen[bytes]) -> list[int]:
    """The pool workers of ``parent`` once both have started and are in their job (at most 30 s)."""
    deadline = time.monotonic() + 30
    while len(_children(parent.pid)) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    workers = _children(parent.pid)
    assert len(workers) >= 2, "the pool did not start"
    time.sleep(0.5)  # the workers are in their job now
    return workers


def _assert_gone(workers: list[int]) -> None:
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(w) for w in workers)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_workers_die_with_their_parent(sig: signal.Signals) -> None:
    parent = subprocess.Popen([sys.executable, "-c", PARENT])
    try:
        workers = _started_workers(parent)
        parent.send_signal(sig)
        parent.wait(timeout=10)
        _assert_gone(workers)
    finally:
        if parent.poll() is None:
            parent.kill()


INTERRUPTED_PARENT = """
import signal, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # a background job's children inherit it ignored
from omnikick.runs.parallel import map_unordered
for _ in map_unordered(time.sleep, [(60,), (60,), (60,)], 2):
    pass
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_second_ctrl_c_ends_the_workers_instead_of_waiting_for_them() -> None:
    """The first Ctrl-C waits for the calls in flight; the second ends them: the process exits, no worker stays."""
    parent = subprocess.Popen([sys.executable, "-c", INTERRUPTED_PARENT], stderr=subprocess.PIPE, text=True)
    try:
        workers = _started_workers(parent)  # in their 60 s calls
        parent.send_signal(signal.SIGINT)
        time.sleep(1.0)  # the first: the parent waits for the calls in flight
        assert parent.poll() is None
        parent.send_signal(signal.SIGINT)
        _, stderr = parent.communicate(timeout=15)  # before: it waited for its workers at exit, for good
        assert "KeyboardInterrupt" in stderr
        _assert_gone(workers)
    finally:
        if parent.poll() is None:
            parent.kill()
        for worker in _children(parent.pid):
            os.kill(worker, signal.SIGKILL)
