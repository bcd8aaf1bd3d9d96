"""pointslice: slice free-form CAD models into printable layers by way of a point cloud.

Pipeline (one subpackage per stage): model -> sampling -> slicing -> fitting -> export,
with evaluation (accuracy, figures) on the side. ``slice_model`` runs it all.
"""

from .api import Cancelled, SliceResult, plane_heights, slice_model
from .errors import MemoryEstimateError, MissingExtraError, ModelError, ParameterError, PointsliceError
from .fitting import Contour
from .model import Model, Surface, load_model
from .params import Refine, SliceParams
from .slicing import Layer

__version__ = "0.1.0"

__all__ = [
    "Cancelled", "Contour", "Layer", "MemoryEstimateError", "MissingExtraError", "Model",
    "ModelError", "ParameterError", "PointsliceError", "Refine", "SliceParams", "SliceResult",
    "Surface", "load_model", "plane_heights", "slice_model",
]
