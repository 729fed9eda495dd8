"""numba's ``njit`` when numba is installed, the identity otherwise (same results, slower).

The engine's per-tick kernels (:mod:`omnikick.kinematics.kernels`, the observer's
update) are plain loops over tiny arrays, where NumPy's per-call overhead would
dominate; compiled, they cost microseconds. ``cache=True`` keeps the machine code
between processes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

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


@jit
def mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` of small 2-D arrays, as plain loops: a BLAS call costs more than a 3×3 product."""
    n, inner = a.shape
    cols = b.shape[1]
    out = np.empty((n, cols))
    for i in range(n):
        for j in range(cols):
            acc = a[i, 0] * b[0, j]
            for k in range(1, inner):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc
    return out


@jit
def mv(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``a @ v`` of a small 2-D array and a vector, as plain loops (:func:`mm`)."""
    n, inner = a.shape
    out = np.empty(n)
    for i in range(n):
        acc = a[i, 0] * v[0]
        for k in range(1, inner):
            acc += a[i, k] * v[k]
        out[i] = acc
    return out

