"""FDM tool paths of a layer's region: perimeters (polygon offsets), solid skins, rectilinear
infill, and the order the nozzle visits them in."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numba import njit


class Kind:
    """The ``;TYPE:`` names PrusaSlicer's G-code viewer knows."""

    EXTERNAL = "External perimeter"
    PERIMETER = "Perimeter"
    SOLID = "Solid infill"
    TOP = "Top solid infill"
    SPARSE = "Internal infill"


@dataclass(frozen=True, eq=False)
class ToolPath:
    """One extruded path.

    Attributes
    ----------
    points : (k, 2) float64
        Open paths as drawn; closed loops without the repeated first point.
    kind : str
        One of :class:`Kind`.
    closed : bool
    """

    points: np.ndarray
    kind: str
    closed: bool


def rings_of(geom):
    """Exterior and interior rings of a (multi)polygon as (k, 2) arrays, exteriors first."""
    out = []
    for poly in getattr(geom, "geoms", [geom]):
        if poly.is_empty:
            continue
        if not isinstance(poly, shapely.Polygon):
            out.extend(rings_of(poly) if hasattr(poly, "geoms") else [])
            continue
        out.append(np.asarray(poly.exterior.coords))
        out.extend(np.asarray(r.coords) for r in poly.interiors)
    return out


def polygons_only(geom):
    """The polygonal part of a shapely result (a difference can leave lines and points)."""
    parts = [g for g in shapely.get_parts(geom) if isinstance(g, shapely.Polygon) and not g.is_empty]
    if not parts:
        return shapely.MultiPolygon()
    return parts[0] if len(parts) == 1 else shapely.MultiPolygon(parts)


def ramp(counts):
    """0, 1, ..., counts[0] - 1, 0, 1, ..., counts[1] - 1, ...: each row's place in its run."""
    counts = np.asarray(counts, np.int64)
    return np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)


def _no_lines():
    return np.zeros((0, 2)), np.zeros(1, np.int64)


def infill_lines(region, spacing, angle):
    """Rectilinear infill segments clipped to a region, at ``angle`` degrees, in serpentine
    order (every other one reversed, so the head does not fly back each time).

    Returns
    -------
    points : (N, 2) float64
        The segments' points, one after the other.
    offsets : (n + 1,) int64
        Segment ``k`` is ``points[offsets[k]:offsets[k + 1]]`` (a ragged array: the 29k
        segments of a teapot as one array, not one each).
    """
    if region.is_empty:
        return _no_lines()
    rot = shapely.affinity.rotate(region, -angle, origin=(0, 0))
    if not rot.is_valid:
        # a near-zero-width sliver that was valid can cross itself once rotated; an invalid
        # polygon makes GEOS clip lines wrongly (whole chords outside the region)
        rot = shapely.make_valid(rot)
    x0, y0, x1, y1 = rot.bounds
    ys = np.arange(np.floor(y0 / spacing) * spacing, y1 + spacing, spacing)
    # the chords made as one array (the same lines as one LineString each, 3x faster)
    ends = np.empty((len(ys), 2, 2))
    ends[:, 0, 0], ends[:, 1, 0], ends[:, :, 1] = x0 - 1, x1 + 1, ys[:, None]
    lines = shapely.multilinestrings(shapely.linestrings(ends))
    parts = shapely.get_parts(shapely.affinity.rotate(rot.intersection(lines), angle, origin=(0, 0)))
    # the line strings (a linear ring is one too), not the points where a chord touches
    parts = parts[np.isin(shapely.get_type_id(parts), (1, 2)) & ~shapely.is_empty(parts)]
    if not len(parts):
        return _no_lines()
    # every segment must lie in the region: a last guard against overlay trouble
    guard = region.buffer(1e-4)
    shapely.prepare(guard)  # many segments against one polygon
    parts = parts[shapely.covers(guard, parts)]
    counts = shapely.get_num_coordinates(parts)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    return shapely.get_coordinates(parts)[_serpentine(offsets)], offsets


def _serpentine(offsets):
    """Row order that reverses every other run of the ragged array ``offsets`` (the odd
    ones)."""
    counts = np.diff(offsets)
    odd = np.repeat(np.arange(len(counts)) % 2 == 1, counts)
    rows = np.arange(offsets[-1])
    return np.where(odd, np.repeat(offsets[:-1] + offsets[1:] - 1, counts) - rows, rows)


#: Segments per quarter circle of a round join: the join's chords stay within
#: 1 - cos(pi / 128) = 3e-4 of the offset distance (2e-4 mm for a wall 0.7 mm in).
ROUND_SEGMENTS = 32


def perimeters(region, width, count, join_style="mitre", walls=True, core=True):
    """Wall loops, outermost first: the region inset by width/2, then by one width more each.

    Parameters
    ----------
    join_style : {"mitre", "round"}
        "round" is the exact offset of the region's boundary (every point at the inset
        distance from it); "mitre" (limit 2) keeps one vertex per corner.
    walls, core : bool
        False: leave out the loops (an empty list) or the core (None).

    Returns
    -------
    loops : list of ToolPath
    core : shapely geometry
        What the walls leave for the infill (the region inset by ``count`` widths; by half a
        width when there are no walls, so the beads stay inside the region).
    """
    loops = []
    opts = {"join_style": "round", "quad_segs": ROUND_SEGMENTS} if join_style == "round" else \
        {"join_style": "mitre", "mitre_limit": 2.0}
    for p in range(count if walls else 0):
        inset = region.buffer(-(width / 2 + p * width), **opts)
        kind = Kind.EXTERNAL if p == 0 else Kind.PERIMETER
        loops += [ToolPath(r[:-1], kind, True) for r in rings_of(inset) if len(r) > 3]
    if not core:
        return loops, None
    return loops, region.buffer(-(count * width if count else width / 2), join_style="mitre", mitre_limit=2.0)


