"""No face left behind: checks of converted faces, and a fallback built from OpenCascade's own
evaluation of the original face.

A converted face is kept only if the area of its trimmed region, as pointslice samples it (the
trim polygons cut out of the B-spline's domain), matches OpenCascade's area of the original face
(``BRepGProp``) within :data:`AREA_TOLERANCE`. Otherwise the face's own B-spline (for B-spline
and Bezier faces) or an interpolant of the original surface is used, in the original face's
(u, v) parameters, so that the original p-curves trim it. The interpolant is a bicubic B-spline
through a grid of points evaluated by ``BRepAdaptor_Surface``, refined interval by interval
until its deviation from the true surface, checked at the grid's mid-points (mid-edges and
centres), is below :data:`FALLBACK_DEVIATION` times the model's size.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
import shapely

from .surface import Surface

#: relative difference allowed between the area of a face's trimmed region as sampled and
#: OpenCascade's area of the original face
AREA_TOLERANCE = 0.01
#: relative accuracy asked of BRepGProp for the reference area (its default is coarse: on
#: spring.igs face 3 it says 337.13 mm^2 where the face has 332.33)
GPROP_ACCURACY = 1e-7
#: bound on the fallback interpolant's deviation from the exact surface, as a fraction of the
#: model's bounding-box diagonal: 1e-3 mm on a 200 mm model, 1.6e-3 mm on bearing.iges x1000
#: (at the README scales, 1/50 of eps = 0.05 mm or better), so the sampling's density
#: guarantee (delta = 0.7 eps) holds for the exact surface to within that
FALLBACK_DEVIATION = 5e-6
#: grid nodes per direction where the fallback starts, and the most it may grow to
FALLBACK_START_NODES = 9
FALLBACK_MAX_NODES = 513
#: cells per direction of the quadrature grid for the trimmed area, and of the finer one used
#: near the tolerance
AREA_CELLS = 24
AREA_CELLS_FINE = 64


class FaceRoute(enum.Enum):
    """Where a face's surface came from."""

    CONVERTED = "converted"  # BRepBuilderAPI_NurbsConvert (and GeomConvert for Bezier)
    OWN_BSPLINE = "own B-spline"  # the face's own B-spline/Bezier surface, original p-curves
    INTERPOLANT = "interpolant"  # bicubic interpolant of BRepAdaptor_Surface, original p-curves
    SKIPPED = "skipped"


@dataclass(frozen=True)
class FaceIssue:
    """A face that could not be used, or not exactly.

    Attributes
    ----------
    index : int
        Face number (after closed faces are split), as in the surfaces' names.
    kind : str
        Surface type (``BSplineSurface``, ``Torus``, ...).
    area : float
        OpenCascade's area of the original face, in source units squared.
    reason : str
    zrange : (float, float)
        The face's z range in source coordinates (map with the model's scale and translate).
    skipped : bool
        True when the face is not in the model at all.
    """

    index: int
    kind: str
    area: float
    reason: str
    zrange: tuple
    skipped: bool = True


def face_area(face):
    """OpenCascade's area of a face, to :data:`GPROP_ACCURACY` (nan where it fails)."""
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    try:
        BRepGProp.SurfaceProperties_s(face, props, GPROP_ACCURACY)
        return abs(props.Mass())
    except Exception:  # OCC raises its own types
        return float("nan")


