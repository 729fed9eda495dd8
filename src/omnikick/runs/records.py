"""Resumable result files (``sweep --out``, ``stress --out``): what was finished is kept, never wiped.

A record file holds its ``kind`` (``"sweep"``, ``"stress"`` or ``"transfer"``), the ``options`` that
fix every kick's outcome (seed, perturbation level, step, a digest of the whole kick parameter
set, and the code that ran the kicks: omnikick's version and a digest of its source files), and
the finished kicks. Run again with the same ``--out``, a command reads the file, keeps the kicks
it finished, says so on stderr (one line: how many were kept) and runs only the others; a file
made with other options or by other code (an upgrade, an edited checkout), or one that is not
such a record, is refused with one line naming the difference, and left as it is: kicks of two
versions of the engine never mix in one record.
"""

from __future__ import annotations

import functools
import hashlib
import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omnikick import __version__
from omnikick.errors import OmnikickError
from omnikick.kick.parameters import KickParameters, default_parameters, parameters_to_dict

#: A record file larger than this is not one of ours [bytes] (a million kicks are about 1 GB).
MAX_RECORD_BYTES = 2 << 30


def params_digest(params: KickParameters | None) -> str:
    """A short digest of the whole kick parameter set (``None``: the package defaults)."""
    data = parameters_to_dict(params if params is not None else default_parameters())
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


@functools.cache
def code_digest() -> str:
    """A short digest of omnikick's own source and data files (``*.py``, ``*.toml``) as installed.

    Any change to the engine's code or default parameters changes it, whether or not the version
    number moved (an editable checkout, a patched install).
    """
    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for file in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".toml") and "__pycache__" not in p.parts):
        digest.update(file.relative_to(root).as_posix().encode() + b"\0" + file.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def code_options() -> dict[str, str]:
    """The record options that name the code running the kicks: ``{"omnikick", "code_digest"}``."""
    return {"omnikick": __version__, "code_digest": code_digest()}


def resume_notice(path: str | Path, kind: str, kept: int, total: int) -> None:
    """One line on stderr when ``--out`` already holds finished kicks (resuming is never silent)."""
    if kept:
        print(f"omnikick {kind}: resuming --out {path}: {kept} of {total} kicks already finished there are kept, "
              f"{total - kept} to run (to run them all again, choose another --out or move the file away)",
              file=sys.stderr, flush=True)


def read_record(path: str | Path, kind: str, options: Mapping[str, Any]) -> dict[str, Any] | None:
    """The record in ``path`` made by ``kind`` with ``options``, or None if there is no file.

    Raises:
        OmnikickError: the file exists but cannot be read, is not a ``kind`` record, or was made with
            other options (the message names them); the file is not touched.

    """
    file = Path(path)
    if not file.exists():
        return None
    hint = "; choose another --out or move the file away"
    try:
        if file.stat().st_size > MAX_RECORD_BYTES:
            raise OmnikickError(f"--out {file} is too large to be a {kind} record{hint}")
        data = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise OmnikickError(f"--out {file} exists but is not a readable {kind} record ({error}){hint}") from None
    if not isinstance(data, dict) or data.get("kind") != kind or not isinstance(data.get("options"), dict):
        raise OmnikickError(f"--out {file} exists but is not an omnikick {kind} record{hint}")
    theirs: dict[str, Any] = data["options"]
    differ = [f"{key} {theirs.get(key)!r} (now {value!r})" for key, value in options.items() if theirs.get(key) != value]
    if any(key in options and theirs.get(key) != options[key] for key in ("omnikick", "code_digest")):
        raise OmnikickError(f"--out {file} holds a {kind} made by other omnikick code: {', '.join(differ)}; its "
                            f"kicks would not mix with this version's{hint}")
    if differ:
        raise OmnikickError(f"--out {file} holds a {kind} made with other options: {', '.join(differ)}; rerun with "
                            f"those options to resume it{hint}")
    return data
