"""One layer, from its slab of points to fitted contours."""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..export.regions import layer_polygons, roles
from ..fitting import Contour, fit_chain
from ..fitting.bspline import find_corners
from .boundary import enclosed_area, order_curve, unfold_flat
from .cells import BLACK, LayerCells, classify, separate
from .corners import line_through, mark_creases, round_fillets, splice, square_steps
from .flats import sliver_loop
from .gaps import SAME_SURFACE, Piece, contour_ends, extend_ends, join, true_gaps
from .refine import _OFFSETS, CELL_MARGIN, _surface_moments, bend, cell_moments, height_crossing, refine

MAX_DROPPED_RUN = 8
#: samples closer than this (cells) but far apart along the chain: the chain folds back on itself
FOLD_RADIUS = 0.3
#: a folded stretch enclosing less than this area per sample (cells^2) is a zero-width spike
SPIKE_WIDTH = 0.25
#: |dz| below this (in cells) is on the plane
ON_PLANE = 1e-7
#: an open curve whose ends are closer than this share of its length is a loop with a gap
#: (the teapot's tube ends inside the body: 0.69 and more; a wall with a face missing: 0.01)
NEARLY_CLOSED = 0.1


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


def _spikes(xy, closed, min_sep=6):
    """Mask of samples on zero-width spikes of a chain: a dangling sheet (a fin outside the
    solid) traced out along one side and back along the other, the two passes refined onto
    the same surface. Cutting the spike leaves the solid's own contour.

    A stretch between two samples within FOLD_RADIUS of each other (more than ``min_sep``
    samples apart along the chain) is a spike when it encloses next to no area: where two
    bodies touch the chain also passes a point twice, but with a body on each side.
    """
    from scipy.spatial import cKDTree

    n = len(xy)
    pairs = cKDTree(xy).query_pairs(FOLD_RADIUS, output_type="ndarray")
    drop = np.zeros(n, bool)
    if not len(pairs):
        return drop
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    sep = j - i
    if closed:
        # the shorter way round is the spike's side
        wrap = sep > n - sep
        i = np.where(wrap, j, i)
        sep = np.where(wrap, n - sep, sep)
    ok = sep > min_sep
    # widest folds first: one stretch per spike, from its base
    for a, m in sorted(zip(i[ok], sep[ok]), key=lambda t: -t[1]):
        idx = np.arange(a, a + m + 1) % n
        if drop[idx].all():
            continue
        if abs(enclosed_area(xy[idx])) <= SPIKE_WIDTH * m:
            drop[idx] = True  # the base pair too: both lie on the sheet, off the solid
    return drop


def _is_black(cells: LayerCells, x, margin=0.1):
    """Whether a BLACK cell holds the point ``x`` (grid units), or lies within ``margin`` of it."""
    corners = np.floor(x + np.array([[-margin, -margin], [margin, -margin], [-margin, margin], [margin, margin]]))
    found = cells.rows(corners)
    return bool(np.any((found >= 0) & (cells.colour[np.maximum(found, 0)] == BLACK)))


#: samples either side of a dropped run fitted as parabolas, where that many are refined
CURVED_SIDE = 6
#: cells: a crossing this close to a BLACK cell is a crease's (an acute tip's last cell holds
#: too few points above the plane to be BLACK: screw.step's top layer)
TIP_MARGIN = 0.6


def _curves_cross(before, after, x, iterations=8):
    """Where the parabolas through the samples ``before`` and ``after`` a run cross, found by
    Newton steps from the crossing ``x`` of their lines; ``x`` where the steps fail."""
    fits = []
    for pts in (before, after):
        c, d, _ = line_through(pts)
        nrm = np.array([-d[1], d[0]])
        fits.append((c, d, nrm, np.polyfit((pts - c) @ d, (pts - c) @ nrm, 2)))
    s = np.array([(x - c) @ d for c, d, _, _ in fits])
    for _ in range(iterations):
        at, jac = [], []
        for (c, d, nrm, coef), si in zip(fits, s):
            at.append(c + si * d + np.polyval(coef, si) * nrm)
            jac.append(d + np.polyval(np.polyder(coef), si) * nrm)
        mat = np.column_stack([jac[0], -jac[1]])
        if abs(np.linalg.det(mat)) < 0.2:
            return x
        step = np.linalg.solve(mat, at[1] - at[0])
        s = s + step
        if np.abs(step).max() < 1e-9:
            break
    point = fits[0][0] + s[0] * fits[0][1] + np.polyval(fits[0][3], s[0]) * fits[0][2]
    return point if np.linalg.norm(point - x) < 1.0 else x


