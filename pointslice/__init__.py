"""pointslice: slice free-form CAD models into printable layers by way of a point cloud.

Pipeline (one subpackage per stage): model -> sampling -> slicing -> fitting -> export,
with evaluation (accuracy, figures) on the side. ``slice_model`` runs it all.
"""

import importlib

from .errors import MemoryEstimateError, MissingExtraError, ModelError, ParameterError, PointsliceError

# The rest is imported on first use (PEP 562), so that ``pointslice --help`` and the error
# classes cost no numpy, numba or OpenCascade import.
_LAZY = {
    "Cancelled": ".api", "SliceResult": ".api", "plane_heights": ".api", "slice_model": ".api",
    "Contour": ".fitting", "Model": ".model", "Surface": ".model", "load_model": ".model",
    "Refine": ".params", "SliceParams": ".params", "Layer": ".slicing",
}


def __getattr__(name):
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__version__ = "0.1.0"

__all__ = [
    "Cancelled", "Contour", "Layer", "MemoryEstimateError", "MissingExtraError", "Model",
    "ModelError", "ParameterError", "PointsliceError", "Refine", "SliceParams", "SliceResult",
    "Surface", "load_model", "plane_heights", "slice_model",
]
