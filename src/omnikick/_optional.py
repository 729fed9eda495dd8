"""Import of optional dependencies (pip extras) with a one-line hint when one is missing."""

from __future__ import annotations

import importlib
from types import ModuleType

from omnikick.errors import OmnikickError


class MissingDependencyError(OmnikickError):
    """An optional dependency is not installed; the message names the pip extra that installs it."""

    def __init__(self, module: str, extra: str, purpose: str) -> None:
        super().__init__(f"{purpose} needs the Python package '{module}', which is not installed; "
                         f"install it with: pip install 'omnikick[{extra}]'")
        self.module = module
        self.extra = extra


def require(module: str, extra: str, purpose: str) -> ModuleType:
    """Import ``module`` or raise :class:`MissingDependencyError` naming ``extra`` (e.g. ``"plot"``)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingDependencyError(module.split(".")[0], extra, purpose) from None