def _bridge(xy, chain, drop, closed, cells: LayerCells, side=4):
    """Remove the short runs ``drop`` of unrefined samples; where the refined samples on either
    side lie on two lines that cross within the run's cells (a crease, or two surfaces passing
    through each other), put that crossing in the run's place instead of nothing.

    A crease's crossing lies in a BLACK cell (both faces pass through it); where the lines
    cross outside one, the run is a smooth turn the plane fits missed (a surface nearly
    parallel to the plane), and a crossing there would make a false corner.

    xy is in grid units (cells), so the tests below are in cells.
    """
    n = len(xy)
    if closed and drop[0] and drop[-1] and not drop.all():
        # a run wrapping around the chain's start (screw.step's top layer, a cap's tip):
        # start the loop on a kept sample instead, so that every run gets its crossing
        shift = int(np.argmin(drop))
        xy, chain, drop = np.roll(xy, -shift, 0), np.roll(chain, -shift, 0), np.roll(drop, -shift)
    keep = ~drop
    extra = {}  # index of the first sample of a run -> the crease point replacing the run
    edges = np.diff(np.r_[0, drop.astype(np.int8), 0])
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    for a, b in zip(starts, ends):
        idx_before = np.arange(a - side, a)
        idx_after = np.arange(b, b + side)
        if not closed and (idx_before.min() < 0 or idx_after.max() >= n):
            continue
        idx_before, idx_after = idx_before % n, idx_after % n
        if drop[idx_before].any() or drop[idx_after].any():
            continue
        (p1, d1, r1), (p2, d2, r2) = line_through(xy[idx_before]), line_through(xy[idx_after])
        mat = np.column_stack([d1, -d2])
        if abs(np.linalg.det(mat)) < 0.2 or max(r1, r2) > 0.1:
            continue
        t, _ = np.linalg.solve(mat, p2 - p1)
        x = p1 + t * d1
        # a curved side (a cap's arc meeting a slot's wall at an acute tip) bends away from its
        # line: the two sides' parabolas cross where the tip is
        # (not the sample next to the run: its box holds the other side's points too)
        far_before, far_after = np.arange(a - 1 - CURVED_SIDE, a - 1), np.arange(b + 1, b + 1 + CURVED_SIDE)
        if closed or (far_before.min() >= 0 and far_after.max() < n):
            far_before, far_after = far_before % n, far_after % n
            if not drop[far_before].any() and not drop[far_after].any():
                x = _curves_cross(xy[far_before], xy[far_after], x)
        run = chain[np.arange(a, b) % n] + 0.5
        if np.all(x >= run.min(axis=0) - 1.0 - TIP_MARGIN) and np.all(x <= run.max(axis=0) + 1.0 + TIP_MARGIN) \
                and _is_black(cells, x, TIP_MARGIN):
            extra[a] = x
    if not extra:
        return xy[keep], chain[keep]
    runs = [(a, [], [x], [0]) for a, x in extra.items()] + [(0, np.nonzero(drop)[0], [], [])]
    out_xy, out_chain, _ = splice(xy, chain, np.zeros(n, np.int8), runs)
    return out_xy, out_chain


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


