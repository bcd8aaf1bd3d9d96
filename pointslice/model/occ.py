"""STEP, IGES and OpenCascade BRep files through cadquery-ocp (the ``cad`` extra).

Every face becomes a trimmed B-spline surface, face by face:
- closed faces are split first (``ShapeUpgrade_ShapeDivideClosed``): NurbsConvert throws on a
  torus face spanning a full period;
- ``BRepBuilderAPI_NurbsConvert`` converts the face together with its p-curves, so the trim
  loops stay in the new surface's parameters; a Bezier face it leaves as Bezier is converted
  with ``GeomConvert`` (same parameters);
- the face's wires, read through their p-curves, become (u, v) polygons: the outer wire first,
  then the holes (a loop with a small self-crossing is repaired);
- the area of the trimmed region so made must match OpenCascade's area of the original face;
  where conversion fails or loses area, the face's own B-spline, else an interpolant of the
  original surface built from OpenCascade's own evaluation, is trimmed by the original
  p-curves (``occ_faces``);
- a face no route gives is skipped, and listed (``Model.face_issues``) with its area and z range.
Text BRep files are checked for a complete shape table before OpenCascade reads them (it loops
for ever on one cut short). STEP and IGES come out in millimetres; BRep files carry no unit and
are taken as millimetres.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import ModelError, require
from .model import Model
from .occ_faces import (
    AREA_TOLERANCE,
    FALLBACK_DEVIATION,
    FaceIssue,
    FaceRoute,
    area_error,
    face_area,
    face_zrange,
    interpolate_face,
    repaired_loops,
)
from .surface import Surface

#: p-curve points per edge used to polygonise trim loops (more for long edges)
MIN_EDGE_POINTS = 16
MAX_EDGE_POINTS = 2000
#: bytes at the start of a text BRep file in which its "CASCADE Topology V" header must appear
BREP_HEADER_BYTES = 512


@contextlib.contextmanager
def _quiet():
    """OCC's IGES reader prints to the C stdout; keep it off the user's terminal."""
    try:
        fd = os.dup(1)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def check_brep_text(path: Path):
    """Refuse a text BRep file whose shape table is cut short, before OpenCascade reads it.

    ``BRepTools.Read_s`` loops for ever at the end of a file truncated inside its ``TShapes``
    section (``occ_bottle.brep`` cut to 95, 98 or 99 %): it waits for the ``*`` that ends each
    shape's list of sub-shapes. So the section is counted first, line by line: the number of
    shapes it announces, one ``*``-terminated line per shape, then the root shape's line.
    Earlier sections cut short make Read_s fail by itself.
    """
    try:
        with open(path, "rb") as fh:
            if b"CASCADE Topology V" not in fh.read(BREP_HEADER_BYTES):
                raise ModelError(f"{path}: not an OpenCascade text BRep file (no 'CASCADE Topology' header)")
            fh.seek(0)
            announced, ended, root = None, 0, False
            for line in fh:
                if announced is None:
                    if line.startswith(b"TShapes "):
                        announced = int(line.split()[1])
                elif ended < announced:
                    ended += line.rstrip().endswith(b"*")
                elif line.strip():
                    root = True
                    break
    except OSError as exc:
        raise ModelError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    except (ValueError, IndexError):
        raise ModelError(f"{path}: damaged BRep file (bad TShapes count)") from None
    if announced is None:
        raise ModelError(f"{path}: truncated or damaged BRep file (no TShapes section)")
    if ended < announced or not root:
        raise ModelError(f"{path}: truncated BRep file ({ended} of {announced} shapes"
                         f"{'' if ended < announced else ', no root shape'})")


def read_shape(path: Path):
    """The TopoDS_Shape of a STEP, IGES or BRep file."""
    require("OCP", "cad")
    ext = path.suffix.lower()
    if ext in (".step", ".stp", ".iges", ".igs"):
        from OCP.IFSelect import IFSelect_RetDone

        if ext in (".step", ".stp"):
            from OCP.STEPControl import STEPControl_Reader as Reader
        else:
            from OCP.IGESControl import IGESControl_Reader as Reader
        reader = Reader()
        with _quiet():
            status = reader.ReadFile(str(path))
            if status != IFSelect_RetDone:
                raise ModelError(f"{path}: not a readable {ext[1:].upper()} file (status {status})")
            reader.TransferRoots()
            shape = reader.OneShape()
    else:
        from OCP.BRep import BRep_Builder
        from OCP.BRepTools import BRepTools
        from OCP.TopoDS import TopoDS_Shape

        check_brep_text(path)
        shape = TopoDS_Shape()
        try:
            ok = BRepTools.Read_s(shape, str(path), BRep_Builder())
        except Exception as exc:  # OCC raises its own exception types
            raise ModelError(f"{path}: not a readable BRep file ({exc})") from None
        if not ok:
            raise ModelError(f"{path}: not a readable BRep file")
    if shape is None or shape.IsNull():
        raise ModelError(f"{path}: the file holds no shape")
    return shape


def _faces(shape):
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    ex = TopExp_Explorer(shape, TopAbs_FACE)
    while ex.More():
        yield TopoDS.Face(ex.Current())
        ex.Next()


def _bspline_of(face):
    """The Geom_BSplineSurface of a converted face (not periodic), or None."""
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.GeomAbs import GeomAbs_BezierSurface, GeomAbs_BSplineSurface
    from OCP.GeomConvert import GeomConvert

    ad = BRepAdaptor_Surface(face, False)
    kind = ad.GetType()
    if kind == GeomAbs_BSplineSurface:
        bs = ad.BSpline()
    elif kind == GeomAbs_BezierSurface:
        bs = GeomConvert.SurfaceToBSplineSurface_s(ad.Bezier())
    else:
        return None
    bs = bs.Copy()
    if bs.IsUPeriodic():
        bs.SetUNotPeriodic()
    if bs.IsVPeriodic():
        bs.SetVNotPeriodic()
    return bs


def _surface_arrays(bs):
    nu, nv = bs.NbUPoles(), bs.NbVPoles()
    ctrl = np.empty((nu, nv, 3))
    w = np.empty((nu, nv))
    for i in range(nu):
        for j in range(nv):
            p = bs.Pole(i + 1, j + 1)
            ctrl[i, j] = (p.X(), p.Y(), p.Z())
            w[i, j] = bs.Weight(i + 1, j + 1)
    ku = bs.UKnotSequence()
    kv = bs.VKnotSequence()
    ku = np.array([ku.Value(i) for i in range(ku.Lower(), ku.Upper() + 1)])
    kv = np.array([kv.Value(i) for i in range(kv.Lower(), kv.Upper() + 1)])
    return (bs.UDegree(), bs.VDegree()), ku, kv, ctrl, w


def _edge_params(edge, curve2d):
    """The parameters at which an edge's p-curve is sampled, in the wire's direction."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GCPnts import GCPnts_AbscissaPoint
    from OCP.TopAbs import TopAbs_REVERSED

    t0, t1 = curve2d.FirstParameter(), curve2d.LastParameter()
    try:
        length = GCPnts_AbscissaPoint.Length_s(BRepAdaptor_Curve(edge))
    except Exception:
        length = 0.0
    n = int(np.clip(length / 0.05, MIN_EDGE_POINTS, MAX_EDGE_POINTS))
    ts = np.linspace(t0, t1, n)
    return ts[::-1] if edge.Orientation() == TopAbs_REVERSED else ts


