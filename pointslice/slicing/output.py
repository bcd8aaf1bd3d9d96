"""What slicing gives back: a layer's contours, its intermediate cells, and the time per stage."""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .cells import LayerCells
from .grid import Grid


@dataclass(frozen=True, eq=False)
class Layer:
    """The result for one slicing plane.

    Attributes
    ----------
    index : int
    z : float
        Plane height, mm.
    contours : tuple of Contour
    n_points : int
        Slab points used.
    gaps : tuple of (x, y, width)
        One per open contour left (where a patch is missing, or the surface is open): the
        middle of a gap between the nearest free ends, of different curves or of one curve's
        own two ends (:func:`.gaps.true_gaps`), and its width, mm.
    closed_gaps : int
        Gaps wider than eps bridged because they were at most ``close_gaps`` (ends of two
        curves joined, or a chain's own ends closed); ends within eps are always joined.
    dropped : int
        Open curves dropped because they lay inside the material (fins, tube ends inside).
    spikes : int
        Contours from which a zero-width spike (a dangling sheet outside the solid) was cut.
    roles : tuple of str
        "outer", "hole" or "open" per contour (even-odd nesting); empty where not computed.
    closed_gap_sites : tuple of (x, y, width)
        Where the ``closed_gaps`` were bridged: the middle of the two ends, and their distance, mm.
    spike_sites : tuple of (x, y, length, width)
        Where the ``spikes`` were cut: the spike's tip, its length from its base and its mean
        width (area / length), mm.
    """

    index: int
    z: float
    contours: tuple
    n_points: int = 0
    gaps: tuple = ()
    closed_gaps: int = 0
    dropped: int = 0
    spikes: int = 0
    roles: tuple = ()
    closed_gap_sites: tuple = ()
    spike_sites: tuple = ()


@dataclass(frozen=True, eq=False)
class LayerDebug:
    """Intermediate cells of one layer, for pictures (``--debug``)."""

    grid: Grid
    cells: LayerCells
    labels: np.ndarray  # component of each BLACK cell, in black_keys order
    chains: tuple  # (k, 2) int64 cell chains, ordered
    samples: tuple  # (k, 2) float64 boundary samples fitted, mm
    closed: tuple


@dataclass
class StageTimes:
    """Seconds spent per stage (summed over layers)."""

    sampling: float = 0.0
    layers: float = 0.0
    curves: float = 0.0
    boundary: float = 0.0
    fit: float = 0.0

    def add(self, other: StageTimes):
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))

    def as_dict(self):
        return {f.name: getattr(self, f.name) for f in fields(self)}


__all__ = ["Layer", "LayerDebug", "StageTimes"]