def face_zrange(face):
    """(zmin, zmax) of a face's bounding box."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    box = Bnd_Box()
    try:
        BRepBndLib.Add_s(face, box)
        return float(box.CornerMin().Z()), float(box.CornerMax().Z())
    except Exception:
        return float("nan"), float("nan")


def trimmed_area(surf: Surface, cells=AREA_CELLS):
    """Area of the part of a surface that pointslice samples: its domain cut by the trim loops.

    Midpoint quadrature of |S_u x S_v| on a grid of cells over the trimmed region's bounding box
    in (u, v): each cell clipped to the region (shapely; the region's outline simplified to a
    thousandth of a cell first, which moves the area by far less than the tolerance), its
    clipped area weighted by the surface's area element at the clipped part's centroid.

    Returns
    -------
    float
    """
    (u0, u1), (v0, v1) = surf.domain
    domain = shapely.box(u0, v0, u1, v1)
    if not surf.trims:
        region = domain
    else:
        region = _simplified_region(surf.trims, cells)
        if region.is_empty:
            return 0.0
        a0, b0, a1, b1 = region.bounds
        if not (a0 >= u0 and b0 >= v0 and a1 <= u1 and b1 <= v1):
            region = region.intersection(domain)  # the part outside the domain is not sampled
    if region.is_empty:
        return 0.0
    a0, b0, a1, b1 = region.bounds
    us, vs = np.linspace(a0, a1, cells + 1), np.linspace(b0, b1, cells + 1)
    shapely.prepare(region)
    lo_u, lo_v = np.meshgrid(us[:-1], vs[:-1], indexing="ij")
    hi_u, hi_v = np.meshgrid(us[1:], vs[1:], indexing="ij")
    boxes = shapely.box(lo_u.ravel(), lo_v.ravel(), hi_u.ravel(), hi_v.ravel())
    hit = np.flatnonzero(shapely.intersects(region, boxes))
    full = shapely.contains(region, boxes[hit])
    # whole cells at their centres; cells the outline crosses by their clipped part, at its centroid
    part = shapely.intersection(region, boxes[hit[~full]])
    area = np.r_[shapely.area(boxes[hit[full]]), shapely.area(part)]
    centre = shapely.centroid(np.r_[boxes[hit[full]], part])
    keep = area > 0
    if not keep.any():
        return 0.0
    return float(np.sum(_area_element(surf, shapely.get_x(centre[keep]), shapely.get_y(centre[keep])) * area[keep]))


def _simplified_region(loops, cells):
    """The trim loops' region (even-odd, as :func:`trims.trim_region`), each loop simplified first.

    Douglas-Peucker to a thousandth of a cell of the loops' box moves the area by far less than
    the tolerance, and done on each loop before the overlay (trim loops carry up to 2000
    points an edge: 189k on the propeller, 4.8k simplified) it spares GEOS the validity checks
    and the symmetric difference of the full loops.
    """
    from .trims import polygonal

    pts = np.concatenate([np.asarray(lp, np.float64).reshape(-1, 2) for lp in loops])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if len(pts) < 3:
        return shapely.MultiPolygon()
    tol = 1e-3 * float(np.min(pts.max(axis=0) - pts.min(axis=0))) / cells
    region = shapely.MultiPolygon()
    for loop in loops:
        lp = np.asarray(loop, np.float64).reshape(-1, 2)
        lp = lp[np.all(np.isfinite(lp), axis=1)]
        if len(lp) >= 3:
            part = polygonal(shapely.simplify(shapely.Polygon(lp), tol, preserve_topology=False))
            region = polygonal(shapely.symmetric_difference(region, part))
    return region


def _area_element(surf: Surface, u, v):
    """(m,) float64: |S_u x S_v| at scattered parameters, from the compiled derivatives."""
    _, su, sv = surf.derivatives(u, v)
    return np.linalg.norm(np.cross(su, sv), axis=1)


def repaired_loops(loops):
    """Trim loops with small self-crossings (a p-curve overshooting its neighbour) taken out.

    A loop whose polygon is not simple is replaced by the outline of the largest part of its
    valid version when that part holds all but 0.1% of the area; other loops are kept.

    Returns
    -------
    list of (k, 2) float64, and the number of loops that were not simple
    """
    out, bad = [], 0
    for lp in loops:
        poly = shapely.Polygon(lp)
        if poly.is_valid:
            out.append(lp)
            continue
        bad += 1
        parts = [g for g in shapely.get_parts(shapely.make_valid(poly)) if isinstance(g, shapely.Polygon)]
        total = sum(g.area for g in parts)
        big = max(parts, key=lambda g: g.area) if parts else None
        if big is not None and not big.interiors and big.area >= 0.999 * total:
            out.append(np.asarray(big.exterior.coords, dtype=np.float64)[:-1])
        else:
            out.append(lp)
    return out, bad


def area_error(surf: Surface, reference: float):
    """Relative difference between a surface's trimmed area and the reference (inf if unknown).

    A coarse quadrature first (within 0.1% of a 128-cell one on every face of the shared
    models); a finer one where that is within a factor two of :data:`AREA_TOLERANCE`.
    """
    if not np.isfinite(reference) or reference <= 0:
        return 0.0 if np.isfinite(reference) else float("inf")
    try:
        err = abs(trimmed_area(surf) - reference) / reference
        if err > 0.5 * AREA_TOLERANCE:
            err = abs(trimmed_area(surf, AREA_CELLS_FINE) - reference) / reference
        return err
    except Exception:  # a surface or trim loop shapely or the evaluation cannot take
        return float("inf")


# -- the fallback: an interpolant of OpenCascade's own evaluation ---------------------------
def _grid(adaptor, u, v):
    """(len(u), len(v), 3) float64: the surface's points on a grid, by OpenCascade."""
    out = np.empty((len(u), len(v), 3))
    for i, a in enumerate(u.tolist()):
        for j, b in enumerate(v.tolist()):
            p = adaptor.Value(a, b)
            out[i, j] = (p.X(), p.Y(), p.Z())
    return out


