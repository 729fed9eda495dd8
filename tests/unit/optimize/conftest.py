"""A throwaway PostgreSQL server on 127.0.0.1 for the shared-study tests, stopped afterwards.

The server binaries are PostgreSQL's own (``initdb``, ``pg_ctl``: on PATH or in Debian's
``/usr/lib/postgresql/<version>/bin``; ``.ci/run`` installs Debian's ``postgresql`` package
when they are missing). The cluster lives in a temporary folder; as root it runs as the
``postgres`` user, which PostgreSQL requires. Without the binaries the tests are skipped,
unless ``OMNIKICK_REQUIRE_POSTGRES`` is set (CI sets it), in which case they fail.
"""

from __future__ import annotations

import glob
import os
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest


def _binary(name: str) -> str | None:
    found = shutil.which(name)
    if found:
        return found
    candidates = sorted(glob.glob(f"/usr/lib/postgresql/*/bin/{name}"))
    return candidates[-1] if candidates else None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="session")
def postgres_url() -> Iterator[str]:
    """``postgresql://omnikick@127.0.0.1:PORT/omnikick`` of a fresh server (trust authentication)."""
    initdb, pg_ctl = _binary("initdb"), _binary("pg_ctl")
    if initdb is None or pg_ctl is None:
        if os.environ.get("OMNIKICK_REQUIRE_POSTGRES"):
            pytest.fail("PostgreSQL's initdb and pg_ctl are not installed (Debian: apt-get install postgresql)")
        pytest.skip("PostgreSQL's initdb and pg_ctl are not installed")
    folder = Path(tempfile.mkdtemp(prefix="omnikick-pg-"))
    as_user: list[str] = []
    if os.geteuid() == 0:  # PostgreSQL refuses to run as root
        shutil.chown(folder, "postgres", "postgres")
        as_user = ["runuser", "-u", "postgres", "--"]
    data, port = folder / "data", _free_port()
    subprocess.run([*as_user, initdb, "-D", str(data), "-U", "omnikick", "--auth=trust", "-E", "UTF8"],
                   check=True, capture_output=True)
    options = f"-p {port} -k {folder} -c listen_addresses=127.0.0.1 -c fsync=off"
    subprocess.run([*as_user, pg_ctl, "-D", str(data), "-o", options, "-l", str(folder / "log"), "-w", "start"],
                   check=True, capture_output=True)
    try:
        createdb = _binary("createdb") or "createdb"
        subprocess.run([createdb, "-h", "127.0.0.1", "-p", str(port), "-U", "omnikick", "omnikick"], check=True,
                       capture_output=True)
        yield f"postgresql://omnikick@127.0.0.1:{port}/omnikick"
    finally:
        subprocess.run([*as_user, pg_ctl, "-D", str(data), "-m", "immediate", "stop"], capture_output=True)
        shutil.rmtree(folder, ignore_errors=True)
