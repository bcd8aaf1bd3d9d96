"""Two faces a fraction of a cell apart: which one each boundary sample belongs on.

Where two faces run side by side closer than a cell (a wall meeting another at a few degrees
in a wedge that tapers to a tip, as in soapbox.stp; a fin thinner than a cell), the BLACK band
along them is one or two cells wide and every 3 x 3 box on it holds both. The plane fit sees
two walls and fails; the by-surface fit (:func:`.refine.refine`) finds two crossings and leaves
the choice open; a 2 x 2 block or the cell alone may hold one face only and pick it, or the
sample stays at its cell centre, half a cell off either face. Where the band is one cell wide
the chain passes each of its cells twice, out along one face and back along the other, and
both passes get the same point (where the faces are less than a tenth of a cell apart, the
3 x 3 fit's plane between them): a zero-width spike, which :func:`.repair.spikes` would cut
as a dangling sheet, or samples that cross each other near the tip, which the fit cuts off.

The chain settles the choice. A closed chain is its band's outer border, with the outside on
one side all the way round: each sample belongs on the face whose trace lies farthest towards
that side. At the tip of a fold, where the chain turns back, the two traces cross.
"""

from __future__ import annotations

import numpy as np

from ..planar import shoelace_area
from ..tol import tol
from .cells import LayerCells
from .refine import box_points, has_points, surface_traces

SLIVER_ANGLE = tol.refine.sliver_angle
TIP_MARGIN = tol.refine.tip_margin
SLIVER_GAP = tol.refine.sliver_gap


def outside_normals(chain):
    """(n, 2) float64: unit normals towards a closed chain's outside, from its cells.

    From each cell's neighbours along the chain; zero where they coincide (the tip of a fold,
    where the chain turns back on itself).
    """
    t = (np.roll(chain, -1, axis=0) - np.roll(chain, 1, axis=0)).astype(np.float64)
    # the outside is on the right of a counter-clockwise chain
    turn = 1.0 if shoelace_area(chain.astype(np.float64)) > 0 else -1.0
    nrm = turn * np.column_stack([t[:, 1], -t[:, 0]])
    return nrm / np.maximum(np.linalg.norm(nrm, axis=1), 1e-300)[:, None]


def _tip(traces, centre):
    """Where a fold's two traces cross, if that is in its cell (give or take TIP_MARGIN)."""
    if len(traces) != 2:
        return None
    normal = traces[:, 3:5]
    offset = np.einsum("ij,ij->i", normal, traces[:, :2])
    if abs(np.linalg.det(normal)) < 1e-9:
        return None
    x = np.linalg.solve(normal, offset)
    return x if np.all(np.abs(x - centre) <= 0.5 + TIP_MARGIN) else None


def place_sides(xy, ok, chain, closed, cells: LayerCells, by_surface, mixed, cell_points=None):
    """Samples whose box holds two faces side by side, placed on the one nearest the chain's
    outside (in place).

    Parameters
    ----------
    xy : (n, 2) float64
        Samples, grid units.
    ok : (n,) bool
        Placed by a fit; set where a sample is placed here.
    chain : (n, 2) int64
    closed : bool
        Only a closed chain has an outside.
    cells : LayerCells
    by_surface : callable or None
        Returns :func:`.refine.surface_moments` of the layer (None: the faces are unknown).
    mixed : (n,) bool
        The samples looked at: those no fit placed, and those of the cells a fold passes
        twice (the fits put both passes on the same point). Not the others: moving those too
        put the teapot's z 17.95 4.7 eps off where its handle meets the body (why was not
        looked into).
    cell_points : callable, optional
        The points of some cells (:func:`.layer.point_lookups`): a trace whose surface has no
        points above and below near its sample (:func:`.refine.has_points`) runs on past the
        face's edge and is passed over where another is not.

    Returns
    -------
    (n,) bool
        The samples placed here.
    """
    sided = np.zeros(len(xy), bool)
    if not closed or by_surface is None or not mixed.any() or len(xy) < 3:
        return sided
    rows = np.nonzero(mixed)[0]
    traces, count = surface_traces(chain[rows, 1] * cells.width + chain[rows, 0], cells, by_surface())
    outside = outside_normals(chain)[rows]
    parallel = np.cos(np.radians(SLIVER_ANGLE))
    for r in np.nonzero(count >= 2)[0]:
        k, tr = rows[r], traces[r, : count[r]]
        normals = tr[:, 3:5]
        if np.abs(normals @ normals.T).min() < parallel:
            continue  # a crease between the faces: left to the corners
        centre = chain[k] + 0.5
        if not outside[r].any():
            x = _tip(tr, centre)
        elif np.ptp(tr[:, :2] @ normals[0]) < SLIVER_GAP:
            # the faces are one at the printer's resolution (two patches of a smooth surface
            # meeting at a seam): left as the fits placed it
            continue
        else:
            x = _outermost(tr, chain[k], outside[r], cells, cell_points)
        if x is not None:
            xy[k], ok[k], sided[k] = x, True, True
    return sided


def _outermost(traces, cell, outside, cells: LayerCells, cell_points):
    """The sample of the trace farthest towards ``outside`` of those whose surface has points
    near it (all, where none has or the points are unknown).

    At a corner between two faces less than SLIVER_ANGLE apart, the trace of the one that
    ends runs on past its edge, outside the other: soapbox.stp z 14.15, the wall x = 16.5
    meeting face 68 at 18 degrees, where face 68's trace put a sample 1.1 cells past the
    corner 0.017 mm outside the wall (its points below the plane 1.27 cells off).
    """
    if cell_points is not None:
        points = box_points(cell, cells, cell_points)  # one lookup for all the traces
        near = [has_points(points, t[:2], t[2]) for t in traces]
        if any(near):
            traces = traces[np.array(near)]
    return traces[int(np.argmax((traces[:, :2] - (cell + 0.5)) @ outside)), :2]
