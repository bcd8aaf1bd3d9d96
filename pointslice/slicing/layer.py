"""One layer, from its slab of points to fitted contours."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, replace

import numpy as np
import shapely
from numba import njit

from ..fitting import Contour, fit_chain
from ..fitting.bspline import find_corners
from ..fitting.codes import Mark
from ..planar import shoelace_area
from ..tol import polyline_tolerance, tol
from .boundary import order_curve, unfold_flat
from .cells import LayerCells, by_cell, classify, repeated, runs_of, separate
from .corners import mark_creases, round_fillets, square_steps
from .flats import sliver_loop
from .gaps import SAME_SURFACE, Piece, bridged, contour_ends, extend_ends, join, true_gaps
from .grid import Grid
from .nesting import layer_polygons, roles
from .output import Layer, LayerDebug, StageTimes
from .refine import (
    CELL_MARGIN,
    COUNT,
    HEIGHT_SLOPE,
    OFFSETS,
    bend,
    cell_moments,
    height_crossings,
    refine,
    surface_moments,
)
from .repair import is_black, repair_chain
from .slivers import place_sides

ON_PLANE = tol.layer.on_plane
TIP_GAP = tol.refine.tip_gap
TIP_TURN = tol.refine.tip_turn
NEARLY_CLOSED = tol.layer.nearly_closed


@dataclass(frozen=True, eq=False)
class Slab:
    """A layer's slab of points on the grid: positions in cells, and the cells they fall in."""

    gx: np.ndarray  # (n,) float64 x, cells
    gy: np.ndarray  # (n,) float64 y, cells
    ix: np.ndarray  # (n,) int64 cell column
    iy: np.ndarray  # (n,) int64 cell row
    dz: np.ndarray  # (n,) float64 height over the plane, cells
    cells: LayerCells


@dataclass(frozen=True, eq=False)
class PointLookups:
    """What the sub-cell placement reads of a slab's points (all None under ``--refine none``).

    ``moments``: per-cell moment sums (:func:`.refine.cell_moments`); ``by_surface()``: the
    per-(cell, surface) sums, computed on first use (:func:`.refine.surface_moments`);
    ``cell_points(rows)``: the points of those cells (grid positions, heights, surfaces).
    """

    moments: np.ndarray | None = None
    by_surface: object = None
    cell_points: object = None


def classify_slab(points, z, grid: Grid):
    """Step 1: the slab's points on the grid, and its cells coloured (:func:`.cells.classify`)."""
    gx, gy, ix, iy, dz = _on_grid(np.ascontiguousarray(points, np.float64), float(z), float(grid.x0),
                                  float(grid.y0), float(grid.eps), ON_PLANE)
    return Slab(gx, gy, ix, iy, dz, classify(ix, iy, dz >= 0, grid.width))


@njit(cache=True)
def _on_grid(points, z, x0, y0, eps, on_plane):
    """The points in cells: (gx, gy) positions, (ix, iy) cells, dz heights over the plane;
    operation for operation the whole-array form ((x - x0) / eps, floor), in one pass."""
    n = len(points)
    gx, gy, dz = np.empty(n), np.empty(n), np.empty(n)
    ix, iy = np.empty(n, np.int64), np.empty(n, np.int64)
    for p in range(n):
        gx[p] = (points[p, 0] - x0) / eps
        gy[p] = (points[p, 1] - y0) / eps
        ix[p] = np.int64(np.floor(gx[p]))
        iy[p] = np.int64(np.floor(gy[p]))
        d = (points[p, 2] - z) / eps
        # a flat face lying on the plane evaluates to z +- rounding noise: put all of it on
        # one side (above), or its cells speckle RED and BLUE into spurious curves
        dz[p] = 0.0 if abs(d) < on_plane else d
    return gx, gy, ix, iy, dz


