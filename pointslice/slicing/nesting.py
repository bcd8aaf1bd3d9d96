"""Regions of a layer: closed contours nested into polygons with holes (even-odd containment).

A contour inside an even number of others is an outer boundary (counter-clockwise), inside an
odd number a hole (clockwise); islands inside holes are outer boundaries again. Open contours
(open surfaces, defects) are kept, flagged ``open``, and never closed silently.

:func:`layer_polygons` always gives a valid (Multi)Polygon, whatever the contours (GEOS
errors on degenerate input are caught, collapsed parts dropped), so offsets, infill and
rasterisation downstream cannot fail on it. The slicing nests each layer's contours
(:func:`roles`); the exports draw the regions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from ..planar import shoelace_area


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


def sample_spacing(tolerance):
    """mm between samples that keeps chords within ``tolerance`` of arcs of radius 0.2 mm and
    more: sqrt(8 tol r) (the sagitta), at most 0.05 mm."""
    return min(np.sqrt(8 * tolerance * 0.2) if tolerance > 0 else 0.01, 0.05)


def polyline(contour, tolerance):
    """(k, 2) points along a contour within ``tolerance`` of the curve (chordal).

    Spacing sqrt(8 tol r) keeps the sagitta below tol on arcs of radius r. The samples are
    evenly spaced, so a sharp corner (a knot of full multiplicity) is cut by a chord; the
    exporters draw rings with :func:`pointslice.export.regions.flat_polyline`, which keeps
    the corners (this one decides roles and nesting, where a chord's depth does not matter).
    """
    pts = contour.sample(spacing=sample_spacing(tolerance))
    if contour.closed and len(pts) > 1 and np.allclose(pts[0], pts[-1]):
        pts = pts[:-1]
    return pts




def layer_rings(layer, tolerance, sample=polyline):
    """Rings of a layer with roles and parents, via shapely's containment of the polygons
    (each contour drawn by ``sample(contour, tolerance)``)."""
    closed = [(i, sample(c, tolerance)) for i, c in enumerate(layer.contours) if c.closed]
    closed = [(i, p) for i, p in closed if len(p) >= 3]
    polys = [shapely.Polygon(p) for _, p in closed]
    # depth of each ring: how many other rings contain it (tested at one of its points; a
    # point-in-ring test, which no degenerate or self-crossing ring can make raise)
    areas = np.array([abs(shoelace_area(p)) for _, p in closed])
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
        area = shoelace_area(p)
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
            rings.append(Ring(sample(c, tolerance), "open", i))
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
