"""Two figures per layer against an exact reference: the curve and the region distance.

- Curve distance: the Hausdorff distance between the candidate's outline (every contour, open
  or closed) and the reference outline (the boundary of the exact region, and any open sheet
  edge outside it), both ways.
- Region distance: for each point of the symmetric difference of the two regions, its
  distance to the other region; the maximum. A sliver narrower than eps between two touching
  bodies, which the candidate leaves open or the reference fills, counts for its width, not
  for the distance to the nearest outline across the body.

Both are measured at points every ``step`` (and, for the region, on a grid inside each piece
of the difference) against the other side: a k-d tree over points every ``step / 4`` (which
overestimates a distance by at most ``step / 8``) picks the farthest, whose distances are then
taken exactly to the other geometry's segments (shapely); the maximum is within ``step / 8``.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy.spatial import cKDTree

#: The sampled distances overestimate by at most half the target spacing (``step`` times
#: this), and so does their maximum: the ``EXACT_TOP`` largest are then measured exactly to the
#: segments, which leaves the maximum low by at most that much.
TARGET_SPACING = 0.25
EXACT_TOP = 64
#: Grid points inside a piece of the region difference, at most.
GRID_POINTS = 20000


def densify(points, step):
    """Points along a polyline so that no segment is longer than ``step`` ((k, 2) float64)."""
    points = np.asarray(points, float)
    if len(points) < 2:
        return points
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    n = np.maximum(1, np.ceil(seg / step).astype(np.int64))
    start = np.repeat(np.arange(len(seg)), n)
    t = ((np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n))[:, None]
    return np.vstack([points[start] * (1 - t) + points[start + 1] * t, points[-1:]])


def _farthest(query, target_lines, step):
    """Max over ``query`` points of the distance to the polylines ``target_lines``."""
    return _farthest_at(query, target_lines, step)[0]


def _farthest_at(query, target_lines, step):
    """(distance, point): the largest distance of a ``query`` point to the polylines
    ``target_lines``, and that point ((2,) float64, None where there are none)."""
    if not len(query):
        return 0.0, None
    targets = [t for t in target_lines if len(t)]
    if not targets:
        return float("inf"), None
    tree = cKDTree(np.vstack([densify(t, TARGET_SPACING * step) for t in targets]))
    coarse = tree.query(query)[0]
    pick = np.argsort(coarse)[::-1][:EXACT_TOP]
    geom = shapely.MultiLineString([t for t in targets if len(t) > 1]) if any(len(t) > 1 for t in targets) \
        else shapely.MultiPoint(np.vstack(targets))
    exact = shapely.distance(shapely.points(query[pick]), geom)
    k = int(np.argmax(exact))
    return float(exact[k]), np.asarray(query[pick[k]], float)


def curve_distance(candidate_lines, reference_lines, step):
    """Hausdorff distance between two sets of polylines, both ways (mm).

    Returns
    -------
    to_reference, to_candidate : float
        From candidate points to the reference, and from reference points to the candidate;
        0 where both are empty, inf where only one is.
    """
    (a, _), (b, _) = curve_distance_at(candidate_lines, reference_lines, step)
    return a, b


def curve_distance_at(candidate_lines, reference_lines, step):
    """:func:`curve_distance` with where each is reached: ((to_reference, point on the
    candidate), (to_candidate, point on the reference)), a point None where there is none."""
    cand = [np.asarray(c, float) for c in candidate_lines if len(c)]
    ref = [np.asarray(r, float) for r in reference_lines if len(r)]
    if not cand and not ref:
        return (0.0, None), (0.0, None)
    if not cand or not ref:
        return (float("inf"), None), (float("inf"), None)
    qc = np.vstack([densify(c, step) for c in cand])
    qr = np.vstack([densify(r, step) for r in ref])
    return _farthest_at(qc, ref, step), _farthest_at(qr, cand, step)


def _rings(region):
    out = []
    for g in shapely.get_parts(region):
        if g.geom_type == "Polygon" and not g.is_empty:
            out += [np.asarray(r.coords) for r in (g.exterior, *g.interiors)]
    return out


def _inside_points(piece, step):
    """Grid points inside a polygon, about ``GRID_POINTS`` at most, never finer than ``step``.

    None for a piece narrower than ``step`` on average (2 area / perimeter): there every
    point is within about half that width of its boundary samples, and the distance is
    1-Lipschitz.
    """
    if 2 * piece.area < step * piece.length:
        return np.zeros((0, 2))
    x0, y0, x1, y1 = piece.bounds
    h = max(step, np.sqrt(piece.area / GRID_POINTS), np.sqrt((x1 - x0) * (y1 - y0) / (20 * GRID_POINTS)))
    gx, gy = np.meshgrid(np.arange(x0 + h / 2, x1, h), np.arange(y0 + h / 2, y1, h))
    gx, gy = gx.ravel(), gy.ravel()
    shapely.prepare(piece)
    keep = shapely.contains_xy(piece, gx, gy)
    return np.column_stack([gx[keep], gy[keep]])


def one_way_region_distance(a, b, step):
    """Max over points of ``a`` outside ``b`` of their distance to ``b`` (mm; 0 if none)."""
    diff = shapely.make_valid(a.difference(b)) if not b.is_empty else a
    pieces = [g for g in shapely.get_parts(diff) if g.geom_type == "Polygon" and g.area > 0]
    if not pieces:
        return 0.0
    if b.is_empty:
        return float("inf")
    query = [densify(r, step) for p in pieces for r in _rings(p)]
    query += [_inside_points(p, step) for p in pieces]
    query = np.vstack([q for q in query if len(q)])
    return _farthest(query, _rings(b), step)


def region_distance(candidate, reference, step):
    """Both ways: (candidate material outside the reference, reference material the candidate
    misses), each the largest distance to the other region, mm."""
    return one_way_region_distance(candidate, reference, step), one_way_region_distance(reference, candidate, step)