def point_lookups(slab: Slab, surface_ids):
    """Step 3: the moment sums and point lookups the sample placement needs."""
    cells, gx, gy, dz = slab.cells, slab.gx, slab.gy, slab.dz
    lx, ly = gx - slab.ix - 0.5, gy - slab.iy - 0.5
    moments = cell_moments(cells, lx, ly, dz)
    # the points by cell, for the few samples that need more than the moments
    grouped = functools.cache(lambda: by_cell(np.ascontiguousarray(cells.point_cell, np.int64), len(cells.keys)))

    def cell_points(rows):
        order, start = grouped()
        idx = runs_of(order, start, np.ascontiguousarray(rows, np.int64))
        sid = None if surface_ids is None else np.asarray(surface_ids)[idx]
        return np.column_stack((gx[idx], gy[idx])), dz[idx], sid

    by_surface = None
    if surface_ids is not None:
        f = np.ascontiguousarray
        # computed once, and only if some chain needs it
        by_surface = functools.cache(lambda: surface_moments(
            f(cells.point_cell, np.int64), f(surface_ids, np.int64), f(lx), f(ly), f(dz), len(cells.keys)))
    return PointLookups(moments, by_surface, cell_points)


def place_samples(keys, chain, closed, cells: LayerCells, lookups: PointLookups):
    """Step 4a: sub-cell samples of a chain (grid units), which the fits placed, and which of
    those lie on one of two faces side by side (:func:`.slivers.place_sides`)."""
    xy, ok, spread, slope = refine(keys, cells, lookups.moments, lookups.by_surface, lookups.cell_points)
    # nearly parallel to the plane, a plane's trace is ill-conditioned: the height field first,
    # of the one face crossing the plane there; where no plane fits, of all the points
    flat = ok & (slope < HEIGHT_SLOPE)
    by_height = _height_place(xy, ok, np.nonzero(flat)[0], chain, cells, lookups, one_face=True)
    _height_place(xy, ok, np.nonzero(~ok)[0], chain, cells, lookups)
    spread = np.where(by_height, np.nan, spread)  # the quadratic has no chord bias to undo
    # the samples no fit placed, and those of the cells the chain passes twice (a fold, whose
    # two passes the fits put on the same point: on one face, or on the 3 x 3 plane between two
    # faces less than a tenth of a cell apart)
    mixed = ~ok | repeated(np.ascontiguousarray(keys, np.int64))
    sided = place_sides(xy, ok, chain, closed, cells, lookups.by_surface, mixed, lookups.cell_points)
    # a sample moved onto one face has no chord bias of the 3 x 3 fit to undo
    return bend(xy, np.where(sided, np.nan, spread), closed), ok, sided


def tip_samples(xy, ok, sided, chain, closed, cells: LayerCells, lookups: PointLookups):
    """Step 4a': samples for the corner cells the chain steps past diagonally (removed as the
    paper removes corners, :func:`.boundary.remove_corners`) where the section turns inside
    them: their own crossing (:func:`_tip_crossing`) farther than TIP_GAP off the step's chord
    is inserted between the step's samples.

    A loop end a cell or so in radius (the teapot spout's lip, z 49.15 and 49.45, a ridge's
    crest ending) lies in such a cell, and the samples either side of it cut it short by
    most of a cell. Returns xy, ok, sided and chain with the samples added, and the samples
    added ((t, 2) grid units).
    """
    n = len(chain)
    none = np.zeros((0, 2))
    if n < 4 or lookups.cell_points is None:
        return xy, ok, sided, chain, none
    best = {}  # step -> (gap, corner, crossing): one sample a step, the farther of its two corners
    for i, corner in _tip_steps(xy, chain, closed, cells.width):
        p = _tip_crossing(corner, cells, lookups)
        gap = -1.0 if p is None else _segment_distance(p, xy[i], xy[(i + 1) % n])
        if gap > TIP_GAP and gap > best.get(i, (0.0,))[0]:
            best[i] = (gap, corner, p)
    found = [(i, corner, p) for i, (_, corner, p) in sorted(best.items())]
    if not found:
        return xy, ok, sided, chain, none
    at = np.array([i + 1 for i, _, _ in found])
    tips = np.array([p for _, _, p in found])
    xy = np.insert(xy, at, tips, axis=0)
    chain = np.insert(chain, at, [c for _, c, _ in found], axis=0)
    return xy, np.insert(ok, at, True), np.insert(sided, at, False), chain, tips


