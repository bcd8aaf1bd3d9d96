"""Layers of assemblies: the union of each body's own section.

The boundary trace keeps, of each 8-connected curve of BLACK cells, the cells facing the
outside (the paper's 4-connected flood fill from outside). Where the walls of several bodies
touch, a chamber they enclose is bounded by one curve together with the outer walls, so it is
never reached from outside and would be printed as material. Sliced body by body, each body's
outline is right (its own holes included); the layer is then the union of the bodies' regions
(positive winding), whose rings become the contours. Walls where two bodies touch lie inside
the union and vanish; the chamber they enclose is a hole.

Only bodies that come near another on a layer are sliced apart. The others, and the bodies
that give open curves on the layer (an open shell, a defect: they have no region of their
own), are sliced together as a model of one body would be; their closed contours join the
union, their open ones are kept unless they lie in its material. A layer with no two bodies
near each other is sliced as before.
"""

from __future__ import annotations

import functools
import time
from dataclasses import replace

import numpy as np
import shapely

from ..fitting import fit_chain
from ..planar import shoelace_area
from ..tol import polyline_tolerance, tol
from .gaps import contour_ends, true_gaps
from .layer import slice_layer
from .nesting import layer_polygons, polyline, roles
from .output import Layer
from .repair import short_runs

NEAR = tol.bodies.near
SAME_RING = tol.bodies.same_ring
CLOSE = tol.bodies.close
OPEN = tol.bodies.open
SPACING = tol.bodies.spacing
JUNCTION = tol.bodies.junction
BRIDGE = tol.bodies.bridge
MITRE_LIMIT = tol.bodies.mitre_limit


def body_index(model):
    """(n + 1,) int64: the body of each of the model's n surfaces, and -1 for the points of
    mesh triangles and clouds (surface id n); None where there are fewer than two bodies.

    Surfaces of body -1 (open shells, loose faces) are no body of their own: they are sliced
    together, with the bodies that come near no other.
    """
    bodies = np.array([s.body for s in model.surfaces] + [-1], np.int64)
    return bodies if len(np.unique(bodies[bodies >= 0])) > 1 else None


def slice_bodies(points, z, index, grid, *, surface_ids=None, bodies=None, debug=False, **options):
    """:func:`slice_layer`, body by body where the slab holds points of several bodies.

    Parameters
    ----------
    points : (n, 3) float64
    z, index, grid :
        As for :func:`slice_layer`.
    surface_ids : (n,) int
        The surface of each point.
    bodies : (s + 1,) int64 or None
        :func:`body_index` of the model; None slices the slab as one.
    debug : bool
        The cell pictures are those of the whole slab.
    **options :
        The other keywords of :func:`slice_layer` (``tolerance`` and ``corner_angle`` among them).

    Returns
    -------
    Layer, LayerDebug or None
    """
    whole = functools.partial(slice_layer, points, z, index, grid, surface_ids=surface_ids, debug=debug, **options)
    if bodies is None or surface_ids is None or not len(points):
        return whole()
    ids = np.asarray(surface_ids)
    body = bodies[ids]
    present, near = _neighbours(points, body, NEAR * grid.eps)
    if not near.any():
        return whole()  # no two bodies share a cell's neighbourhood: sliced as one, as before
    parts, rest = [], ~np.isin(body, present[near])
    for b in present[near]:
        m = body == b
        layer, _ = slice_layer(points[m], z, index, grid, surface_ids=ids[m], **options)
        if any(not c.closed for c in layer.contours):
            rest |= m  # no region of its own: sliced with the bodies on their own, below
        elif layer.contours:
            parts.append(layer)
    if rest.all():
        return whole()
    if rest.any():
        parts.append(slice_layer(points[rest], z, index, grid, surface_ids=ids[rest], **options)[0])
    from shapely.errors import GEOSException

    t0 = time.perf_counter()
    try:
        layer = union_layer(parts, index, z, len(points), grid.eps, options["tolerance"],
                            options.get("degree", 3), options.get("corner_angle", 40.0))
    except GEOSException:
        return whole()  # an overlay GEOS cannot do: the layer as one body, as before
    if options.get("times") is not None:
        options["times"].boundary += time.perf_counter() - t0
    dbg = slice_layer(points, z, index, grid, surface_ids=surface_ids, debug=True, **options)[1] if debug else None
    return layer, dbg


