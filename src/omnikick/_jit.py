"""numba's ``njit`` when numba is installed, the identity otherwise (same results, slower).

The engine's per-tick kernels (:mod:`omnikick.kinematics.kernels`, the observer's
update) are plain loops over tiny arrays, where NumPy's per-call overhead would
dominate; compiled, they cost microseconds. ``cache=True`` keeps the machine code
between processes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

_njit: Any
try:  # numba is a dependency; the fallback keeps the engine importable where it is missing
    from numba import njit as _njit

    COMPILED = True
except ImportError:  # pragma: no cover - exercised only without numba
    _njit = None
    COMPILED = False


def jit(function: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``function`` with numba (nopython, cached) if numba is there."""
    if _njit is None:  # pragma: no cover
        return function
    return _njit(cache=True, nogil=True)(function)  # type: ignore[no-any-return]