def _wire_polygon(wire, face, exact=None):
    """(k, 2) float64: a wire's p-curves, in order, as one (u, v) polygon.

    ``exact``: the face's Surface, where ``face`` is an analytic face converted: the points
    are then moved onto the edges' 3-D curves (:func:`_onto_edges`).
    """
    pieces, targets = _wire_points(wire, face, exact is not None)
    if exact is not None:
        _onto_edges(exact, pieces, targets)
    pts = [uv[:-1] for uv in pieces]
    return np.concatenate(pts) if pts else np.empty((0, 2))


def _wire_points(wire, face, targets=False):
    """A wire's edges' p-curve points, each (n, 2), and (``targets``) the points of the edges'
    3-D curves at the same parameters with the edge's tolerance, (n, 3) and float (None for
    a degenerate edge)."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d
    from OCP.BRepTools import BRepTools_WireExplorer
    from OCP.gp import gp_Pnt, gp_Pnt2d

    pieces, goals = [], []
    ex = BRepTools_WireExplorer(wire, face)
    while ex.More():
        edge = ex.Current()
        c2 = BRepAdaptor_Curve2d(edge, face)
        ts = _edge_params(edge, c2)
        pieces.append(_curve_points(c2, ts, gp_Pnt2d))
        goal = None
        if targets and not BRep_Tool.Degenerated_s(edge):
            goal = (_curve_points(BRepAdaptor_Curve(edge), ts, gp_Pnt), BRep_Tool.Tolerance_s(edge))
        goals.append(goal)
        ex.Next()
    return pieces, goals


def _curve_points(curve, ts, point_type):
    """(n, d) float64: a curve adaptor's points at the parameters ``ts``.

    Lines and non-periodic B-splines are evaluated here, from their own data: OCP offers one
    call a point (2.7 us, the trims' largest cost). A line gives OpenCascade's bits
    (``ElCLib``: location + u * direction, the same operations); a B-spline moves by
    rounding (OpenCascade evaluates a span's cached polynomial, here the basis). Other curves,
    and periodic B-splines (whose parameters may run past their knots), point by point.

    Parameters
    ----------
    curve : BRepAdaptor_Curve2d or BRepAdaptor_Curve
    ts : (n,) float64
    point_type : gp_Pnt2d or gp_Pnt
        The type of the curve's points.
    """
    from OCP.GeomAbs import GeomAbs_BSplineCurve, GeomAbs_Line

    kind = curve.GetType()
    if kind == GeomAbs_Line:
        line = curve.Line()
        loc, step = np.array(line.Location().Coord()), np.array(line.Direction().Coord())
        return ts[:, None] * step + loc
    if kind == GeomAbs_BSplineCurve:
        bs = curve.BSpline()
        if not bs.IsPeriodic():
            return _bspline_points(bs, ts)
    # map and Coord keep the Python around OCP's one call a point thin
    dim = 2 if point_type.__name__.endswith("2d") else 3
    return np.array(list(map(point_type.Coord, map(curve.Value, ts.tolist()))), np.float64).reshape(-1, dim)


def _bspline_points(bs, ts):
    """(n, d) float64: a non-periodic (rational) B-spline curve's points at ``ts``."""
    from ..basis import basis_rows

    n, k = bs.NbPoles(), bs.Degree()
    poles = np.array([bs.Pole(i).Coord() for i in range(1, n + 1)], np.float64)
    seq = bs.KnotSequence()
    knots = np.array([seq.Value(i) for i in range(seq.Lower(), seq.Upper() + 1)], np.float64)
    vals, first = basis_rows(np.ascontiguousarray(ts, np.float64), knots, k)
    idx = first[:, None] + np.arange(k + 1)
    if bs.IsRational():
        vals = vals * np.array([bs.Weight(i) for i in range(1, n + 1)])[idx]
        return np.einsum("mk,mkd->md", vals, poles[idx]) / vals.sum(axis=1)[:, None]
    return np.einsum("mk,mkd->md", vals, poles[idx])


#: Newton steps of :func:`_onto_edges`, and the residual (relative to the coordinates) a point
#: must reach to be moved (or its edge's tolerance, where that is more).
ONTO_STEPS, ONTO_RESIDUAL = 8, 1e-7


def _onto_edges(surf: Surface, pieces, targets):
    """Each edge's (u, v) points (``pieces``, in place) moved to where ``surf`` comes nearest
    the edge's 3-D curve at the same parameters (``targets``: (points, tolerance) or None).

    NurbsConvert approximates an analytic face's p-curves in the new parameters, within a
    tolerance it raises to match: soapbox.stp face 84's (a cylinder) ran 0.012 mm off its edge,
    which meets z 19.25 at 2 degrees, so the face's section ran on 0.3 mm past its
    neighbour's (a 0.7 eps bulge). Gauss-Newton on ``surf``, from the nearest point of the
    converted p-curve; a point that does not come within the edge's tolerance stays.
    """
    from scipy.spatial import cKDTree

    which = [i for i, t in enumerate(targets) if t is not None and len(t[0])]
    if not which:
        return
    start, goal, tol = [], [], []
    for i in which:
        uv = pieces[i]
        _, k = cKDTree(surf.evaluate(uv[:, 0], uv[:, 1])).query(targets[i][0])
        start.append(uv[k])
        goal.append(targets[i][0])
        tol.append(np.full(len(uv), targets[i][1]))
    x, goal, tol = np.concatenate(start), np.concatenate(goal), np.concatenate(tol)
    (u0, u1), (v0, v1) = surf.domain
    limit = ONTO_RESIDUAL * max(1.0, float(np.abs(goal).max()))
    for _ in range(ONTO_STEPS):
        s, su, sv = surf.derivatives(x[:, 0], x[:, 1])
        delta = _gauss_newton_step(su, sv, goal - s)
        x = np.c_[np.clip(x[:, 0] + delta[:, 0], u0, u1), np.clip(x[:, 1] + delta[:, 1], v0, v1)]
        if np.abs(delta).max() < 1e-12 * max(u1 - u0, v1 - v0):
            break
    done = np.linalg.norm(surf.evaluate(x[:, 0], x[:, 1]) - goal, axis=1) <= np.maximum(tol, limit)
    at = 0
    for i in which:
        n = len(pieces[i])
        pieces[i] = np.where(done[at:at + n, None], x[at:at + n], pieces[i])
        at += n


def _gauss_newton_step(su, sv, r):
    """(k, 2) float64: the least-squares (du, dv) with du su + dv sv nearest r, row by row.

    The 2 x 2 normal equations by Cramer's rule, in whole arrays (``np.linalg.solve`` on a
    stack of 2 x 2 systems cost more than the derivatives here); a row whose determinant is
    (numerically) zero does not move.
    """
    a, b, c = np.einsum("ki,ki->k", su, su), np.einsum("ki,ki->k", su, sv), np.einsum("ki,ki->k", sv, sv)
    p, q = np.einsum("ki,ki->k", su, r), np.einsum("ki,ki->k", sv, r)
    det = a * c - b * b
    ok = np.abs(det) > 1e-300
    det = np.where(ok, det, 1.0)
    return np.where(ok[:, None], np.c_[(c * p - b * q) / det, (a * q - b * p) / det], 0.0)


def _trims(face, exact=None):
    """The (u, v) trim loops of a face, the outer first; ``exact``: see :func:`_wire_polygon`."""
    from OCP.BRepTools import BRepTools
    from OCP.TopAbs import TopAbs_WIRE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    outer = BRepTools.OuterWire_s(face)
    loops = []
    if not outer.IsNull():
        loops.append(_wire_polygon(outer, face, exact))
    ex = TopExp_Explorer(face, TopAbs_WIRE)
    while ex.More():
        w = TopoDS.Wire(ex.Current())
        if not w.IsSame(outer):
            loops.append(_wire_polygon(w, face, exact))
        ex.Next()
    return [lp for lp in loops if len(lp) >= 3]


def _area(face):
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    props = GProp_GProps()
    try:
        BRepGProp.SurfaceProperties_s(face, props)
        return abs(props.Mass())
    except Exception:
        return float("nan")


def _convert(face, area=float("nan")):
    """NurbsConvert of one face, checked: (converted face, Geom_BSplineSurface).

    NurbsConvert folds a periodic face's parameter range into [0, period): a face whose range
    starts at or past the period (the second turn of the bottle's helical thread crest, split
    at 2 pi) comes out as a sliver of its last few micro-radians. Such a face is turned about
    the surface's axis until its range lies inside the period, its p-curves moved to match,
    and converted again. Only a face that can be turned is checked here (``area`` is
    OpenCascade's area of ``face``, measured where nan): a loss on any other face is the
    trimmed-area check's to catch, which is stricter, and the next route follows either way.
    """
    from OCP.BRepBuilderAPI import BRepBuilderAPI_NurbsConvert
    from OCP.TopoDS import TopoDS

    def attempt(f):
        conv = TopoDS.Face(BRepBuilderAPI_NurbsConvert(f, True).Shape())
        bs = _bspline_of(conv)
        if bs is None:
            raise ValueError("no B-spline surface after conversion")
        return conv, bs

    conv, bs = attempt(face)
    if _turnable(face) is None:
        return conv, bs
    a = area if np.isfinite(area) else _area(face)
    if not _kept_area(conv, a):
        turned = _turned_into_period(face)
        if turned is not None:
            conv, bs = attempt(turned)  # the same face turned: the same area
        if turned is None or not _kept_area(conv, a):
            raise ValueError("the conversion lost part of the face's parameter range")
    return conv, bs


def _kept_area(conv, area):
    """Whether a converted face keeps the area (its parameters may legitimately change)."""
    b = _area(conv)
    return not (np.isfinite(area) and np.isfinite(b)) or b >= 0.98 * area


def _turnable(face):
    """(basis surface, its location) of a face whose surface could be turned in u, else None."""
    from OCP.BRep import BRep_Tool
    from OCP.Geom import Geom_ElementarySurface, Geom_RectangularTrimmedSurface, Geom_SurfaceOfRevolution
    from OCP.TopLoc import TopLoc_Location

    loc = TopLoc_Location()
    surf = BRep_Tool.Surface_s(face, loc)
    basis = surf.BasisSurface() if isinstance(surf, Geom_RectangularTrimmedSurface) else surf
    if not isinstance(basis, (Geom_ElementarySurface, Geom_SurfaceOfRevolution)) or not basis.IsUPeriodic():
        return None
    return basis, loc


def _turned_into_period(face):
    """A copy of a u-periodic face, its surface turned so that its u range lies in (0, period)."""
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Copy
    from OCP.BRepTools import BRepTools
    from OCP.Geom import Geom_RectangularTrimmedSurface
    from OCP.gp import gp_Vec2d
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    copy = TopoDS.Face(BRepBuilderAPI_Copy(face).Shape())
    found = _turnable(copy)
    if found is None:
        return None
    basis, loc = found
    period = basis.UPeriod()
    u0, u1, v0, v1 = BRepTools.UVBounds_s(copy)
    if u1 - u0 >= period - 1e-9:
        return None
    # turning the surface by a about its axis maps parameter u to u - a
    a = u0 - 0.5 * (period - (u1 - u0))
    turned = basis.Copy()
    turned.Rotate(basis.Axis(), a)
    edges = []
    ex = TopExp_Explorer(copy, TopAbs_EDGE)
    while ex.More():
        e = TopoDS.Edge(ex.Current())
        if BRep_Tool.IsClosed_s(e, copy):
            return None  # a seam has two p-curves; a face split at its seams has none
        c = BRep_Tool.CurveOnSurface_s(e, copy, 0.0, 0.0).Copy()
        c.Translate(gp_Vec2d(-a, 0.0))
        edges.append((e, c, BRep_Tool.Tolerance_s(e), BRep_Tool.Range_s(e, copy)))
        ex.Next()
    b = BRep_Builder()
    b.UpdateFace(copy, Geom_RectangularTrimmedSurface(turned, u0 - a, u1 - a, v0, v1), loc, BRep_Tool.Tolerance_s(copy))
    for e, c, tol, (t0, t1) in edges:
        b.UpdateEdge(e, c, copy, tol)
        b.Range(e, copy, t0, t1)
    return copy


def _kind(face):
    from OCP.BRepAdaptor import BRepAdaptor_Surface

    return str(BRepAdaptor_Surface(face, False).GetType()).split(".")[-1].replace("GeomAbs_", "")


def _diagonal(shape):
    """The length of a shape's bounding-box diagonal (1 where it has none)."""
    from OCP.Bnd import Bnd_Box
    from OCP.BRepBndLib import BRepBndLib

    box = Bnd_Box()
    BRepBndLib.Add_s(shape, box)
    if box.IsVoid():
        return 1.0
    d = box.CornerMax().Distance(box.CornerMin())
    return d if np.isfinite(d) and d > 0 else 1.0


def _candidates(face, name, tolerance, area):
    """Surfaces for one face, best first, each lazily: (route, make() -> (Surface, deviation))."""
    def converted():
        conv, bs = _convert(face, area)
        deg, ku, kv, ctrl, w = _surface_arrays(bs)
        surf = Surface(deg, ku, kv, ctrl, w, name=name)
        # an analytic face's p-curves were approximated in the new parameters: moved back onto
        # the edges (a B-spline face keeps its own)
        exact = None if _bspline_of(face) is not None else surf
        loops, _ = repaired_loops(_trims(conv, exact))
        return replace(surf, trims=tuple(loops)), 0.0

    def own():
        bs = _bspline_of(face)
        if bs is None:
            raise ValueError("not a B-spline or Bezier face")
        deg, ku, kv, ctrl, w = _surface_arrays(bs)
        loops, _ = repaired_loops(_trims(face))
        return Surface(deg, ku, kv, ctrl, w, trims=tuple(loops), name=name), 0.0

    def interpolant():
        surf, dev = interpolate_face(face, tolerance, name)
        loops, _ = repaired_loops(_trims(face))
        return replace(surf, trims=tuple(loops)), dev

    # NurbsConvert first even for a B-spline face (whose surface it keeps): taking such a face's
    # own p-curves first (conv8, 1.3 s less on turbine.stp) moved the soapbox's trims, z 8.05
    # going 0.19 -> 0.52 eps against the exact section
    return ((FaceRoute.CONVERTED, converted), (FaceRoute.OWN_BSPLINE, own), (FaceRoute.INTERPOLANT, interpolant))


def face_surface(face, index, tolerance):
    """The Surface of one face, by the first route whose trimmed area matches the face's.

    Parameters
    ----------
    face : TopoDS_Face
    index : int
    tolerance : float
        Deviation bound for the interpolant fallback, source units.

    Returns
    -------
    surface : Surface or None
    route : FaceRoute
    issue : FaceIssue or None
        Why the face is skipped, or used with an area or a deviation out of tolerance.
    """
    kind = _kind(face)
    name = f"face {index}: {kind}"
    ref = face_area(face)
    best, errors = None, []
    for route, make in _candidates(face, name, tolerance, ref):
        try:
            surf, dev = make()
        except Exception as exc:  # OCC's exceptions are not Python's; try the next route
            errors.append(f"{route.value}: {str(exc) or type(exc).__name__}")
            continue
        err = area_error(surf, ref)
        if err <= AREA_TOLERANCE and dev <= tolerance:
            return surf, route, None
        errors.append(f"{route.value}: trimmed area {100 * err:.3g}% off" if err > AREA_TOLERANCE
                      else f"{route.value}: deviates {dev:.2g} from the surface")
        if best is None or (err, dev) < best[0]:
            best = ((err, dev), surf, route)
    zr = face_zrange(face)
    if best is None:
        return None, FaceRoute.SKIPPED, FaceIssue(index, kind, ref, "; ".join(errors), zr, True)
    return best[1], best[2], FaceIssue(index, kind, ref, "; ".join(errors), zr, False)


def shape_to_surfaces(shape, source="shape", issues=None, routes=None):
    """Trimmed B-spline surfaces of every face, and notes on the faces not used exactly.

    Parameters
    ----------
    shape : TopoDS_Shape
    source : str
        For the notes.
    issues : list, optional
        Gets a :class:`FaceIssue` per face skipped or used approximately.
    routes : list, optional
        Gets the :class:`FaceRoute` of every face, in order.

    Returns
    -------
    surfaces : list of Surface
    notes : list of str
    """
    from OCP.ShapeUpgrade import ShapeUpgrade_ShapeDivideClosed

    try:
        div = ShapeUpgrade_ShapeDivideClosed(shape)
        div.Perform()
        shape = div.Result()
    except Exception:
        pass  # convert as it is; faces that then fail are reported below
    tolerance = FALLBACK_DEVIATION * _diagonal(shape)
    issues = [] if issues is None else issues
    from dataclasses import replace

    from .assembly import face_bodies

    surfaces, body_of = [], face_bodies(shape)
    for k, face in enumerate(_faces(shape)):
        surf, route, issue = face_surface(face, k, tolerance)
        if surf is not None:
            surfaces.append(replace(surf, body=body_of[k]) if body_of[k] != surf.body else surf)
        if issue is not None:
            issues.append(issue)
        if routes is not None:
            routes.append(route)
    notes = []
    skipped = [i for i in issues if i.skipped]
    if skipped:
        area = sum(i.area for i in skipped if np.isfinite(i.area))
        faces = ", ".join(str(i.index) for i in skipped[:20])
        notes.append(f"{source}: skipped {len(skipped)} face(s) that could not be converted "
                     f"({faces}{' ...' if len(skipped) > 20 else ''}; {area:.4g} mm^2 in all)")
    for i in issues:
        if not i.skipped:
            notes.append(f"{source}: face {i.index} ({i.kind}) used approximately ({i.reason})")
    return surfaces, notes


def read_occ(path: Path) -> Model:
    shape = read_shape(path)
    issues = []
    surfaces, notes = shape_to_surfaces(shape, str(path), issues)
    if not surfaces:
        raise ModelError(f"{path}: no surfaces could be read" + (f" ({notes[0]})" if notes else ""))
    # the faces' notes are not kept: ``info`` lists the issues, ``slice`` warns with their layers
    return Model(surfaces, source=str(path), face_issues=tuple(issues))