def _neighbours(points, body, reach):
    """The bodies in a slab, and which of them come within ``reach`` of another (their points'
    bounding boxes in x and y, grown by ``reach``, overlap). Loose faces (body -1) are no body:
    never near, and nothing is near them.

    Returns
    -------
    present : (k,) int64
    near : (k,) bool
    """
    order = np.argsort(body, kind="stable")
    sorted_body = body[order]
    starts = np.r_[0, np.nonzero(np.diff(sorted_body))[0] + 1]
    xy = points[order, :2]
    lo, hi = np.minimum.reduceat(xy, starts), np.maximum.reduceat(xy, starts)
    present = sorted_body[starts]
    overlap = np.all((lo[:, None] <= hi[None] + reach) & (lo[None] <= hi[:, None] + reach), axis=2)
    overlap &= (present >= 0)[:, None] & (present >= 0)[None]
    return present, overlap.sum(axis=1) > 1


def union_layer(parts, index, z, n_points, eps, tolerance, degree=3, corner_angle=40.0):
    """One layer from the layers of its bodies: the union of their regions.

    A ring of the union that is a body's own contour (within SAME_RING eps both ways) keeps
    that contour as it was fitted; the others (rings made of pieces of several bodies'
    contours) are fitted again from samples along them. Open contours are kept unless they lie
    inside the union's material.

    Parameters
    ----------
    parts : list of Layer
        One per body (or group of bodies), sliced on the same plane.
    index, z, n_points :
        Of the layer made.
    eps, tolerance : float
        Cell size and fit tolerance, mm.
    degree : int
    corner_angle : float
        Degrees.

    Returns
    -------
    Layer
    """
    tol = polyline_tolerance(eps)
    regions = [_polygonal(layer_polygons(p, tol)) for p in parts]
    union = shapely.union_all(regions)
    # touching walls, each within the fit tolerance of the true face, leave slits and notches
    # between the bodies: close them; mitred offsets keep the corners sharp
    mitre = {"join_style": "mitre", "mitre_limit": MITRE_LIMIT}
    union = union.buffer(CLOSE * eps, **mitre).buffer(-CLOSE * eps, **mitre)
    union = union.buffer(-OPEN * eps, **mitre).buffer(OPEN * eps, **mitre)
    union = shapely.make_valid(union)
    own = [(c, polyline(c, tol)) for p in parts for c in p.contours if c.closed]
    own = [(c, shapely.LinearRing(xy)) for c, xy in own if len(xy) >= 3]
    junction = None
    contours = []
    for ring in _rings(union, eps**2):
        match = [c for c, r in own if _same_ring(r, ring, SAME_RING * eps)]
        if match:
            contours.append(match[0])
            continue
        junction = _junctions(regions, JUNCTION * eps) if junction is None else junction
        contours.append(_refit(np.asarray(ring.coords)[:-1], junction, eps, tolerance, degree, corner_angle))
    inner = union.buffer(-eps)
    kept_open = [c for p in parts for c in p.contours if not c.closed
                 and (inner.is_empty or not inner.contains(shapely.LineString(c.sample(spacing=eps))))]
    dropped = sum(p.dropped for p in parts) + sum(not c.closed for p in parts for c in p.contours) - len(kept_open)
    contours += kept_open
    layer = Layer(index, float(z), tuple(contours), n_points, true_gaps([contour_ends(c) for c in kept_open]),
                  sum(p.closed_gaps for p in parts), dropped, sum(p.spikes for p in parts),
                  closed_gap_sites=sum((p.closed_gap_sites for p in parts), ()),
                  spike_sites=sum((p.spike_sites for p in parts), ()))
    return replace(layer, roles=tuple(roles(layer, tol)))


def _polygonal(region):
    """A valid (Multi)Polygon of a region (what make_valid leaves of lines and points is
    dropped: an overlay of mixed dimensions fails)."""
    parts = shapely.get_parts(shapely.make_valid(region))
    return shapely.union_all([g for g in parts if isinstance(g, (shapely.Polygon, shapely.MultiPolygon))])


