"""Slicing parameters: one frozen struct, validated once, naming the bad parameter."""

from __future__ import annotations

import enum
import os
from dataclasses import dataclass

from .errors import ParameterError, parse_enum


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

    def __post_init__(self):
        object.__setattr__(self, "refine", parse_enum(Refine, self.refine, "refine"))
        for name in ("layer_height", "epsilon", "density"):
            v = getattr(self, name)
            try:
                ok = float(v) > 0 and float(v) < float("inf")
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise ParameterError(f"{name.replace('_', '-')} must be a positive number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if self.density >= 1:
            raise ParameterError(f"density must be below 1 (delta < eps), got {self.density}")
        if self.fit_tolerance is not None and not self.fit_tolerance > 0:
            raise ParameterError(f"fit-tolerance must be positive, got {self.fit_tolerance}")
        if not 1 <= int(self.degree) <= 5:
            raise ParameterError(f"degree must be between 1 and 5, got {self.degree}")
        if int(self.jobs) < 0:
            raise ParameterError(f"jobs must be 0 (all cores) or more, got {self.jobs}")
        object.__setattr__(self, "debug_layers", tuple(int(i) for i in self.debug_layers))

    @property
    def spacing(self) -> float:
        """delta, mm."""
        return self.density * self.epsilon

    @property
    def tolerance(self) -> float:
        if self.fit_tolerance is not None:
            return float(self.fit_tolerance)
        return self.epsilon if self.refine is Refine.NONE else self.epsilon / 5

    @property
    def workers(self) -> int:
        return int(self.jobs) or (os.cpu_count() or 1)
