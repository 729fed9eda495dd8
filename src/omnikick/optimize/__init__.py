"""Parameter optimization of the kick (DESIGN §6, paper §6): spaces, objectives, CMA-ES studies, Table 1.

Optuna, cmaes and Dask are optional (``pip install 'omnikick[optimize]'``); they
are imported when a study runs. The names below are loaded on first use, so
``import omnikick.cli.optimize`` (done by the CLI) stays cheap.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "OBJECTIVES": "objectives", "EvalResult": "objectives", "EvalTask": "objectives", "Objective": "objectives",
    "evaluate": "objectives", "get_objective": "objectives",
    "SPACES": "spaces", "Dimension": "spaces", "ParameterSpace": "spaces", "get_space": "spaces",
    "SUMMARY_KEYS": "summary", "StudyConfig": "config", "measure_study_overhead": "study", "run_study": "study",
    "table1": "table1",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import the submodule that defines ``name`` on first access."""
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module = importlib.import_module(f"{__name__}.{_EXPORTS[name]}")
    value = getattr(module, name)
    globals()[name] = value
    return value
