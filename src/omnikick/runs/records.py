"""Resumable result files (``sweep --out``, ``stress --out``): what was finished is kept, never wiped.

A record file holds its ``kind`` (``"sweep"`` or ``"stress"``), the ``options`` that fix
every kick's outcome (seed, perturbation level, step, and a digest of the whole kick
parameter set), and the finished kicks. Run again with the same ``--out``, a command
reads the file, keeps the kicks it finished and runs only the others; a file made with
other options, or one that is not such a record, is refused with one line naming the
difference, and left as it is.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from omnikick.errors import OmnikickError
from omnikick.kick.parameters import KickParameters, default_parameters, parameters_to_dict

#: A record file larger than this is not one of ours [bytes] (a million kicks are about 1 GB).
MAX_RECORD_BYTES = 2 << 30


def params_digest(params: KickParameters | None) -> str:
    """A short digest of the whole kick parameter set (``None``: the package defaults)."""
    data = parameters_to_dict(params if params is not None else default_parameters())
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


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
    if differ:
        raise OmnikickError(f"--out {file} holds a {kind} made with other options: {', '.join(differ)}; rerun with "
                            f"those options to resume it{hint}")
    return data