def _arc_marks(xy, marks, tips):
    """Marks with ARC at the samples of ``tips`` still in the chain (unmarked ones): a loop
    end a cell in radius turns past the fit's corner angle within a few samples, and its
    lines' crossing would stand far off the tip (teapot z 49.15, 0.3 mm)."""
    if not len(tips):
        return marks
    at = np.nonzero((xy[:, None, :] == tips[None, :, :]).all(axis=2).any(axis=1))[0]
    if not len(at):
        return marks
    marks = np.zeros(len(xy), np.int8) if marks is None else marks.copy()
    marks[at[marks[at] == Mark.NONE]] = Mark.ARC
    return marks


def _tip_steps(xy, chain, closed, width):
    """(i, corner cell) of the chain's diagonal steps i -> i + 1 where the samples turn back
    (by more than TIP_TURN degrees from i - 1 -> i to i + 1 -> i + 2: a loop's end), with the
    one corner cell of the step that the chain does not pass (cell keys y * ``width`` + x, as
    the grid's)."""
    n = len(chain)
    pick = _turns_back(np.ascontiguousarray(xy, np.float64), np.ascontiguousarray(chain, np.int64), TIP_COS)
    if not closed:
        pick[[0, n - 2, n - 1]] = False
    if not pick.any():
        return []
    nxt = np.roll(chain, -1, axis=0)
    keys = set((chain[:, 1] * width + chain[:, 0]).tolist())
    out = []
    for i in np.nonzero(pick)[0]:
        for corner in ((chain[i, 0], nxt[i, 1]), (nxt[i, 0], chain[i, 1])):
            # the chain passes it elsewhere (a thin band): not a removed corner
            if corner[1] * width + corner[0] not in keys:
                out.append((i, np.array(corner, np.int64)))
    return out


TIP_COS = float(np.cos(np.radians(TIP_TURN)))


@njit(cache=True)
def _turns_back(xy, chain, min_cos):
    """(n,) bool: the diagonal steps i -> i + 1 of a chain (cyclic) whose samples turn back,
    the cosine from i - 1 -> i to i + 1 -> i + 2 under ``min_cos``; operation for operation
    the whole-chain numpy form (rolls, norms), in one pass."""
    n = len(chain)
    pick = np.zeros(n, np.bool_)
    for i in range(n):
        j, k, h = (i + 1) % n, (i + 2) % n, (i - 1 if i > 0 else n - 1)
        if abs(chain[j, 0] - chain[i, 0]) != 1 or abs(chain[j, 1] - chain[i, 1]) != 1:
            continue
        bx, by = xy[i, 0] - xy[h, 0], xy[i, 1] - xy[h, 1]
        ax, ay = xy[k, 0] - xy[j, 0], xy[k, 1] - xy[j, 1]
        norms = np.sqrt(bx * bx + by * by) * np.sqrt(ax * ax + ay * ay)
        if norms < 1e-300:  # as np.maximum: a NaN stays one
            norms = 1e-300
        pick[i] = (bx * ax + by * ay) / norms < min_cos
    return pick


def _tip_crossing(cell, cells: LayerCells, lookups: PointLookups):
    """A corner cell's own crossing (grid units), or None: where the cell is BLACK from its
    own points and its box is nearly parallel to the plane (|n_xy| under HEIGHT_SLOPE, a
    crest's end), the height field's crossing (:func:`_height_place`)."""
    row = cells.rows(cell[None])[0]
    if row < 0 or not cells.first_black[row]:
        return None
    key = np.array([cell[1] * cells.width + cell[0]], np.int64)
    if refine(key, cells, lookups.moments)[3][0] >= HEIGHT_SLOPE:
        return None
    xy, ok = (cell + 0.5)[None].astype(float), np.zeros(1, bool)
    placed = _height_place(xy, ok, np.array([0]), cell[None], cells, lookups, one_face=True)
    return xy[0] if placed[0] else None


def _segment_distance(p, a, b):
    """Distance from point ``p`` to the segment a-b."""
    ab = b - a
    t = np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-300), 0.0, 1.0)
    return float(np.linalg.norm(p - (a + t * ab)))


