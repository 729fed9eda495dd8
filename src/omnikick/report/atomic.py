"""Atomic file writing: a reader (or a crash, or Ctrl-C) never sees a half-written file.

The text goes to a temporary file in the target's directory (so the final rename
stays on one file system), is flushed and ``fsync``-ed, and then replaces the
target with ``os.replace`` — atomic on POSIX and Windows. The directory is
``fsync``-ed too where the platform allows it, so the rename itself survives a
power loss. On any failure the temporary file is removed and the old target, if
there was one, is left as it was.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
from pathlib import Path
from typing import Any

from omnikick.errors import OmnikickError, ParameterError
from omnikick.report.output import json_ready

_UMASK_LOCK = threading.Lock()


def check_folder(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` as a Path if its folder exists and this process may create a file in it.

    Checked before a long run, so that a mistyped folder is one error line now, not after the run.
    ``what`` names the file in the message (``"plot file"``).
    """
    file = Path(path)
    folder = file.parent
    if not folder.is_dir():
        raise ParameterError(f"{what} {file}: the folder {folder} does not exist", field=what.split()[0])
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ParameterError(f"{what} {file}: cannot create a file in {folder}", field=what.split()[0])
    return file


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically and return the path.

    Raises:
        OmnikickError: if the directory does not exist or is not writable (the message names the file).

    """
    file = Path(path)
    directory = file.parent if str(file.parent) else Path(".")
    try:
        descriptor, temporary = tempfile.mkstemp(prefix=f".{file.name}.", suffix=".tmp", dir=directory)
    except OSError as error:
        raise OmnikickError(f"cannot write {file}: {error.strerror or error}") from None
    try:
        os.fchmod(descriptor, 0o666 & ~_umask())  # mkstemp's 0600 → what open() would give the file
        with os.fdopen(descriptor, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.replace(temporary, file)
    except BaseException as error:  # also KeyboardInterrupt: never leave the temporary file behind
        Path(temporary).unlink(missing_ok=True)
        if isinstance(error, OSError):
            raise OmnikickError(f"cannot write {file}: {error.strerror or error}") from None
        raise
    _fsync_directory(directory)
    return file


def _umask() -> int:
    """The process's file-creation mask (read by setting it and putting it back, under a lock)."""
    with _UMASK_LOCK:
        mask = os.umask(0o022)
        os.umask(mask)
    return mask


def write_text_atomic(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (see :func:`write_bytes_atomic`) and return the path."""
    return write_bytes_atomic(path, text.encode(encoding))


def _fsync_directory(directory: Path) -> None:
    """Make the rename durable; a no-op where directories cannot be opened (Windows)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_json_atomic(path: str | os.PathLike[str], payload: Any, indent: int | None = 1) -> Path:
    """Write ``payload`` as strict JSON (NaN → null, never the non-standard ``NaN`` token) atomically."""
    text = json.dumps(json_ready(payload), indent=indent, allow_nan=False) + "\n"
    return write_text_atomic(path, text)
