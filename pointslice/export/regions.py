"""Regions of a layer: closed contours nested into polygons with holes (even-odd containment).

A contour inside an even number of others is an outer boundary (counter-clockwise), inside an
odd number a hole (clockwise); islands inside holes are outer boundaries again. Open contours
(open surfaces, defects) are kept, flagged ``open``, and never closed silently.

:func:`layer_polygons` always gives a valid (Multi)Polygon, whatever the contours (GEOS
errors on degenerate input are caught, collapsed parts dropped), so offsets, infill and
rasterisation downstream cannot fail on it. :func:`validate_layer` says what is wrong with a
layer's output, if anything: a contour crossing itself, two contours meeting, a closed
contour without area, regions that are not valid as nested.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

import numpy as np
import shapely

from ..fitting.bspline import check_points


@dataclass(frozen=True, eq=False)
class Ring:
    """One contour as a polyline, mm.

    Attributes
    ----------
    points : (k, 2) float64
        Oriented as its role asks (outer CCW, hole CW); closed rings repeat no point.
    role : {"outer", "hole", "open"}
    index : int
        The contour's position in ``layer.contours``.
    parent : int
        For a hole, the index of the outer ring it belongs to; -1 otherwise.
    """

    points: np.ndarray
    role: str
    index: int
    parent: int = -1


def polyline(contour, tolerance):
    """(k, 2) points along a contour within ``tolerance`` of the curve (chordal).

    Spacing sqrt(8 tol r) keeps the sagitta below tol on arcs of radius r; sharp corners are
    knots of the curve and are included.
    """
    spacing = np.sqrt(8 * tolerance * 0.2) if tolerance > 0 else 0.01  # r >= 0.2 mm
    pts = contour.sample(spacing=min(spacing, 0.05))
    if contour.closed and len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    return pts


def signed_area(p):
    x, y = p[:, 0], p[:, 1]
    # elementwise, not np.dot: a dot of strided columns takes numpy's slow path (8 ms for
    # 15,000 points against 0.1 ms)
    return 0.5 * float((x * np.roll(y, -1) - np.roll(x, -1) * y).sum())


def layer_rings(layer, tolerance):
    """Rings of a layer with roles and parents, via shapely's containment of the polygons."""
    import shapely

    closed = [(i, polyline(c, tolerance)) for i, c in enumerate(layer.contours) if c.closed]
    closed = [(i, p) for i, p in closed if len(p) >= 3]
    polys = [shapely.Polygon(p) for _, p in closed]
    # depth of each ring: how many other rings contain it (tested at one of its points; a
    # point-in-ring test, which no degenerate or self-crossing ring can make raise)
    areas = np.array([abs(signed_area(p)) for _, p in closed])
    first = np.array([p[0] for _, p in closed]).reshape(-1, 2)
    depth = np.zeros(len(closed), int)
    inside = {}
    for a, pa in enumerate(polys):
        hit = shapely.contains_xy(pa, first[:, 0], first[:, 1]) & (areas[a] > areas)
        hit[a] = False
        for b in np.nonzero(hit)[0]:
            depth[b] += 1
            inside.setdefault(b, []).append(a)
    rings = []
    for k, (i, p) in enumerate(closed):
        hole = depth[k] % 2 == 1
        area = signed_area(p)
        if (hole and area > 0) or (not hole and area < 0):
            p = p[::-1]
        parent = -1
        if hole:
            # the smallest container at depth - 1 is the outer ring this hole cuts
            cands = [a for a in inside.get(k, []) if depth[a] == depth[k] - 1]
            if cands:
                parent = closed[min(cands, key=lambda a: areas[a])][0]
        rings.append(Ring(p, "hole" if hole else "outer", i, parent))
    for i, c in enumerate(layer.contours):
        if not c.closed:
            rings.append(Ring(polyline(c, tolerance), "open", i))
    return rings


def roles(layer, tolerance):
    """Role of each contour of a layer, in order."""
    if len(layer.contours) == 1:  # nothing to nest in
        return ["outer" if layer.contours[0].closed else "open"]
    out = ["open"] * len(layer.contours)
    for r in layer_rings(layer, tolerance):
        out[r.index] = r.role
    return out