def corner_marks(xy, chain, closed, cells: LayerCells, lookups: PointLookups, corner_angle):
    """Step 4c: fillets, steps and creases from the faces (:mod:`.corners`), and the marks
    (:class:`~pointslice.fitting.codes.Mark`) they leave for the fit."""
    marks = None
    if lookups.by_surface is not None and corner_angle:
        corners = find_corners(xy, closed, corner_angle)
        if len(corners):
            xy, chain, marks = round_fillets(xy, chain, closed, corners, cells, lookups.by_surface(), lookups.cell_points)
    if corner_angle:
        xy, chain, marks = square_steps(xy, chain, closed, marks, cells, lookups.by_surface, lookups.cell_points)
        if lookups.by_surface is not None:
            marks = mark_creases(xy, chain, closed, marks, cells, lookups.by_surface, corner_angle)
    return xy, chain, marks


def boundary_piece(members, cells: LayerCells, grid: Grid, lookups: PointLookups, corner_angle):
    """Step 4: one curve's BLACK cells (``members``, grid positions) to its ordered samples.

    The chain is ordered; a thin band may be a sliver under a ridge (:mod:`.flats`); otherwise
    the samples are placed, repaired (:func:`.repair.repair_chain`) and their corners marked.
    Returns the Piece (mm) and the sites of the spikes cut from it: (x, y, length, width), mm.
    """
    chain, closed = order_curve(members)
    marks, sites = None, []
    # a thin band may be a sliver under a ridge or crest (slicing/flats.py)
    sliver = None if lookups.cell_points is None else sliver_loop(chain, closed, members, cells, lookups.cell_points)
    if sliver is not None:
        (xy, chain, marks), closed = sliver, True
    elif lookups.moments is not None:
        xy, ok, sided = place_samples(chain[:, 1] * grid.width + chain[:, 0], chain, closed, cells, lookups)
        xy, ok, sided, chain, tips = tip_samples(xy, ok, sided, chain, closed, cells, lookups)
        xy, chain, cut = repair_chain(xy, chain, ok, closed, cells, sided)
        # the cut spikes' sites, from grid units to mm
        sites = [(*grid.to_mm(np.array([[x, y]]))[0], length * grid.eps, width * grid.eps) for x, y, length, width in cut]
        xy, chain, marks = corner_marks(xy, chain, closed, cells, lookups, corner_angle)
        marks = _arc_marks(xy, marks, tips)
    else:
        xy = chain + 0.5
    if sliver is None:  # a sliver's two crossings enclose its (thin) strip: a ring, not a fold
        xy, chain, marks, closed = unfold_flat(xy, chain, marks, closed)
    return Piece(grid.to_mm(xy), closed, marks, chain), sites