def _rings(region, min_area):
    """The exterior and interior rings of a (Multi)Polygon or collection, largest first,
    leaving out those enclosing less than ``min_area`` (below the cells' resolution)."""
    polys = [g for g in shapely.get_parts(region) if isinstance(g, shapely.Polygon) and not g.is_empty]
    rings = [(shapely.Polygon(r).area, r) for p in polys for r in (p.exterior, *p.interiors)]
    return [r for a, r in sorted(rings, key=lambda t: -t[0]) if a >= min_area]


def _same_ring(a, b, tol):
    """Whether two rings lie within ``tol`` of each other both ways (to within tol / 4)."""
    from scipy.spatial import cKDTree

    if np.max(np.abs(np.subtract(a.bounds, b.bounds))) > tol:
        return False
    if abs(shapely.Polygon(a).area - shapely.Polygon(b).area) > tol * max(a.length, b.length):
        return False
    pa, pb = (shapely.get_coordinates(shapely.segmentize(r, tol / 2)) for r in (a, b))
    return max(cKDTree(pb).query(pa, distance_upper_bound=2 * tol)[0].max(),
               cKDTree(pa).query(pb, distance_upper_bound=2 * tol)[0].max()) <= tol


def _junctions(regions, reach):
    """Where the outlines of two bodies come within ``2 reach`` of each other (a polygon)."""
    # a coarse round end will do: this only says where the junctions are
    bands = shapely.buffer(np.array([shapely.boundary(r) for r in regions]), reach, quad_segs=2)
    i, j = shapely.STRtree(bands).query(bands, predicate="intersects")
    pair = i < j
    return shapely.union_all(shapely.intersection(bands[i[pair]], bands[j[pair]]))


def _refit(xy, junction, eps, tolerance, degree, corner_angle):
    """A closed contour fitted to a ring of the union.

    The ring (k, 2), mm, without its closing point, is sampled every SPACING eps,
    counter-clockwise like every closed contour of a layer, through its vertices where it
    turns by more than ``corner_angle`` (the body contours' corners, and where two of them
    cross); the fit finds the corners among the samples and sharpens them. Short runs of
    samples in a ``junction`` are left out (see BRIDGE).
    """
    if shoelace_area(xy) < 0:
        xy = xy[::-1]
    d_in = xy - np.roll(xy, 1, axis=0)
    d_out = np.roll(xy, -1, axis=0) - xy
    cos = np.einsum("ij,ij->i", d_in, d_out) / np.maximum(
        np.linalg.norm(d_in, axis=1) * np.linalg.norm(d_out, axis=1), 1e-300)
    samples = _resample(xy, cos < np.cos(np.radians(corner_angle or 180.0)), SPACING * eps)
    inside = shapely.contains_xy(junction, samples[:, 0], samples[:, 1])
    drop = short_runs(inside, True, int(BRIDGE / SPACING))
    if (~drop).sum() >= 8:
        samples = samples[~drop]
    return fit_chain(samples, True, tolerance, degree, hard_tolerance=eps, corner_angle=corner_angle)


def _resample(xy, keep, spacing):
    """(m, 2) float64: samples about ``spacing`` apart along a closed polyline (k, 2), through
    its vertices ``keep`` (k,) bool."""
    closed = np.vstack([xy, xy[:1]])
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(closed, axis=0), axis=1))]
    total = s[-1]
    stops = s[:-1][keep]
    stops = np.r_[stops, total + stops[:1]] if len(stops) else np.array([0.0, total])
    counts = np.maximum(np.ceil(np.diff(stops) / spacing).astype(np.int64), 1)
    piece = np.repeat(np.arange(len(counts)), counts)
    frac = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) / counts[piece]
    t = (stops[piece] + frac * np.diff(stops)[piece]) % total
    return np.column_stack([np.interp(t, s, closed[:, 0]), np.interp(t, s, closed[:, 1])])


__all__ = ["body_index", "slice_bodies", "union_layer"]
