"""Two-sided comparison with OpenCascade's exact plane sections (the ``cad`` extra)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from scipy.spatial import cKDTree


def exact_section(shape, z, deflection=0.001):
    """Polylines (list of (k, 2) float64) of the exact section of ``shape`` by the plane at ``z``.

    ``BRepAlgoAPI_Section`` with the plane, each edge discretised within ``deflection``.
    """
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Section
    from OCP.GCPnts import GCPnts_QuasiUniformDeflection
    from OCP.gp import gp_Dir, gp_Pln, gp_Pnt
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    sec = BRepAlgoAPI_Section(shape, gp_Pln(gp_Pnt(0, 0, float(z)), gp_Dir(0, 0, 1)), False)
    sec.SetNonDestructive(True)  # or the shape's tolerances grow, and later planes can miss faces
    sec.Approximation(False)
    sec.Build()
    lines = []
    ex = TopExp_Explorer(sec.Shape(), TopAbs_EDGE)
    while ex.More():
        curve = BRepAdaptor_Curve(TopoDS.Edge(ex.Current()))
        d = GCPnts_QuasiUniformDeflection(curve, deflection)
        if d.IsDone() and d.NbPoints() > 0:
            pts = [d.Value(i) for i in range(1, d.NbPoints() + 1)]
            lines.append(np.array([(p.X(), p.Y()) for p in pts], dtype=np.float64))
        ex.Next()
    return lines


def densify(points, step):
    """Insert points along a polyline so that no segment is longer than ``step``."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    n = np.maximum(1, np.ceil(seg / step).astype(np.int64))
    start = np.repeat(np.arange(len(seg)), n)
    t = ((np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n))[:, None]
    return np.vstack([points[start] * (1 - t) + points[start + 1] * t, points[-1:]])


@dataclass(frozen=True)
class TwoSided:
    """Distances in the plane between a layer's contours and the exact section, mm.

    ``to_exact``: from contour points to the exact section; ``to_contours``: the other way.
    """

    z: float
    to_exact_max: float
    to_exact_mean: float
    to_contours_max: float
    to_contours_mean: float

    @property
    def max(self):
        return max(self.to_exact_max, self.to_contours_max)


def compare_layer(layer, exact_lines, step=0.005, interior=None):
    """Two-sided distances between a layer's fitted contours and the exact section.

    ``interior`` (mm): section points deeper than this inside the layer's region are left
    out of the section-to-contour distances (interior walls of overlapping bodies).

    Points every ``step`` on each side are measured against the other side densified to
    ``step / 10`` (the exact edges discretised within a deflection far below it), so the
    distances are those between the curves to within ``step / 20``.
    """
    has_exact = any(len(e) for e in exact_lines)
    if not layer.contours or not has_exact:
        inf = float("inf") if (has_exact or layer.contours) else 0.0
        return TwoSided(layer.z, inf, inf, inf, inf)
    # query points every ``step``, targets every step / 10: distances are good to step / 20
    fine = step / 10
    curve = np.vstack([c.sample(spacing=step) for c in layer.contours])
    curve_fine = np.vstack([densify(c.sample(spacing=step), fine) for c in layer.contours])
    exact = np.vstack([densify(e, step) if len(e) > 1 else e for e in exact_lines])
    exact_fine = np.vstack([densify(e, fine) if len(e) > 1 else e for e in exact_lines])
    if interior is not None:
        # walls inside the material (a spout passing into a body) are in the exact section
        # but in no print: leave out section points deeper than ``interior`` inside the region
        from ..export.regions import layer_polygons

        region = layer_polygons(layer, step / 10).buffer(-interior)
        if not region.is_empty:
            exact = exact[~shapely.contains_xy(region, exact[:, 0], exact[:, 1])]
        if not len(exact):
            exact = curve[:1]
    d1 = cKDTree(exact_fine).query(curve)[0]
    d2 = cKDTree(curve_fine).query(exact)[0]
    return TwoSided(layer.z, float(d1.max()), float(d1.mean()), float(d2.max()), float(d2.mean()))


