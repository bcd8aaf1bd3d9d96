"""What is wrong with a layer's regions, if anything (:func:`validate_layer`): a contour
crossing itself, two contours meeting, a closed contour without area, regions that are not
valid as nested.

The nesting itself (contours into polygons with holes, :func:`layer_polygons`, :func:`roles`)
is the slicing's, in :mod:`pointslice.slicing.nesting`; its names are re-exported here for
the exporters.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

import numpy as np
import shapely
from numba import njit

from ..fitting.bspline import check_points
from ..slicing.nesting import (  # noqa: F401  (re-exported for the exporters)
    Ring,
    layer_polygons,
    layer_rings,
    polygonal,
    polyline,
    roles,
    sample_spacing,
    shoelace_area,
    valid_regions,
)
from ..tol import polyline_tolerance, tol
from .bezier import bezier_segments


class Defect(enum.Enum):
    """What :func:`validate_layer` can find wrong with a layer."""

    SELF_CROSSING = "self-crossing"  # a contour crosses itself (a loop, a figure eight)
    CROSSING = "crossing"  # two contours of the layer cross or touch
    ZERO_AREA = "zero-area"  # a closed contour enclosing (next to) no area
    INVALID_REGION = "invalid-region"  # the nested regions are not a valid (Multi)Polygon


ZERO_WIDTH = tol.export.zero_width


@njit(cache=True)
def _off_chord(q, tol):
    """Is the Bezier segment ``q`` (p + 1, 2) within ``tol`` of its chord (both ways)? The
    curve is sum B_i(t) q_i: where every control point projects onto the chord, its distance
    from the chord's line is at most (1 - 2^(1 - p)) (the most the inner Bernstein
    polynomials add up to) times the control points' largest; else the convex hull's bound,
    the largest distance of a control point from the chord. Either way each point of the
    chord is as near the curve (the curve's projections sweep the chord)."""
    p = q.shape[0] - 1
    ax, ay = q[0, 0], q[0, 1]
    dx, dy = q[p, 0] - ax, q[p, 1] - ay
    ll = dx * dx + dy * dy
    line, seg, inside = 0.0, 0.0, ll > 0.0
    for i in range(1, p):
        vx, vy = q[i, 0] - ax, q[i, 1] - ay
        t = (vx * dx + vy * dy) / ll if ll > 0.0 else 0.0
        if t < 0.0 or t > 1.0:
            inside = False
        c = min(max(t, 0.0), 1.0)
        ex, ey = vx - c * dx, vy - c * dy
        seg = max(seg, np.sqrt(ex * ex + ey * ey))
        if ll > 0.0:
            line = max(line, abs(vx * dy - vy * dx) / np.sqrt(ll))
    bound = (1.0 - 2.0 ** (1 - p)) * line if inside else seg
    return bound > tol


@njit(cache=True, nogil=True)  # the G-code's layers are sampled on a thread per core
def _flatten(segs, tol, max_depth):
    """The start of every piece of the Bezier segments ``segs`` (m, p + 1, 2), each halved
    (de Casteljau) until it lies within ``tol`` of its chord, in order; (k, 2)."""
    m, n = segs.shape[0], segs.shape[1]
    out = np.empty((max(4 * m, 16), 2))
    k = 0
    stack = np.empty((max_depth + 1, n, 2))
    depth = np.empty(max_depth + 1, np.int64)
    left = np.empty((n, 2))
    right = np.empty((n, 2))
    q = np.empty((n, 2))
    for s in range(m):
        stack[0] = segs[s]
        depth[0] = 0
        top = 1
        while top > 0:
            top -= 1
            q[:] = stack[top]
            d = depth[top]
            if d < max_depth and _off_chord(q, tol):
                # de Casteljau at 1/2: level r's first point is the left half's r-th, its
                # last the right half's (p - r)-th
                for r in range(n):
                    left[r] = q[0]
                    right[n - 1 - r] = q[n - 1 - r]
                    for i in range(n - 1 - r):
                        q[i] = 0.5 * (q[i] + q[i + 1])
                stack[top] = right
                stack[top + 1] = left  # the left half comes off first
                depth[top] = depth[top + 1] = d + 1
                top += 2
                continue
            if k == out.shape[0]:
                grown = np.empty((2 * k, 2))
                grown[:k] = out
                out = grown
            out[k] = q[0]
            k += 1
    return out[:k]


#: Halvings of a Bezier segment at most (a piece 2^-40 of it is a point at any scale).
FLAT_DEPTH = 40


def flat_polyline(contour, tolerance):
    """(k, 2) points along a contour whose chords lie within ``tolerance`` of the curve both
    ways (the Hausdorff distance of polyline and curve), spaced as the curve bends.

    Each Bezier segment of the B-spline (:func:`.bezier.bezier_segments`) is halved until its
    control points bound it within ``tolerance`` of its chord (:func:`_off_chord`): a bound,
    not a test at a few points, so no bend is missed however tight, and the corners (knots of
    full multiplicity, where segments meet) are among the points. A closed contour repeats
    no point.
    """
    segs = np.ascontiguousarray(bezier_segments(contour), np.float64)
    pts = _flatten(segs, float(tolerance), FLAT_DEPTH)
    return pts if contour.closed else np.vstack([pts, segs[-1, -1:]])


def flat_rings(layer, tolerance):
    """The layer's rings (:func:`layer_rings`) drawn by :func:`flat_polyline`: for every
    format that has no splines (CLI, PNG, SL1, 3MF; :func:`.common.rings`), and for the
    G-code's walls, which are offsets of them."""
    return layer_rings(layer, tolerance, sample=flat_polyline)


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


CHECK_SPACING = tol.export.check_spacing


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
    tol = polyline_tolerance(eps)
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
            area = abs(shoelace_area(p)) if simple else _lobes_area(p)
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
