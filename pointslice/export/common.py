"""What every exporter shares: the options, the rings of a layer as polylines, value checks."""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ParameterError
from .profiles import Profile
from .regions import layer_rings


@dataclass(frozen=True)
class ExportOptions:
    """What the exporters need besides the slices.

    Attributes
    ----------
    profile : Profile
    per_layer_svg : bool
        Also one SVG per layer.
    center_on_bed : bool
        G-code: move the part to the profile's bed centre (False keeps the model's x, y).
    """

    profile: Profile
    per_layer_svg: bool = False
    center_on_bed: bool = True


def rings(result, layer):
    """The layer's rings sampled within eps / 20 (for the formats that have no splines)."""
    return layer_rings(layer, result.params.epsilon / 20)


def check_positive(name, v):
    if not (v > 0):
        raise ParameterError(f"{name} must be positive, got {v}")