def distance_to_shape(points, shape):
    """(k,) float64: 3-D distance from each point to the shape's faces (``BRepExtrema``).

    One OpenCascade call per point: meant for the few points an exact plane section leaves
    unexplained (``BRepAlgoAPI_Section`` can miss a piece of a face in an unsewn model).
    """
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.gp import gp_Pnt

    out = np.empty(len(points))
    for i, (x, y, z) in enumerate(np.asarray(points, float)):
        v = BRepBuilderAPI_MakeVertex(gp_Pnt(x, y, z)).Vertex()
        d = BRepExtrema_DistShapeShape(v, shape)
        out[i] = d.Value() if d.IsDone() else np.inf
    return out


def unexplained(layer, exact_lines, shape, tol, step=0.005, limit=400, distance=None):
    """Contour points farther than ``tol`` from the exact section and from every face of the shape.

    ``distance`` (points -> (k,) distances to the shape) replaces :func:`distance_to_shape`
    (a cached one, :class:`pointslice.testing.references.ExactReference`); ``shape`` is then unused.

    Returns
    -------
    far_from_section : int
        Contour points beyond ``tol`` from the section polylines.
    off_surface : (k, 3) float64
        Those of them (up to ``limit``, evenly picked) that are also beyond ``tol`` of the
        shape's faces in 3-D: points no reading of the model explains.
    """
    curve = np.vstack([densify(c.sample(spacing=step), step) for c in layer.contours])
    exact = np.vstack([densify(e, step) if len(e) > 1 else e for e in exact_lines]) if exact_lines else np.zeros((0, 2))
    d = cKDTree(exact).query(curve)[0] if len(exact) else np.full(len(curve), np.inf)
    far = curve[d >= tol]
    if limit == 0:
        return int(len(far)), np.zeros((0, 3))
    if len(far) > limit:
        far = far[np.linspace(0, len(far) - 1, limit).astype(int)]
    pts = np.column_stack([far, np.full(len(far), layer.z)])
    distance = distance or (lambda p: distance_to_shape(p, shape))
    off = distance(pts) >= tol if len(pts) else np.zeros(0, bool)
    return int((d >= tol).sum()), pts[off]


def off_the_faces(layer, exact_lines, shape, tol, step=0.005, limit=400, distance=None):
    """Exact-section points farther than ``tol`` from the contours, and whether any lies on a face.

    The mirror of :func:`unexplained`: ``BRepAlgoAPI_Section`` on an unsewn model can also
    bridge a region the trims cut out of a face (hammer.iges: a straight section edge across
    the mouth of the claw's V-slot, which no single face's section has). Such section points
    lie off every face of the shape; a section point on a face that no contour comes near is
    a real miss. ``distance``: as in :func:`unexplained`.

    Returns
    -------
    far_from_contours : int
        Section points beyond ``tol`` from the contours.
    on_faces : (k, 3) float64
        Those of them (up to ``limit``, evenly picked) within ``tol`` of a face in 3-D.
    """
    curve = np.vstack([densify(c.sample(spacing=step), step / 10) for c in layer.contours])
    exact = np.vstack([densify(e, step) if len(e) > 1 else e for e in exact_lines])
    d = cKDTree(curve).query(exact)[0]
    far = exact[d >= tol]
    if len(far) > limit:
        far = far[np.linspace(0, len(far) - 1, limit).astype(int)]
    pts = np.column_stack([far, np.full(len(far), layer.z)])
    distance = distance or (lambda p: distance_to_shape(p, shape))
    on = distance(pts) < tol if len(pts) else np.zeros(0, bool)
    return int((d >= tol).sum()), pts[on]


def outline_loops(exact_lines, step=0.0005, exterior_only=False):
    """The loops (list of (k, 2) float64) of the outline of the union of the regions an exact
    section encloses: each region's exterior, then its holes unless ``exterior_only``.

    Where bodies overlap or pass into each other (a teapot's spout into its body), the exact
    section holds interior walls that no print has; this is the section a slicer should
    produce: the section's edges noded, polygonised, the faces united, and the boundary kept.
    """
    lines = shapely.MultiLineString([e for e in exact_lines if len(e) > 1])
    # edges of neighbouring faces meet only to within OCC's tolerance: snap to a 0.1 um grid
    lines = shapely.set_precision(lines, 1e-4)
    faces = shapely.get_parts(shapely.polygonize([shapely.node(lines)]))
    union = shapely.union_all(faces)
    loops = []
    for g in getattr(union, "geoms", [union]):
        if g.is_empty:
            continue
        for ring in [g.exterior] if exterior_only else [g.exterior, *g.interiors]:
            loops.append(np.asarray(shapely.segmentize(ring, step).coords))
    return loops

