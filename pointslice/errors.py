"""One error base class for everything pointslice refuses to do."""

from __future__ import annotations

import enum


class PointsliceError(Exception):
    """Base class: a clear, one-line reason why the work cannot be done."""


class ParameterError(PointsliceError, ValueError):
    """A parameter is out of range; the message names it."""


class ModelError(PointsliceError):
    """A model file or built-in name cannot be read into surfaces."""


class MemoryEstimateError(PointsliceError, MemoryError):
    """The estimated working set would not fit in memory."""


class MissingExtraError(PointsliceError, ImportError):
    """An optional dependency is not installed; the message names the extra."""


def require(module: str, extra: str):
    """Import an optional dependency lazily, naming the pip extra when it is missing."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingExtraError(
            f"this needs the optional dependency {module!r}: pip install 'pointslice[{extra}]'"
        ) from exc


def parse_enum(cls: type[enum.Enum], value, name: str):
    """Turn a string option into an enum member; the error lists the valid values."""
    if isinstance(value, cls):
        return value
    try:
        return cls(str(value).lower())
    except ValueError:
        valid = ", ".join(m.value for m in cls)
        raise ParameterError(f"{name}: {value!r} is not one of {valid}") from None
