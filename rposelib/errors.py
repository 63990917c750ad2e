"""Exception types of rposelib.

Every error the library raises on bad input derives from :class:`RposeError`,
and its message says what was wrong (file, key, shape, dtype, value) and what
was expected.
"""

from __future__ import annotations

__all__ = [
    "RposeError",
    "ShapeError",
    "ValueRangeError",
    "DataFormatError",
    "CheckpointError",
    "ConfigError",
    "UnitsError",
]


class RposeError(Exception):
    """Base class of every rposelib error."""


class ShapeError(RposeError, ValueError):
    """An array has the wrong shape or dtype."""


class ValueRangeError(RposeError, ValueError):
    """A value is out of its allowed range (NaN, negative size, unknown name, ...)."""


class DataFormatError(RposeError, ValueError):
    """A file on disk does not have the expected layout (missing key, truncated, ...)."""


class CheckpointError(RposeError, ValueError):
    """A checkpoint has the wrong format tag, model name or content."""


class ConfigError(RposeError, ValueError):
    """An unknown preset, architecture or option was requested."""


class UnitsError(DataFormatError):
    """Depth or joints outside the physical range of a sensor: most likely the wrong units.

    The message names the range found and the units flag to pass (millimetres
    read as metres give depths of kilometres and people hundreds of metres tall).
    """


def describe_array(a: object) -> str:
    """Short description of an array-like for error messages: ``shape (2, 3) float32``."""
    shape = getattr(a, "shape", None)
    dtype = getattr(a, "dtype", None)
    if shape is None:
        return f"{type(a).__name__}"
    return f"shape {tuple(shape)} {dtype}"