def solid_part(core, covers, width):
    """The part of ``core`` that needs solid infill: where some of the layers within the skin
    count below or above does not cover it (``covers`` holds those layers' regions, or None
    where the part ends within the count, so that everything is solid).

    The solid part is grown by one width into the sparse part, so the skin is anchored, and
    slivers thinner than a bead are dropped.
    """
    if core.is_empty:
        return core
    if any(c is None for c in covers):
        return core
    if covers and np.all(shapely.covers(np.array(covers, dtype=object), core)):
        # every layer around covers the core (most of a wall's height): nothing is bare, and
        # the intersection of the layers, the difference and the opening would give nothing
        return shapely.MultiPolygon()
    cover = shapely.intersection_all(covers) if covers else core
    bare = polygons_only(core.difference(cover))
    # an opening by half a width removes the slivers a bead could not fill
    bare = bare.buffer(-width / 2, join_style="mitre").buffer(width / 2 + width, join_style="mitre")
    return polygons_only(bare.intersection(core))


@njit(cache=True, nogil=True)  # the layers are planned on other threads meanwhile
def _nearest_order(pts, owner, n_paths, start, closed):
    """(path order, entry row of each) of the nearest-neighbour walk over entry points
    ``pts`` (rows of path ``owner``); a loop is left where it was entered, an open path at
    its other end (its entries are its two ends, in that order)."""
    alive = np.ones(n_paths, np.bool_)
    first = np.zeros(n_paths, np.int64)
    for r in range(len(owner) - 1, -1, -1):
        first[owner[r]] = r
    order = np.empty(n_paths, np.int64)
    entry = np.empty(n_paths, np.int64)
    x, y = start[0], start[1]
    for k in range(n_paths):
        best, bj = np.inf, -1
        for r in range(len(pts)):
            if alive[owner[r]]:
                d = (pts[r, 0] - x) ** 2 + (pts[r, 1] - y) ** 2
                if d < best:
                    best, bj = d, r
        i = owner[bj]
        alive[i] = False
        order[k], entry[k] = i, bj
        if closed[i]:
            x, y = pts[bj, 0], pts[bj, 1]
        else:
            other = first[i] + 1 if bj == first[i] else first[i]  # leave at the other end
            x, y = pts[other, 0], pts[other, 1]
    return order, entry


def order_paths(paths, start):
    """Nearest-neighbour order: from ``start``, always the path whose entry is closest; a
    loop may be entered at any vertex, an open path from either end.

    Returns
    -------
    ordered : list of ToolPath
        Loops rotated to their entry vertex, open paths reversed where entered at the end.
    end : (2,) float64
        Where the last path ends.
    """
    if not paths:
        return [], np.asarray(start, float)
    closed = np.array([p.closed for p in paths])
    # a loop's entries are its vertices, an open path's its two ends (first, last)
    entries = [p.points if c else (p.points[0], p.points[-1]) for p, c in zip(paths, closed.tolist())]
    counts = np.array([len(e) for e in entries])
    pts = np.vstack([np.asarray(e, np.float64) for e in entries]) if closed.any() else \
        np.asarray(entries, np.float64).reshape(-1, 2)
    owner = np.repeat(np.arange(len(paths)), counts)
    which = np.arange(len(pts)) - np.repeat(np.cumsum(counts) - counts, counts)  # the entry's vertex
    order, entry = _nearest_order(np.ascontiguousarray(pts), owner, len(paths), np.asarray(start, np.float64), closed)
    out = []
    for i, j in zip(order.tolist(), entry.tolist()):
        p = paths[i]
        if p.closed:
            q = np.roll(p.points, -int(which[j]), axis=0)
            pos = q[0]
        else:
            q = p.points if which[j] == 0 else p.points[::-1]
            pos = q[-1]
        out.append(ToolPath(q, p.kind, p.closed))
    return out, pos


def order_open(points, offsets, start):
    """:func:`order_paths` of open paths held as a ragged array (:func:`infill_lines`):
    each entered from its nearer end, the same order and the same points.

    Returns
    -------
    points : (N, 2) float64
    offsets : (n + 1,) int64
        The paths in their order, reversed where entered at the end.
    """
    n = len(offsets) - 1
    if n == 0:
        return points, offsets
    ends = np.empty((2 * n, 2))
    ends[0::2], ends[1::2] = points[offsets[:-1]], points[offsets[1:] - 1]  # an open path's entries
    order, entry = _nearest_order(ends, np.repeat(np.arange(n), 2), n, np.asarray(start, np.float64),
                                  np.zeros(n, np.bool_))
    counts = np.diff(offsets)[order]
    step = ramp(counts)
    flip = np.repeat(entry % 2 == 1, counts)  # entered at its last point
    rows = np.where(flip, np.repeat(offsets[1:][order] - 1, counts) - step, np.repeat(offsets[:-1][order], counts) + step)
    return points[rows], np.concatenate([[0], np.cumsum(counts)])