def slice_layer(points, z, index, grid: Grid, *, surface_ids=None, refine_mode="plane", tolerance, degree=3,
                corner_angle=40.0, close_gaps=0.0, times: StageTimes | None = None, debug=False):
    """Slice one slab of points.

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
    labels = separate(black, grid.width)
    order = np.argsort(labels, kind="stable")
    groups = np.split(order, np.cumsum(np.bincount(labels))[:-1])
    t2 = time.perf_counter()
    times.curves += t2 - t1
    moments = by_surface = cell_points = None
    if refine_mode == "plane":
        lx, ly = gx - ix - 0.5, gy - iy - 0.5
        moments = cell_moments(cells, lx, ly, dz)
        # the points by cell, for the few samples that need more than the moments
        by_cell = functools.cache(lambda: _by_cell(cells.point_cell, len(cells.keys)))

        def cell_points(rows):
            order, start = by_cell()
            idx = np.concatenate([order[start[i] : start[i + 1]] for i in rows if i >= 0] or [np.zeros(0, np.int64)])
            sid = None if surface_ids is None else np.asarray(surface_ids)[idx]
            return np.c_[gx[idx], gy[idx]], dz[idx], sid

        if surface_ids is not None:
            f = np.ascontiguousarray
            # computed once, and only if some chain needs it
            by_surface = functools.cache(lambda: _surface_moments(
                f(cells.point_cell, np.int64), f(surface_ids, np.int64), f(lx), f(ly), f(dz), len(cells.keys)))
    pieces, chains, samples, closeds = [], [], [], []
    tb = 0.0
    n_spikes = 0
    for g in groups:
        ta = time.perf_counter()
        chain, closed = order_curve(cells.xy(black[g]))
        marks = None
        keys = chain[:, 1] * grid.width + chain[:, 0]
        # a thin band may be a sliver under a ridge or crest (slicing/flats.py)
        sliver = None if cell_points is None else sliver_loop(chain, closed, cells.xy(black[g]), cells, cell_points)
        if sliver is not None:
            (xy, chain, marks), closed = sliver, True
        elif moments is not None:
            xy, ok, spread = refine(keys, cells, moments, by_surface)
            if not ok.all():
                _height_fallback(xy, ok, chain, cells, cell_points)
            xy = bend(xy, spread, closed)
            # a spike turns back on itself at its tip: samples 3 either side within a cell
            # (about 5 cells apart on any other curve, 4 at a right-angled corner)
            if closed and len(xy) > 16 and (np.linalg.norm(np.roll(xy, -3, 0) - np.roll(xy, 3, 0), axis=1) < 1.0).any():
                spike = _spikes(xy, closed)
                if spike.any() and (~spike).sum() >= 8:
                    xy, chain, ok = xy[~spike], chain[~spike], ok[~spike]
                    n_spikes += 1
            # where the plane fit failed at a crease the cell centre is half a cell off: drop
            # it when it is one of a few between refined neighbours (a long run of failures,
            # as on a nearly flat surface, keeps its centres: dropping it would leave a gap)
            drop = _short_runs(~ok, closed, MAX_DROPPED_RUN)
            if drop.any() and (~drop).sum() >= 8:
                xy, chain = _bridge(xy, chain, drop, closed, cells)
            if by_surface is not None and corner_angle:
                corners = find_corners(xy, closed, corner_angle)
                if len(corners):
                    xy, chain, marks = round_fillets(xy, chain, closed, corners, cells, by_surface(), cell_points)
            if corner_angle:
                xy, chain, marks = square_steps(xy, chain, closed, marks, cells, by_surface, cell_points)
                if by_surface is not None:
                    marks = mark_creases(xy, chain, closed, marks, cells, by_surface, corner_angle)
        else:
            xy = chain + 0.5
        if sliver is None:  # a sliver's two crossings enclose its (thin) strip: a ring, not a fold
            xy, chain, marks, closed = unfold_flat(xy, chain, marks, closed)
        pieces.append(Piece(grid.to_mm(xy), closed, marks, chain))
        tb += time.perf_counter() - ta
    times.boundary += tb
    pieces = extend_ends(pieces, points, surface_ids, z, eps)
    contours, pieces, dropped, n_closed, gaps = _close_and_fit(pieces, eps, close_gaps, times, tolerance=tolerance,
                                                               degree=degree, corner_angle=corner_angle)
    if debug:
        chains, samples, closeds = [p.cells for p in pieces], [p.xy for p in pieces], [p.closed for p in pieces]
    dbg = LayerDebug(grid, cells, labels, tuple(chains), tuple(samples), tuple(closeds)) if debug else None
    # nesting here, in the workers, rather than serially at export
    layer = Layer(index, float(z), tuple(contours), len(points), gaps, n_closed, dropped, n_spikes)
    return replace(layer, roles=tuple(roles(layer, eps / 20))), dbg


def _height_fallback(xy, ok, chain, cells: LayerCells, cell_points):
    """Samples the plane fits left at their cell centres, placed by :func:`height_crossing`
    where the surface is a height field over the cell's 3 x 3 box (in place)."""
    for k in np.nonzero(~ok)[0]:
        g, h, _ = cell_points(cells.rows(chain[k] + _OFFSETS))
        centre = chain[k] + 0.5
        # up to the next cell where that one is BLACK too: a RED cell next to a BLUE one makes
        # both BLACK, and the chain may run through the one the surface does not cross
        # (hammer.iges z 192.15, a face 0.8 degrees off the plane: 0.9 cells off)
        shift = height_crossing(g - centre, h, reach=1.0)
        if shift is not None and np.abs(shift).max() > 0.5 + CELL_MARGIN and not _is_black(cells, centre + shift, 0.0):
            shift = None
        if shift is not None:
            xy[k] = centre + shift
            ok[k] = True