def layer_polygons(layer, tolerance, rings=None):
    """A valid shapely (Multi)Polygon of the layer's regions: outers with their holes.

    Whatever the contours are (crossing, flat, collapsed to a line), the result is
    polygonal and valid, so that offsets, infill and containment tests on it cannot raise:
    a region that is not valid as nested is repaired (:func:`valid_regions`). ``rings``:
    the layer's :func:`layer_rings` at ``tolerance`` where already known.
    """
    rings = layer_rings(layer, tolerance) if rings is None else rings
    polys = []
    for r in rings:
        if r.role != "outer":
            continue
        holes = [h.points for h in rings if h.role == "hole" and h.parent == r.index]
        polys.append(shapely.Polygon(r.points, holes))
    if not polys:
        return shapely.MultiPolygon()
    geom = shapely.MultiPolygon(polys) if len(polys) > 1 else polys[0]
    return geom if shapely.is_valid(geom) else valid_regions(polys)


def polygonal(geom):
    """The polygonal parts of a geometry (a GeometryCollection from ``make_valid`` may hold
    lines and points where a ring collapsed), as a list of Polygons."""
    if geom is None or geom.is_empty:
        return []
    if geom.geom_type == "Polygon":
        return [geom]
    if geom.geom_type in ("MultiPolygon", "GeometryCollection"):
        return [p for g in shapely.get_parts(geom) for p in polygonal(g)]
    return []


def valid_regions(polys):
    """One valid (Multi)Polygon from polygons that may be invalid or overlap.

    Each polygon is repaired alone (``make_valid``, keeping its polygonal parts: a ring
    flattened to a line encloses nothing), then overlapping ones are merged (``make_valid``'s
    structure method takes the union of the shells). GEOS errors on degenerate input give
    the parts that could be repaired, never an exception.
    """
    parts = []
    for p in polys:
        try:
            parts += polygonal(p if shapely.is_valid(p) else shapely.make_valid(p))
        except shapely.errors.GEOSException:
            continue  # a polygon GEOS cannot repair encloses nothing usable
    parts = [p for p in parts if p.area > 0]
    if not parts:
        return shapely.MultiPolygon()
    geom = shapely.MultiPolygon(parts) if len(parts) > 1 else parts[0]
    if shapely.is_valid(geom):
        return geom
    try:
        merged = polygonal(shapely.make_valid(geom, method="structure", keep_collapsed=False))
    except shapely.errors.GEOSException:
        try:
            merged = polygonal(shapely.union_all(parts))
        except shapely.errors.GEOSException:
            merged = [max(parts, key=lambda p: p.area)]  # the one region that is sure to be valid
    merged = [p for p in merged if p.area > 0 and shapely.is_valid(p)]
    if not merged:
        return shapely.MultiPolygon()
    return shapely.MultiPolygon(merged) if len(merged) > 1 else merged[0]


class Defect(enum.Enum):
    """What :func:`validate_layer` can find wrong with a layer."""

    SELF_CROSSING = "self-crossing"  # a contour crosses itself (a loop, a figure eight)
    CROSSING = "crossing"  # two contours of the layer cross or touch
    ZERO_AREA = "zero-area"  # a closed contour enclosing (next to) no area
    INVALID_REGION = "invalid-region"  # the nested regions are not a valid (Multi)Polygon


#: a closed contour whose mean width (2 area / perimeter) is below this many eps is flat (a
#: ring folded out and back has a mean width near 0; the sliver under a ridge that
#: slicing/flats.py closes is a real strip, a few microns wide at 0.001 mm under the ridge)
ZERO_WIDTH = 0.02


@dataclass(frozen=True)
class Problem:
    """One defect of a layer.

    Attributes
    ----------
    defect : Defect
    contours : tuple of int
        Indices into ``layer.contours`` (two for a crossing, none for a region).
    where : (float, float)
        A point of the defect, mm.
    detail : str
    """

    defect: Defect
    contours: tuple
    where: tuple
    detail: str = ""


#: spacing of the polyline a contour is checked on, in eps (and CHECK_PER_SPAN points in
#: each of its knot spans)
CHECK_SPACING = 0.1


