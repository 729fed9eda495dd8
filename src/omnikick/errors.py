"""The exception hierarchy: everything a user can get wrong is an :class:`OmnikickError`."""

from __future__ import annotations


def one_line(error: object) -> str:
    """``str(error)`` on one line: every run of whitespace, newlines included, one space (messages quote other libraries)."""
    return " ".join(str(error).split())


class OmnikickError(Exception):
    """Root of omnikick's errors; the CLI prints these as one line, without a traceback."""


class ParameterError(OmnikickError, ValueError):
    """A parameter (robot table, kick file, CLI option) is missing, unknown or out of range."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field

    def __reduce__(self) -> tuple[type[ParameterError], tuple[str, str | None]]:
        """Pickled with its field, so that it crosses a process pool whole."""
        return type(self), (str(self), self.field)


class OutOfReachError(OmnikickError):
    """A requested ball position lies outside the kick limits.

    ``distance_m`` is how far the ball is outside the reachable region.
    """

    def __init__(self, message: str, distance_m: float) -> None:
        super().__init__(message)
        self.distance_m = distance_m

    def __reduce__(self) -> tuple[type[OutOfReachError], tuple[str, float]]:
        """Pickled with its distance (the default would call ``__init__`` without it, and fail)."""
        return type(self), (str(self), self.distance_m)


class SimulationError(OmnikickError):
    """The simulator could not be built or stepped (missing optional dependency, bad model)."""
