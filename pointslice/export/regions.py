"""Regions of a layer: closed contours nested into polygons with holes (even-odd containment).

A contour inside an even number of others is an outer boundary (counter-clockwise), inside an
odd number a hole (clockwise); islands inside holes are outer boundaries again. Open contours
(open surfaces, defects) are kept, flagged ``open``, and never closed silently.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def layer_rings(layer, tolerance):
    """Rings of a layer with roles and parents, via shapely's containment of the polygons."""
    import shapely

    closed = [(i, polyline(c, tolerance)) for i, c in enumerate(layer.contours) if c.closed]
    closed = [(i, p) for i, p in closed if len(p) >= 3]
    polys = [shapely.Polygon(p) for _, p in closed]
    reps = [shapely.Point(p[0]) for _, p in closed]
    # depth of each ring: how many other rings contain it (tested at one of its points)
    depth = np.zeros(len(closed), int)
    inside = {}
    for a, pa in enumerate(polys):
        for b, rb in enumerate(reps):
            if a != b and pa.area > polys[b].area and pa.contains(rb):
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
                parent = closed[min(cands, key=lambda a: polys[a].area)][0]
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


def layer_polygons(layer, tolerance):
    """A shapely (Multi)Polygon of the layer's regions: outers with their holes."""
    import shapely

    rings = layer_rings(layer, tolerance)
    polys = []
    for r in rings:
        if r.role != "outer":
            continue
        holes = [h.points for h in rings if h.role == "hole" and h.parent == r.index]
        polys.append(shapely.Polygon(r.points, holes))
    if not polys:
        return shapely.MultiPolygon()
    return shapely.make_valid(shapely.MultiPolygon(polys)) if len(polys) > 1 else polys[0]
