"""Fixtures shared by the LoLA tests."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator

import pytest


@pytest.fixture
def socket_path() -> Iterator[str]:
    """A Unix socket path in a fresh folder under /tmp (short enough for AF_UNIX), removed afterwards."""
    folder = tempfile.mkdtemp(dir="/tmp")
    path = os.path.join(folder, "robocup")
    yield path
    if os.path.exists(path):
        os.unlink(path)
    os.rmdir(folder)