def _where(geom):
    """(x, y) of a point of a shapely geometry (NaN where it is empty)."""
    if geom is None or geom.is_empty:
        return (float("nan"), float("nan"))
    p = geom.representative_point() if geom.geom_type not in ("Point", "MultiPoint") else geom
    x, y = shapely.get_coordinates(p)[0]
    return (float(x), float(y))


def _reason_point(reason):
    """(x, y) from shapely's is_valid_reason text ('Self-intersection[x y]')."""
    m = re.search(r"\[([-+0-9.eE]+) ([-+0-9.eE]+)", reason)
    return (float(m.group(1)), float(m.group(2))) if m else (float("nan"), float("nan"))


def validate_layer(layer, eps):
    """Defects of a layer's contours and regions, for output that offsets, infill and
    rasterisation can use as it is.

    Each contour is taken as a polyline within eps / 20 of its curve (as every export does).
    A closed contour must be simple (no self-crossing) and enclose area (mean width at least
    ZERO_WIDTH eps); an open one must not cross itself; no two contours may meet; the
    regions nested from the closed contours must be a valid (Multi)Polygon.

    Parameters
    ----------
    layer : Layer
    eps : float
        The layer's eps, mm.

    Returns
    -------
    list of Problem
        Empty when the layer is valid.
    """
    tol = eps / 20
    problems = []
    lines = []
    for i, c in enumerate(layer.contours):
        # denser than the exports' polylines: a loop smaller than their spacing is still a loop
        p = check_points(c, eps * CHECK_SPACING)
        if len(p) < 2 and not c.closed:
            lines.append(None)
            continue
        if c.closed and len(p) < 3:
            problems.append(Problem(Defect.ZERO_AREA, (i,), tuple(map(float, p[0])), f"{len(p)} distinct point(s)"))
            lines.append(shapely.LineString(p) if len(p) == 2 else None)
            continue
        if c.closed:
            ring = shapely.LinearRing(p)
            lines.append(ring)
            simple = ring.is_simple
            # a figure eight's lobes cancel in the signed area: count each lobe's own
            area = abs(signed_area(p)) if simple else _lobes_area(p)
            if area < 0.5 * ZERO_WIDTH * eps * ring.length:
                problems.append(Problem(Defect.ZERO_AREA, (i,), _where(ring),
                                        f"area {area:.3g} mm^2, perimeter {ring.length:.3g} mm"))
            elif not simple:
                reason = shapely.is_valid_reason(shapely.Polygon(p))
                problems.append(Problem(Defect.SELF_CROSSING, (i,), _reason_point(reason), reason))
        else:
            line = shapely.LineString(p)
            lines.append(line)
            if not line.is_simple:
                problems.append(Problem(Defect.SELF_CROSSING, (i,), _where(line), "open contour"))
    geoms = [g for g in lines if g is not None]
    index = [i for i, g in enumerate(lines) if g is not None]
    if len(geoms) > 1:
        tree = shapely.STRtree(geoms)
        a, b = tree.query(geoms, predicate="intersects")
        for u, v in zip(a, b):
            if u < v:
                hit = shapely.intersection(geoms[u], geoms[v])
                problems.append(Problem(Defect.CROSSING, (index[u], index[v]), _where(hit)))
    reason = region_reason(layer, tol)
    if reason is not None:
        problems.append(Problem(Defect.INVALID_REGION, (), _reason_point(reason), reason))
    return problems


def _lobes_area(p):
    """Area of a self-crossing ring counted lobe by lobe (0 where GEOS cannot repair it)."""
    try:
        return float(shapely.make_valid(shapely.Polygon(p)).area)
    except shapely.errors.GEOSException:
        return 0.0


def region_reason(layer, tolerance):
    """Why the layer's nested regions are not a valid (Multi)Polygon, or None when they are."""
    rings = layer_rings(layer, tolerance)
    polys = []
    for r in rings:
        if r.role == "outer":
            holes = [h.points for h in rings if h.role == "hole" and h.parent == r.index]
            polys.append(shapely.Polygon(r.points, holes))
    if not polys:
        return None
    geom = shapely.MultiPolygon(polys)
    return None if shapely.is_valid(geom) else shapely.is_valid_reason(geom)