def _seeds(adaptor, lo, hi, along_u):
    """Start nodes in [lo, hi]: uniform, plus the surface's C2 breaks (its knots) inside."""
    from OCP.collections import Array1_double
    from OCP.GeomAbs import GeomAbs_C2

    nodes = [np.linspace(lo, hi, FALLBACK_START_NODES)]
    try:
        n = adaptor.NbUIntervals(GeomAbs_C2) if along_u else adaptor.NbVIntervals(GeomAbs_C2)
        if 1 < n < FALLBACK_MAX_NODES // 2:
            arr = Array1_double(1, n + 1)
            (adaptor.UIntervals if along_u else adaptor.VIntervals)(arr, GeomAbs_C2)
            breaks = np.array([arr.Value(i) for i in range(1, n + 2)])
            nodes.append(breaks[(breaks > lo) & (breaks < hi)])
    except Exception:
        pass  # uniform nodes only
    x = np.unique(np.concatenate(nodes))
    return x[np.r_[True, np.diff(x) > 1e-12 * (hi - lo)]]


def _fit(u, v, pts):
    """Bicubic not-a-knot interpolant through pts at the grid (u, v): knots and control net."""
    from scipy.interpolate import make_interp_spline

    # (scipy keeps the interpolated axis first in .c, so v is put first and back again)
    along_u = make_interp_spline(u, pts, k=3, axis=0)
    both = make_interp_spline(v, along_u.c.transpose(1, 0, 2), k=3, axis=0)
    return along_u.t, both.t, both.c.transpose(1, 0, 2)


def interpolate_face(face, tolerance, name=""):
    """A bicubic B-spline through OpenCascade's points of a face's surface, in its own (u, v).

    Parameters
    ----------
    face : TopoDS_Face
    tolerance : float
        Bound on the deviation from the exact surface at the grid mid-points, source units.
    name : str

    Returns
    -------
    surface : Surface
        Untrimmed, on the face's (u, v) bounds.
    deviation : float
        The largest deviation found at the mid-points of the final grid.
    """
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepTools import BRepTools

    adaptor = BRepAdaptor_Surface(face, False)
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    u, v = _seeds(adaptor, u0, u1, True), _seeds(adaptor, v0, v1, False)
    while True:
        tu, tv, ctrl = _fit(u, v, _grid(adaptor, u, v))
        surf = Surface((3, 3), tu, tv, ctrl, None, name=name)
        mu, mv = 0.5 * (u[1:] + u[:-1]), 0.5 * (v[1:] + v[:-1])
        # deviation per u interval (its mid-line at every v node and centre) and per v interval
        dev_u = np.maximum(_deviation(adaptor, surf, mu, v).max(1), _deviation(adaptor, surf, mu, mv).max(1))
        dev_v = np.maximum(_deviation(adaptor, surf, u, mv).max(0), _deviation(adaptor, surf, mu, mv).max(0))
        worst = float(max(dev_u.max(), dev_v.max()))
        split_u, split_v = dev_u > tolerance, dev_v > tolerance
        if worst <= tolerance or len(u) + split_u.sum() > FALLBACK_MAX_NODES \
                or len(v) + split_v.sum() > FALLBACK_MAX_NODES:
            return surf, worst
        u = np.sort(np.r_[u, mu[split_u]])
        v = np.sort(np.r_[v, mv[split_v]])


def _deviation(adaptor, surf, u, v):
    """(len(u), len(v)) float64: distance between the interpolant and the exact surface."""
    return np.linalg.norm(surf.evaluate_grid(u, v) - _grid(adaptor, u, v), axis=-1)


def face_warnings(model, z):
    """One warning per face the model could not use exactly, with the layers it touches.

    Parameters
    ----------
    model : Model
    z : (n,) float64
        The layer heights.

    Returns
    -------
    list of str
    """
    out = []
    for issue in getattr(model, "face_issues", ()):
        lo, hi = (np.asarray(issue.zrange, float) * model.scale + model.translate[2])
        hit = np.flatnonzero((z >= lo) & (z <= hi)) if np.isfinite(lo) and np.isfinite(hi) else np.arange(0)
        where = f"layers {hit[0]} to {hit[-1]} (z {z[hit[0]]:.4g} to {z[hit[-1]]:.4g} mm)" if len(hit) \
            else "no layer"
        what = "skipped" if issue.skipped else "used approximately"
        out.append(f"{model.source}: face {issue.index} ({issue.kind}, "
                   f"{issue.area * model.scale**2:.4g} mm^2) {what}: {issue.reason}; touches {where}")
    return out
