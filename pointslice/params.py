"""Slicing parameters: one frozen struct, validated once, naming the bad parameter."""

from __future__ import annotations

import enum
import math
import numbers
import os
import sys
from dataclasses import dataclass

from .errors import ParameterError, parse_enum

#: Most worker processes one run may ask for.
MAX_JOBS = 1024


def _shown(name):
    return name.replace("_", "-")



def _is_bool(value):
    """Whether ``value`` is a bool or numpy bool. numpy is not imported for this: where it is
    not loaded, no value can be one of its types (so the CLI's --help stays light)."""
    np = sys.modules.get("numpy")
    return isinstance(value, bool) or (np is not None and isinstance(value, np.bool_))

def real(name, value, low=None, high=None, low_open=True):
    """``value`` as a finite float in (low, high) (or [low, high) with ``low_open=False``).

    Raises
    ------
    ParameterError
        Naming the parameter, for a value that is not a real number (a string, a bool, None),
        NaN, infinite, or out of range.
    """
    if _is_bool(value) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{_shown(name)} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{_shown(name)} must be a finite number, got {value!r}")
    if low is not None and (v <= low if low_open else v < low):
        word = "positive" if low == 0 and low_open else f"at least {low:g}"
        raise ParameterError(f"{_shown(name)} must be {word}, got {value!r}")
    if high is not None and v >= high:
        raise ParameterError(f"{_shown(name)} must be below {high:g}, got {value!r}")
    return v


def integer(name, value, low, high):
    """``value`` as an int in [low, high]; a float with a fraction, a string or a bool is refused."""
    if _is_bool(value):
        raise ParameterError(f"{_shown(name)} must be a whole number, got {value!r}")
    if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral) and math.isfinite(value) and float(value).is_integer():
        value = int(value)
    if not isinstance(value, numbers.Integral):
        raise ParameterError(f"{_shown(name)} must be a whole number, got {value!r}")
    if not low <= int(value) <= high:
        raise ParameterError(f"{_shown(name)} must be between {low} and {high}, got {value!r}")
    return int(value)


class Refine(enum.Enum):
    """How boundary samples are placed before fitting."""

    PLANE = "plane"  # sub-cell: the plane crossing fitted to the nearby points
    NONE = "none"  # the paper: cell centres


@dataclass(frozen=True)
class SliceParams:
    """Everything that decides the result of a slice.

    Attributes
    ----------
    layer_height : float
        lambda, mm: planes at z0 + (k + 1/2) lambda.
    epsilon : float
        eps, mm: the printer's addressability, the grid cell and the voxel height.
    density : float
        Sample spacing delta as a fraction of eps (every surface point lies within delta of a
        sample; the paper asks delta < eps).
    refine : Refine
    fit_tolerance : float or None
        Max fit error, mm. Default: eps with ``refine=none`` (the paper), eps / 5 otherwise.
    degree : int
        Degree of the fitted curves.
    corner_angle : float
        Degrees: a chain turning more sharply than this (over a few cells) has a crease there,
        kept sharp in the fit. 0 turns corner detection off.
    close_gaps : float
        Open curves whose ends are at most this far apart (mm) are closed (0: never).
    jobs : int
        Worker processes (0: all cores).
    chunk_points : int
        Points sampled at once: peak memory is set by this, not by the model.
    debug_layers : tuple of int
        Layers whose intermediate cells are kept for pictures.
    adaptive : float or None
        Largest cusp (stair-step) height, mm: the layers are as thick as the surface's slope
        allows, between ``min_layer_height`` and ``max_layer_height``
        (:mod:`pointslice.slicing.adaptive`); None: uniform layers of ``layer_height``.
    min_layer_height, max_layer_height : float
        Thickness bounds of adaptive layers, mm.
    snap_flats : bool
        Uniform layers, with a plane just below each horizontal face (always so when adaptive).
    """

    layer_height: float = 0.1
    epsilon: float = 0.05
    density: float = 0.7
    refine: Refine = Refine.PLANE
    fit_tolerance: float | None = None
    degree: int = 3
    corner_angle: float = 40.0
    close_gaps: float = 0.0
    jobs: int = 0
    chunk_points: int = 500_000
    debug_layers: tuple = ()
    adaptive: float | None = None
    min_layer_height: float = 0.05
    max_layer_height: float = 0.3
    snap_flats: bool = False

    def __post_init__(self):
        object.__setattr__(self, "refine", parse_enum(Refine, self.refine, "refine"))
        for name in ("layer_height", "epsilon", "density"):
            object.__setattr__(self, name, real(name, getattr(self, name), low=0.0))
        if self.density >= 1:
            raise ParameterError(f"density must be below 1 (delta < eps), got {self.density}")
        if self.fit_tolerance is not None:
            object.__setattr__(self, "fit_tolerance", real("fit_tolerance", self.fit_tolerance, low=0.0))
        object.__setattr__(self, "corner_angle",
                           real("corner_angle", self.corner_angle, low=0.0, high=180.0, low_open=False))
        object.__setattr__(self, "close_gaps", real("close_gaps", self.close_gaps, low=0.0, low_open=False))
        object.__setattr__(self, "degree", integer("degree", self.degree, 1, 5))
        object.__setattr__(self, "jobs", integer("jobs", self.jobs, 0, MAX_JOBS))
        object.__setattr__(self, "chunk_points", integer("chunk_points", self.chunk_points, 1, 10**12))
        if isinstance(self.debug_layers, (str, bytes)) or not hasattr(self.debug_layers, "__iter__"):
            raise ParameterError(f"debug-layers must be a sequence of layer numbers, got {self.debug_layers!r}")
        object.__setattr__(self, "debug_layers",
                           tuple(integer("debug_layers", i, 0, 10**9) for i in self.debug_layers))
        if self.adaptive is not None:
            object.__setattr__(self, "adaptive", real("adaptive", self.adaptive, low=0.0))
        for name in ("min_layer_height", "max_layer_height"):
            object.__setattr__(self, name, real(name, getattr(self, name), low=0.0))
        if self.min_layer_height > self.max_layer_height:
            raise ParameterError(f"min-layer-height {self.min_layer_height:g} mm is above max-layer-height "
                                 f"{self.max_layer_height:g} mm")
        if not _is_bool(self.snap_flats):
            raise ParameterError(f"snap-flats must be true or false, got {self.snap_flats!r}")
        object.__setattr__(self, "snap_flats", bool(self.snap_flats))

    @property
    def spacing(self) -> float:
        """delta, mm."""
        return self.density * self.epsilon

    @property
    def tolerance(self) -> float:
        if self.fit_tolerance is not None:
            return self.fit_tolerance
        return self.epsilon if self.refine is Refine.NONE else self.epsilon / 5

    @property
    def thinnest(self) -> float:
        """The thinnest layer, mm: ``min_layer_height`` when adaptive, else ``layer_height``."""
        return self.min_layer_height if self.adaptive is not None else self.layer_height

    @property
    def thickest(self) -> float:
        """The thickest layer, mm: ``max_layer_height`` when adaptive, else ``layer_height``."""
        return self.max_layer_height if self.adaptive is not None else self.layer_height

    @property
    def workers(self) -> int:
        return int(self.jobs) or (os.cpu_count() or 1)
