"""omnikick: an omni-directional kick engine for humanoid robots (NAO H25 V6 first)."""

from omnikick.errors import OmnikickError, OutOfReachError, ParameterError

__version__ = "0.1.0"
__all__ = ["OmnikickError", "OutOfReachError", "ParameterError", "__version__"]