def slice_layer(points, z, index, grid: Grid, *, surface_ids=None, refine_mode="plane", tolerance, degree=3,
                corner_angle=40.0, close_gaps=0.0, times: StageTimes | None = None, debug=False):
    """Slice one slab of points.

    The steps: the cells coloured (:func:`classify_slab`), the BLACK cells separated into
    curves, the points' lookups (:func:`point_lookups`), each curve's samples placed, repaired
    and their corners marked (:func:`boundary_piece`), open ends extended to their faces, then
    the fit, with the gaps closed (:func:`_close_and_fit`) and the contours nested.

    Parameters
    ----------
    points : (n, 3) float64
        Points with z - eps <= z_p < z + eps.
    surface_ids : (n,) int, optional
        The surface each point lies on: where the points of several surfaces share a
        neighbourhood, the sub-cell placement fits each surface alone.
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
    slab = classify_slab(points, z, grid)
    cells = slab.cells
    black = cells.black_keys
    t1 = time.perf_counter()
    times.layers += t1 - t0
    if len(black) == 0:
        dbg = LayerDebug(grid, cells, np.zeros(0, int), (), (), ()) if debug else None
        return Layer(index, float(z), (), len(points)), dbg
    labels = separate(black, grid.width)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(labels))[:-1])
    t2 = time.perf_counter()
    times.curves += t2 - t1
    lookups = point_lookups(slab, surface_ids) if refine_mode == "plane" else PointLookups()
    t3 = time.perf_counter()
    traced = [boundary_piece(cells.xy(black[g]), cells, grid, lookups, corner_angle) for g in groups]
    times.boundary += time.perf_counter() - t3
    pieces = extend_ends([p for p, _ in traced], points, surface_ids, z, eps)
    contours, pieces, dropped, n_closed, gaps, bridges = _close_and_fit(
        pieces, eps, close_gaps, times, tolerance=tolerance, degree=degree, corner_angle=corner_angle)
    dbg = None
    if debug:
        chains, samples, closeds = [p.cells for p in pieces], [p.xy for p in pieces], [p.closed for p in pieces]
        dbg = LayerDebug(grid, cells, labels, tuple(chains), tuple(samples), tuple(closeds))
    # nesting here, in the workers, rather than serially at export
    n_spikes = sum(bool(s) for _, s in traced)
    spike_sites = tuple(site for _, sites in traced for site in sites)
    layer = Layer(index, float(z), tuple(contours), len(points), gaps, n_closed, dropped, n_spikes,
                  closed_gap_sites=bridges, spike_sites=spike_sites)
    return replace(layer, roles=tuple(roles(layer, polyline_tolerance(eps)))), dbg


def _height_place(xy, ok, which, chain, cells: LayerCells, lookups: PointLookups, one_face=False):
    """The samples ``which`` placed by :func:`.refine.height_crossings` where the surface is a
    height field over the cell's 3 x 3 box (in place: ``xy`` and ``ok``); a mask of those placed.

    ``one_face``: where one surface of several in the box crosses the plane there (points
    above and below), its points alone: a face just off the plane beside it (bearing.iges x1000
    z 31.35, a flat face 0.03 cells above a face 1 degree off the plane) bends the field by a
    fraction of a cell's height, which the field's gentle slope turns into a fraction of a cell
    in the plane. Not where no plane fitted: there the faces of a sliver (soapbox.stp z 15.35,
    a wall beside a face 20 degrees off the plane) are placed as before, all points together.
    """
    placed = np.zeros(len(xy), bool)
    if not len(which):
        return placed
    g, h, box = _box_points(which, chain, cells, lookups, one_face)
    centre = chain[which] + 0.5
    # up to the next cell where that one is BLACK too: a RED cell next to a BLUE one makes
    # both BLACK, and the chain may run through the one the surface does not cross
    # (hammer.iges z 192.15, a face 0.8 degrees off the plane: 0.9 cells off)
    shift, found = height_crossings(g - centre[box], h, np.searchsorted(box, np.arange(len(which) + 1)), reach=1.0)
    for j in np.nonzero(found & (np.abs(shift).max(axis=1) > 0.5 + CELL_MARGIN))[0]:
        found[j] = is_black(cells, centre[j] + shift[j], 0.0)
    xy[which[found]] = centre[found] + shift[found]
    ok[which[found]] = placed[which[found]] = True
    return placed


def _box_points(which, chain, cells: LayerCells, lookups: PointLookups, one_face):
    """The points of the 3 x 3 boxes of the samples ``which``, box after box: grid positions
    (n, 2), heights (n,) and each point's box (n,), ascending; ``one_face``: see
    :func:`_height_place`."""
    rows = cells.rows((chain[which][:, None, :] + OFFSETS).reshape(-1, 2))
    # how many points each box has: its cells' counts, the moments' first column
    size = np.where(rows >= 0, lookups.moments[np.maximum(rows, 0), COUNT], 0).reshape(-1, 9).sum(axis=1)
    box = np.repeat(np.arange(len(which)), size.astype(np.int64))
    g, h, sid = lookups.cell_points(rows)
    if one_face and sid is not None:
        keep = _crossing_surface(box, h, sid, len(which))
        box, g, h = box[keep], g[keep], h[keep]
    return g, h, box


def _crossing_surface(box, h, sid, m):
    """Mask of the points to fit: in each of ``m`` boxes (``box``: each point's) where one
    surface only has points above and below the plane, that surface's; elsewhere all."""
    sid = np.asarray(sid, np.int64)
    if not len(sid):
        return np.zeros(0, bool)
    span = sid.max() - sid.min() + 1
    pair, inv = np.unique(box * span + (sid - sid.min()), return_inverse=True)
    crossing = (np.bincount(inv, h >= 0, len(pair)) > 0) & (np.bincount(inv, h < 0, len(pair)) > 0)
    one = np.bincount(pair[crossing] // span, minlength=m) == 1
    return ~one[box] | crossing[inv]


def _fit_piece(piece: Piece, eps, **fit):
    """(Contour, Piece): a closed piece turned counter-clockwise, and its fitted B-spline."""
    if piece.closed and shoelace_area(piece.xy) < 0:
        piece = Piece(piece.xy[::-1], True, None if piece.marks is None else piece.marks[::-1], piece.cells[::-1])
    return fit_chain(piece.xy, piece.closed, hard_tolerance=eps, marks=piece.marks, **fit), piece


def _close_and_fit(pieces, eps, close_gaps, times: StageTimes, **fit):
    """Fit a layer's curves; drop open ones inside the material; join the open ones whose ends
    meet (within eps always, within ``close_gaps`` where asked, see :mod:`.gaps`).

    Returns
    -------
    contours : list of Contour
    pieces : list of Piece
        What was fitted, one per contour.
    dropped, closed_gaps : int
    gaps : tuple of (x, y, width)
        The open curves' true gaps (:func:`.gaps.true_gaps`).
    bridges : tuple of (x, y, width)
        Where the ``closed_gaps`` were bridged (:func:`.gaps.bridged`).
    """
    t0 = time.perf_counter()
    fitted = [_fit_piece(p, eps, **fit) for p in pieces]
    contours, pieces = [c for c, _ in fitted], [p for _, p in fitted]
    dropped = n_closed = 0
    bridges = ()
    if any(not c.closed for c in contours) and any(c.closed for c in contours):
        keep = _outside_material(contours, eps)
        dropped = len(contours) - int(keep.sum())
        contours, pieces = [c for c, k in zip(contours, keep) if k], [p for p, k in zip(pieces, keep) if k]
    if any(not c.closed for c in contours):
        same = SAME_SURFACE * eps  # faces this close are one surface at the printer's resolution
        joined, widths = join(pieces, max(same, close_gaps))
        if len(widths):
            n_closed = int((widths > same).sum())
            bridges = tuple(b for b in bridged(pieces, max(same, close_gaps)) if b[2] > same)
            known = {id(p): c for p, c in zip(pieces, contours)}
            refit = [(known[id(p)], p) if id(p) in known else _fit_piece(p, eps, **fit) for p in joined]
            contours, pieces = [c for c, _ in refit], [p for _, p in refit]
    gaps = true_gaps([contour_ends(c) for c in contours if not c.closed])
    times.fit += time.perf_counter() - t0
    return contours, pieces, dropped, n_closed, gaps, bridges


def _outside_material(contours, eps):
    """Mask of contours to keep: open ones lying wholly inside the material are dropped.

    Not a nearly closed one (its ends closer than NEARLY_CLOSED of its length): that is the
    wall of a hollow with a face missing (the inner wall of a neck), kept and reported with its
    gap, where a fin or a tube's end inside the material is an arc whose ends lie far apart.
    """
    keep = np.ones(len(contours), bool)
    try:
        region = layer_polygons(Layer(0, 0.0, tuple(contours)), polyline_tolerance(eps)).buffer(-eps)
        for i, c in enumerate(contours):
            if not c.closed and not region.is_empty:
                pts = c.sample(spacing=eps)
                length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
                nearly_closed = np.linalg.norm(pts[-1] - pts[0]) < NEARLY_CLOSED * length
                keep[i] = nearly_closed or not region.contains(shapely.LineString(pts))
    except shapely.errors.GEOSException:
        keep[:] = True  # no region to test against: every open curve stays, and is reported
    return keep


def warm_up():
    """Compile (or load from numba's cache) this module's kernel on a tiny chain."""
    _turns_back(np.zeros((4, 2)), np.zeros((4, 2), np.int64), TIP_COS)
    _on_grid(np.zeros((1, 3)), 0.0, 0.0, 0.0, 1.0, ON_PLANE)


__all__ = ["Contour", "slice_layer"]
