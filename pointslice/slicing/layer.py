"""One layer, from its slab of points to fitted contours."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..fitting import Contour, fit_chain
from .boundary import enclosed_area, order_curve
from .cells import LayerCells, classify, separate
from .refine import cell_moments, refine

MAX_DROPPED_RUN = 8
#: |dz| below this (in cells) is on the plane
ON_PLANE = 1e-7


def _short_runs(mask, closed, longest):
    """Elements of ``mask`` in runs of at most ``longest`` consecutive True values."""
    n = len(mask)
    if not mask.any() or mask.all():
        return np.zeros(n, bool)
    # rotate a closed chain to start on a False so that no run wraps around
    shift = int(np.argmin(mask)) if closed else 0
    m = np.roll(mask, -shift)
    edges = np.diff(np.r_[0, m.astype(np.int8), 0])
    starts = np.nonzero(edges == 1)[0]
    ends = np.nonzero(edges == -1)[0]
    out = np.zeros(n, bool)
    for a, b in zip(starts, ends):
        if b - a <= longest:
            out[a:b] = True
    return np.roll(out, shift)


@dataclass(frozen=True)
class Grid:
    """The model's eps grid: cell (ix, iy) covers [x0 + ix eps, x0 + (ix + 1) eps) x ...

    Attributes
    ----------
    x0, y0 : float
        Origin, mm (two cells outside the model's bounding box).
    eps : float
    width : int
        Cells per row including the margin (keys are iy * width + ix).
    """

    x0: float
    y0: float
    eps: float
    width: int

    @classmethod
    def around(cls, bbox, eps):
        x0 = float(bbox[0][0]) - 2 * eps
        y0 = float(bbox[0][1]) - 2 * eps
        width = int(np.ceil((bbox[1][0] - x0) / eps)) + 3
        return cls(x0, y0, float(eps), width)

    def to_mm(self, xy):
        return np.column_stack([self.x0 + xy[:, 0] * self.eps, self.y0 + xy[:, 1] * self.eps])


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
    """

    index: int
    z: float
    contours: tuple
    n_points: int = 0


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
    extra: dict = field(default_factory=dict)

    def add(self, other: StageTimes):
        for k in ("sampling", "layers", "curves", "boundary", "fit"):
            setattr(self, k, getattr(self, k) + getattr(other, k))

    def as_dict(self):
        return {k: getattr(self, k) for k in ("sampling", "layers", "curves", "boundary", "fit")}


def slice_layer(points, z, index, grid: Grid, *, refine_mode="plane", tolerance, degree=3,
                corner_angle=40.0, times: StageTimes | None = None, debug=False):
    """Slice one slab of points.

    Parameters
    ----------
    points : (n, 3) float64
        Points with z - eps <= z_p < z + eps.
    z : float
    index : int
    grid : Grid
    refine_mode : {"plane", "none"}
    tolerance : float
        Fit tolerance, mm.

    Returns
    -------
    Layer, LayerDebug or None
    """
    times = times if times is not None else StageTimes()
    t0 = time.perf_counter()
    eps = grid.eps
    gx = (points[:, 0] - grid.x0) / eps
    gy = (points[:, 1] - grid.y0) / eps
    ix = np.floor(gx).astype(np.int64)
    iy = np.floor(gy).astype(np.int64)
    dz = (points[:, 2] - z) / eps
    # a flat face lying on the plane evaluates to z +- rounding noise: put all of it on one
    # side (above), or its cells speckle RED and BLUE into spurious curves
    dz[np.abs(dz) < ON_PLANE] = 0.0
    cells = classify(ix, iy, dz >= 0, grid.width)
    black = cells.black_keys
    t1 = time.perf_counter()
    times.layers += t1 - t0
    if len(black) == 0:
        dbg = LayerDebug(grid, cells, np.zeros(0, int), (), (), ()) if debug else None
        return Layer(index, float(z), (), len(points)), dbg
    _, labels = separate(black, grid.width)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(labels))[:-1])
    t2 = time.perf_counter()
    times.curves += t2 - t1
    moments = None
    if refine_mode == "plane":
        moments = cell_moments(cells, gx - ix - 0.5, gy - iy - 0.5, dz)
    contours, chains, samples, closeds = [], [], [], []
    tb = tf = 0.0
    for g in groups:
        ta = time.perf_counter()
        chain, closed = order_curve(cells.xy(black[g]))
        keys = chain[:, 1] * grid.width + chain[:, 0]
        if moments is not None:
            xy, ok = refine(keys, cells, moments)
            # where the plane fit failed at a crease the cell centre is half a cell off: drop
            # it when it is one of a few between refined neighbours (a long run of failures,
            # as on a nearly flat surface, keeps its centres: dropping it would leave a gap)
            drop = _short_runs(~ok, closed, MAX_DROPPED_RUN)
            if drop.any() and (~drop).sum() >= 8:
                xy, chain = xy[~drop], chain[~drop]
        else:
            xy = chain + 0.5
        mm = grid.to_mm(xy)
        if closed and enclosed_area(mm) < 0:
            mm = mm[::-1]
            chain = chain[::-1]
        tm = time.perf_counter()
        contours.append(fit_chain(mm, closed, tolerance, degree, hard_tolerance=eps, corner_angle=corner_angle))
        te = time.perf_counter()
        tb += tm - ta
        tf += te - tm
        if debug:
            chains.append(chain)
            samples.append(mm)
            closeds.append(closed)
    times.boundary += tb
    times.fit += tf
    # a stable order: by the start of each curve's chain
    dbg = LayerDebug(grid, cells, labels, tuple(chains), tuple(samples), tuple(closeds)) if debug else None
    return Layer(index, float(z), tuple(contours), len(points)), dbg


__all__ = ["Contour", "Grid", "Layer", "LayerDebug", "StageTimes", "slice_layer"]