def _by_cell(point_cell, m):
    """Points grouped by cell: (order, start), cell i's points are order[start[i]:start[i + 1]]."""
    order = np.argsort(point_cell, kind="stable")
    return order, np.searchsorted(point_cell[order], np.arange(m + 1))


def _fit_piece(piece: Piece, eps, **fit):
    """(Contour, Piece): a closed piece turned counter-clockwise, and its fitted B-spline."""
    if piece.closed and enclosed_area(piece.xy) < 0:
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
    """
    t0 = time.perf_counter()
    fitted = [_fit_piece(p, eps, **fit) for p in pieces]
    contours, pieces = [c for c, _ in fitted], [p for _, p in fitted]
    dropped = n_closed = 0
    if any(not c.closed for c in contours) and any(c.closed for c in contours):
        keep = _outside_material(contours, eps)
        dropped = len(contours) - int(keep.sum())
        contours, pieces = [c for c, k in zip(contours, keep) if k], [p for p, k in zip(pieces, keep) if k]
    if any(not c.closed for c in contours):
        same = SAME_SURFACE * eps  # faces this close are one surface at the printer's resolution
        joined, widths = join(pieces, max(same, close_gaps))
        if len(widths):
            n_closed = int((widths > same).sum())
            known = {id(p): c for p, c in zip(pieces, contours)}
            refit = [(known[id(p)], p) if id(p) in known else _fit_piece(p, eps, **fit) for p in joined]
            contours, pieces = [c for c, _ in refit], [p for _, p in refit]
    gaps = true_gaps([contour_ends(c) for c in contours if not c.closed])
    times.fit += time.perf_counter() - t0
    return contours, pieces, dropped, n_closed, gaps


def _outside_material(contours, eps):
    """Mask of contours to keep: open ones lying wholly inside the material are dropped.

    Not a nearly closed one (its ends closer than NEARLY_CLOSED of its length): that is the
    wall of a hollow with a face missing (the inner wall of a neck), kept and reported with its
    gap, where a fin or a tube's end inside the material is an arc whose ends lie far apart.
    """
    import shapely

    keep = np.ones(len(contours), bool)
    try:
        region = layer_polygons(Layer(0, 0.0, tuple(contours)), eps / 20).buffer(-eps)
        for i, c in enumerate(contours):
            if not c.closed and not region.is_empty:
                pts = c.sample(spacing=eps)
                length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
                nearly_closed = np.linalg.norm(pts[-1] - pts[0]) < NEARLY_CLOSED * length
                keep[i] = nearly_closed or not region.contains(shapely.LineString(pts))
    except shapely.errors.GEOSException:
        keep[:] = True  # no region to test against: every open curve stays, and is reported
    return keep


__all__ = ["Contour", "Grid", "Layer", "LayerDebug", "StageTimes", "slice_layer"]
