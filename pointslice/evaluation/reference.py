"""The exact reference region of a plane section, from OpenCascade's sections alone.

Each face that reaches the plane is cut by it on its own (``BRepAlgoAPI_Section``), so no
edge bridges a region the trims cut out of a face (the whole-shape section of an unsewn model
can). The edges are chained into loops by their end points, and each loop gets a sign: for
the faces of a solid, the solid's loops nest even-odd (a valid solid's section loops do not
cross); for faces in no solid (shells, sheets, the teapot's patches), the faces' own normals
say on which side of each edge the material lies, so a loop is an outer (+1) or a hole (-1),
with nesting depth as the fallback where the normals disagree along a loop. The region is
where the winding (the sum of the signs of the loops around a point) is positive, united over
the solids: interior walls (a spout passing into a body, a wall two touching solids share)
fall inside it and are not part of its outline. The candidate's contours are never used.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import shapely
from scipy.spatial import cKDTree

from ..planar import shoelace_area

#: Loops whose normal votes agree on less than this share of their length take their sign
#: from their nesting depth instead.
CONSISTENT_VOTE = 0.5
#: Snap grid for noding the loops (mm): edges of neighbouring faces meet only to within OCC's
#: tolerance.
SNAP = 1e-5
#: The widest gap (mm) between a solid's section ends that its edges' tolerance may close.
TOLERANCE_REACH = 0.5


@dataclass(frozen=True)
class Piece:
    """One section edge as a polyline.

    ``vote``: the length-weighted share of it with the material on its left (+) or right (-),
    from the face's normal; ``group``: the solid it bounds (-1: a face in no solid);
    ``faces``: the faces (indices in :class:`ExactSections`) its start and its end lie on
    (-1: not known).
    """

    points: np.ndarray  # (k, 2) float64
    vote: float
    weight: float
    group: int
    faces: tuple = (-1, -1)


@dataclass(frozen=True)
class Chain:
    """Pieces joined end to end. ``gap``: distance between its ends (0 for a loop);
    ``faces``: the faces its first and last points lie on (-1: not known)."""

    points: np.ndarray  # (k, 2) float64
    closed: bool
    vote: float
    weight: float
    group: int
    gap: float
    faces: tuple = (-1, -1)


@dataclass(frozen=True)
class Reference:
    """The exact answer for one plane.

    Attributes
    ----------
    z : float
    region : shapely geometry
        Where the winding is positive (empty for a sheet that encloses nothing).
    outline : list of (k, 2) float64
        The region's boundary rings, then the parts of open chains outside the region.
    loops, open_chains : int
        Closed loops and chains left open (a sheet's edge, a gap wider than the join tolerance).
    max_gap : float
        The widest gap of an open chain (between its own ends), mm.
    solid_open : int
        Open chains on the faces of a solid: OpenCascade's section missed a piece of a face
        (a solid's section is closed), so the reference is incomplete there.
    """

    z: float
    region: object
    outline: list
    loops: int
    open_chains: int
    max_gap: float
    solid_open: int = 0


def _polyline(edge, deflection, z=None):
    """(k, 2) points of a section edge every ``deflection`` and its curve; the points None
    where there are fewer than two, or (given ``z``) where the edge leaves the plane z by
    more than ``deflection``: an edge of the shape lying within its tolerance of the plane
    comes back from the section as it is (spring.igs's ground end at z 0.0183, whose edges'
    tolerance of 0.074 mm reaches the plane z 0.05), where the faces cross the plane elsewhere."""
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.GCPnts import GCPnts_QuasiUniformDeflection

    curve = BRepAdaptor_Curve(edge)
    d = GCPnts_QuasiUniformDeflection(curve, deflection)
    if not d.IsDone() or d.NbPoints() < 2:
        return None, curve
    pts = np.array([(p.X(), p.Y(), p.Z()) for p in (d.Value(i) for i in range(1, d.NbPoints() + 1))])
    if z is not None and np.abs(pts[:, 2] - z).max() > deflection:
        return None, curve
    return pts[:, :2], curve


def _votes(edge, face, curve, pts):
    """Length-weighted vote (material left +) of a section edge from its face's normals."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepGProp import BRepGProp_Face
    from OCP.gp import gp_Pnt, gp_Vec

    prop = BRepGProp_Face(face)
    first, last = curve.FirstParameter(), curve.LastParameter()
    try:
        pcurve = BRep_Tool.CurveOnSurface_s(edge, face, first, last)
    except Exception:  # no p-curve: project instead
        pcurve = None
    vote, weight = 0.0, 0.0
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())
    for t in first + (last - first) * np.array([0.25, 0.5, 0.75]):
        p, tan = gp_Pnt(), gp_Vec()
        curve.D1(t, p, tan)
        if pcurve is not None:
            uv = pcurve.Value(t)
            u, v = uv.X(), uv.Y()
        else:
            from OCP.GeomAPI import GeomAPI_ProjectPointOnSurf

            proj = GeomAPI_ProjectPointOnSurf(p, BRep_Tool.Surface_s(face))
            if proj.NbPoints() == 0:
                continue
            u, v = proj.LowerDistanceParameters()
        q, n = gp_Pnt(), gp_Vec()
        prop.Normal(u, v, q, n)
        tx, ty = tan.X(), tan.Y()
        norm_t = np.hypot(tx, ty)
        if norm_t == 0:
            continue
        # outward normal to the right of the travel direction: the material is on the left
        side = (ty * n.X() - tx * n.Y()) / norm_t
        w = np.hypot(n.X(), n.Y()) / max(n.Magnitude(), 1e-300)
        vote += np.sign(side) * w
        weight += w
    if weight == 0:
        return 0.0, 0.0
    return length * vote / 3, length * weight / 3


#: (fuzzy value, approximation) tried in turn until a face's section has an edge: the plain
#: section finds nothing on some B-spline faces that the plane crosses (soapbox.stp face 68 at
#: z 14.75), where a fuzzy value of 1e-5 mm finds them.
SECTION_TRIES = ((0.0, False), (1e-5, False), (1e-5, True))


def _face_section(face, plane):
    """The edges of one face's section by a plane (list of TopoDS_Edge)."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Section
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    for fuzzy, approx in SECTION_TRIES:
        sec = BRepAlgoAPI_Section(face, plane, False)
        # a Boolean may raise the tolerances of its arguments in place, after which later
        # planes found nothing on some faces (spring.igs): leave the shape as it is
        sec.SetNonDestructive(True)
        if fuzzy:
            sec.SetFuzzyValue(fuzzy)
        sec.ComputePCurveOn1(True)
        sec.Approximation(approx)
        sec.Build()
        if not sec.IsDone():
            continue
        edges = []
        ex = TopExp_Explorer(sec.Shape(), TopAbs_EDGE)
        while ex.More():
            edges.append(TopoDS.Edge(ex.Current()))
            ex.Next()
        if edges:
            return edges
    return []


def _length(pieces):
    return sum(float(np.linalg.norm(np.diff(p.points, axis=0), axis=1).sum()) for p in pieces)


#: Parameter grid of the sampled section (faces OpenCascade's section finds nothing on): a
#: coarse one to see whether the plane crosses the face at all, then the fine one.
COARSE_GRID, FINE_GRID = 40, 300


def _grid_xyz(adaptor, u, v):
    from OCP.gp import gp_Pnt

    out = np.empty((len(u), len(v), 3))
    p = gp_Pnt()
    for i, a in enumerate(u):
        for j, b in enumerate(v):
            adaptor.D0(a, b, p)
            out[i, j] = p.X(), p.Y(), p.Z()
    return out


def _on_plane(adaptor, uv, z, iterations=4):
    """Newton steps along the height's gradient in (u, v): points of the surface at height z.

    Returns (k, 2) uv, (k, 3) xyz and (k, 3) surface normals (Su x Sv).
    """
    from OCP.gp import gp_Pnt, gp_Vec

    p, su, sv = gp_Pnt(), gp_Vec(), gp_Vec()
    uv = np.array(uv, float)
    xyz, nrm = np.empty((len(uv), 3)), np.empty((len(uv), 3))
    for k in range(len(uv)):
        a, b = uv[k]
        for _ in range(iterations):
            adaptor.D1(a, b, p, su, sv)
            g = np.array([su.Z(), sv.Z()])
            gg = g @ g
            if gg < 1e-30 or abs(p.Z() - z) < 1e-10:
                break
            a, b = np.array([a, b]) - (p.Z() - z) * g / gg
        adaptor.D1(a, b, p, su, sv)
        uv[k] = a, b
        xyz[k] = p.X(), p.Y(), p.Z()
        n = su.Crossed(sv)
        nrm[k] = n.X(), n.Y(), n.Z()
    return uv, xyz, nrm


def sampled_section(face, z, group, deflection=5e-4):
    """Pieces of a face's section found on a parameter grid, for faces OpenCascade's section
    misses entirely (hammer.iges face 34 at z 187.25).

    The height on a ``FINE_GRID`` grid over the face's (u, v) bounds is contoured at ``z``
    (contourpy), each vertex is moved onto the surface at ``z`` by Newton steps, and the
    runs inside the face's trims (``BRepClass_FaceClassifier``) are kept, their ends moved
    onto the trim by bisection; chords are halved (in (u, v), the new vertex moved onto the
    surface at ``z``) until each lies within ``deflection`` (mm) of the section.
    """
    import contourpy
    from OCP.BRepAdaptor import BRepAdaptor_Surface
    from OCP.BRepClass import BRepClass_FaceClassifier
    from OCP.BRepTools import BRepTools
    from OCP.gp import gp_Pnt2d
    from OCP.TopAbs import TopAbs_OUT, TopAbs_REVERSED

    adaptor = BRepAdaptor_Surface(face)
    u0, u1, v0, v1 = BRepTools.UVBounds_s(face)
    coarse = _grid_xyz(adaptor, np.linspace(u0, u1, COARSE_GRID), np.linspace(v0, v1, COARSE_GRID))[..., 2]
    if coarse.min() > z or coarse.max() < z:
        return []
    u, v = np.linspace(u0, u1, FINE_GRID), np.linspace(v0, v1, FINE_GRID)
    height = _grid_xyz(adaptor, u, v)[..., 2]
    lines = contourpy.contour_generator(x=v, y=u, z=height).lines(z)  # (v, u) columns
    classifier = BRepClass_FaceClassifier()
    tol = 1e-7 * max(u1 - u0, v1 - v0)

    def inside(a, b):
        classifier.Perform(face, gp_Pnt2d(a, b), tol)
        return classifier.State() != TopAbs_OUT

    sign = -1.0 if face.Orientation() == TopAbs_REVERSED else 1.0
    out = []
    for line in lines:
        uv = np.asarray(line)[:, ::-1]
        if len(uv) < 2:
            continue
        uv, xyz, nrm = _on_plane(adaptor, uv, z)
        keep = np.array([inside(a, b) for a, b in uv])
        # runs of inside vertices; each end moved onto the trim between it and its outside neighbour
        edges = np.flatnonzero(np.diff(np.r_[0, keep.astype(int), 0]))
        for s0, s1 in zip(edges[::2], edges[1::2]):
            run = [uv[s0:s1]]
            if s0 > 0:
                run.insert(0, _bisect(inside, uv[s0 - 1], uv[s0])[None])
            if s1 < len(uv):
                run.append(_bisect(inside, uv[s1], uv[s1 - 1])[None])
            ruv, rxyz, rn = _on_plane(adaptor, np.vstack(run), z)
            if len(ruv) < 2:
                continue
            ruv, rxyz, rn = _halve_chords(adaptor, ruv, rxyz, rn, z, deflection)
            pts = rxyz[:, :2]
            tan = np.gradient(pts, axis=0)
            side = (tan[:, 1] * rn[:, 0] - tan[:, 0] * rn[:, 1]) * sign
            w = np.hypot(rn[:, 0], rn[:, 1]) / np.maximum(np.linalg.norm(rn, axis=1), 1e-300)
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
            weight = w.mean() * seg
            out.append(Piece(pts, float(np.sign(side) @ w / len(w) * seg), float(weight), group))
    return out


def _halve_chords(adaptor, uv, xyz, nrm, z, deflection, rounds=12):
    """The run with a vertex put in the middle (in (u, v), then onto the surface at ``z``) of
    every chord farther than ``deflection`` from it, round by round: the grid's vertices lie on
    the section, its chords not (spring.igs face 5 at z 0.05: a grid step of 2.7 mm along the
    coil, 0.05 mm inside the arc of radius 17.5)."""
    for _ in range(rounds):
        muv, mxyz, mn = _on_plane(adaptor, 0.5 * (uv[:-1] + uv[1:]), z)
        off = np.linalg.norm(mxyz[:, :2] - 0.5 * (xyz[:-1, :2] + xyz[1:, :2]), axis=1)
        chord = np.linalg.norm(xyz[1:, :2] - xyz[:-1, :2], axis=1)
        # a middle vertex that Newton took elsewhere (off the chord by more than its length) is
        # no part of this chord's stretch
        bad = (off > deflection) & (off < chord)
        if not bad.any():
            break
        at = np.flatnonzero(bad) + 1
        uv, xyz, nrm = (np.insert(a, at, b[bad], axis=0) for a, b in ((uv, muv), (xyz, mxyz), (nrm, mn)))
    return uv, xyz, nrm


def _bisect(inside, out_uv, in_uv, steps=30):
    """The point of the segment from an outside to an inside (u, v) where the trim is."""
    a, b = np.asarray(out_uv, float), np.asarray(in_uv, float)
    for _ in range(steps):
        m = 0.5 * (a + b)
        if inside(*m):
            b = m
        else:
            a = m
    return b


class ExactSections:
    """Face-by-face plane sections of an OpenCascade shape, set up once per shape.

    Parameters
    ----------
    shape : TopoDS_Shape
    deflection : float
        Chordal deflection of the discretised section edges, mm.
    """

    def __init__(self, shape, deflection=5e-4):
        from OCP.Bnd import Bnd_Box
        from OCP.BRepBndLib import BRepBndLib
        from OCP.TopAbs import TopAbs_FACE, TopAbs_SOLID
        from OCP.TopExp import TopExp_Explorer
        from OCP.TopoDS import TopoDS

        self.deflection = deflection
        faces, groups = [], []
        solids = TopExp_Explorer(shape, TopAbs_SOLID)
        k = 0
        while solids.More():
            ex = TopExp_Explorer(solids.Current(), TopAbs_FACE)
            while ex.More():
                faces.append(TopoDS.Face(ex.Current()))
                groups.append(k)
                ex.Next()
            k += 1
            solids.Next()
        self.n_solids = k
        ex = TopExp_Explorer(shape, TopAbs_FACE, TopAbs_SOLID)  # faces in no solid
        while ex.More():
            faces.append(TopoDS.Face(ex.Current()))
            groups.append(-1)
            ex.Next()
        self.faces, self.groups = faces, np.array(groups, int)
        from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as ShapeMap

        self.shape = shape
        self.index = ShapeMap()
        for f in faces:
            self.index.Add(f)
        zr = np.empty((len(faces), 2))
        for i, f in enumerate(faces):
            box = Bnd_Box()
            BRepBndLib.Add_s(f, box, False)
            zr[i] = box.CornerMin().Z(), box.CornerMax().Z()
        self.z_range = zr
        self._tolerant = None
        self._near = {}
        self._edges = {}

    def tolerance_at(self, point, z, join):
        """The largest tolerance of the shape's edges and vertices within their tolerance (plus
        ``join``) of the point ``(x, y)`` in the plane ``z``, mm (0 where none is).

        OpenCascade's faces meet only to within their edges' tolerance: a swept solid's faces
        (spring.igs, edge tolerances up to 0.08 mm) cut by a plane give section edges whose
        ends lie that far apart where they cross a shared edge.
        """
        return max(self.edges_at(point, z, join).values(), default=0.0)

    def edges_at(self, point, z, join):
        """{edge: tolerance} of the shape's edges whose tolerance (plus ``join``) reaches the
        point ``(x, y)`` in the plane ``z`` (edges of tolerance over SNAP only; by index)."""
        from OCP.BRep import BRep_Tool
        from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
        from OCP.BRepExtrema import BRepExtrema_DistShapeShape
        from OCP.gp import gp_Pnt
        from OCP.TopAbs import TopAbs_EDGE
        from OCP.TopExp import TopExp_Explorer
        from OCP.TopoDS import TopoDS

        if self._tolerant is None:
            self._tolerant = []
            ex = TopExp_Explorer(self.shape, TopAbs_EDGE)
            while ex.More():
                edge = TopoDS.Edge(ex.Current())
                ex.Next()
                tol = BRep_Tool.Tolerance_s(edge)
                if tol > SNAP:
                    self._tolerant.append((edge, tol))
        key = (float(point[0]), float(point[1]), float(z), float(join))
        if key not in self._near:
            v = BRepBuilderAPI_MakeVertex(gp_Pnt(*key[:3])).Vertex()
            near = {}
            for k, (edge, tol) in enumerate(self._tolerant):
                d = BRepExtrema_DistShapeShape(v, edge)
                if d.IsDone() and d.Value() <= tol + join:
                    near[k] = tol
            self._near[key] = near
        return self._near[key]

    def boundary_crossings(self, i, z):
        """(k, 2) points where the 3D curves of face ``i``'s boundary edges cross the plane.

        A face's section ends where the plane crosses its boundary. On an unsewn file an edge's
        p-curve can lie far from its 3D curve (bearing.iges face 65: 2.2 mm, the edge's
        tolerance); the neighbouring faces' sections end on the 3D curve, and so must this one's.
        """
        from scipy.optimize import brentq

        out = []
        for curve, t, h in self._boundary(i):
            for j in np.flatnonzero(np.diff(np.sign(h - z)) != 0):
                # the crossing's parameter between two samples that straddle the plane
                m = brentq(lambda s, c=curve: c.Value(s).Z() - z, t[j], t[j + 1], xtol=1e-12)
                p = curve.Value(m)
                out.append((p.X(), p.Y()))
        return np.array(out, float).reshape(-1, 2)

    def _boundary(self, i, count=200):
        """(curve, parameters, heights) of each edge of face ``i``, sampled once."""
        from OCP.BRep import BRep_Tool
        from OCP.BRepAdaptor import BRepAdaptor_Curve
        from OCP.TopAbs import TopAbs_EDGE
        from OCP.TopExp import TopExp_Explorer
        from OCP.TopoDS import TopoDS

        if i not in self._edges:
            self._edges[i] = []
            ex = TopExp_Explorer(self.faces[i], TopAbs_EDGE)
            while ex.More():
                edge = TopoDS.Edge(ex.Current())
                ex.Next()
                if BRep_Tool.Degenerated_s(edge):  # a pole: no 3D curve
                    continue
                curve = BRepAdaptor_Curve(edge)
                t = np.linspace(curve.FirstParameter(), curve.LastParameter(), count)
                self._edges[i].append((curve, t, np.array([curve.Value(x).Z() for x in t])))
        return self._edges[i]

    def _true_to_boundary(self, i, z, own, join):
        """``own``, or face ``i``'s sampled section where that one's ends lie on the plane's
        crossings of the face's boundary (:meth:`boundary_crossings`) and ``own``'s do not
        (bearing.iges faces 39, 65, 181 at z 12.05, 11.25, 14.45: OpenCascade's section of
        the face follows the p-curves, up to 10 mm off)."""
        crossings = self.boundary_crossings(i, z)
        misses = _end_misses(own, crossings, join)
        if misses == 0:
            return own
        other = sampled_section(self.faces[i], z, int(self.groups[i]), self.deflection)
        if not other:
            return own
        # as many misses: the nearer (spring.igs face 0 at z 72.45, where OpenCascade's
        # section stops 7 to 10 mm short at a vertex whose tolerance reaches the plane, and
        # the sampled one 0.04 to 0.07 mm off the crossings, within the edges' tolerance)
        score = _end_misses(other, crossings, join)
        if score == misses:
            return other if _miss_distance(other, crossings, join) < _miss_distance(own, crossings, join) else own
        return other if score < misses else own

    def pieces(self, z, whole=False, boundary=None):
        """The section edges of every face the plane reaches, as :class:`Piece`s.

        Each face's own section (``BRepAlgoAPI_Section`` of the face, with fuzzy retries;
        sampled on its parameter grid where that finds nothing). With ``whole``, a face's
        edges are replaced by those the whole shape's section attributes to it (on its trimmed
        part) where those are longer: a face's own section can miss an edge (soapbox.stp face
        68 at z 15.35: 3 of its 4). Not by default: the whole shape's section splits edges
        where faces cross (the teapot's spout and body), which the chaining cannot pair.
        With ``boundary`` (the join tolerance, mm), a face's edges whose ends miss the plane's
        crossings of its boundary are replaced by its sampled section where that one's do not
        (:meth:`_true_to_boundary`).
        """
        from OCP.gp import gp_Dir, gp_Pln, gp_Pnt

        plane = gp_Pln(gp_Pnt(0, 0, float(z)), gp_Dir(0, 0, 1))
        out = []
        pad = 1e-7 * max(1.0, float(np.abs(self.z_range).max(initial=1.0)))
        hit = np.nonzero((self.z_range[:, 0] <= z + pad) & (self.z_range[:, 1] >= z - pad))[0]
        shape_edges = self._whole_section(plane) if whole else {}
        for i in hit:
            face, group = self.faces[i], int(self.groups[i])
            own = self._edge_pieces(_face_section(face, plane), face, group, z)
            if not own:
                own = sampled_section(face, z, group, self.deflection)
            other = self._edge_pieces(shape_edges.get(self.index.FindIndex(face), []), face, group, z)
            if _length(other) > 1.001 * _length(own) + 1e-6:
                own = other
            if boundary is not None:
                own = self._true_to_boundary(int(i), z, own, boundary)
            out += [replace(p, faces=(int(i), int(i))) for p in own]
        return out

    def _edge_pieces(self, edges, face, group, z):
        """:class:`Piece`s of the section edges that lie in the plane ``z`` (:func:`_polyline`)."""
        out = []
        for edge in edges:
            pts, curve = _polyline(edge, self.deflection, z)
            if pts is not None:
                vote, weight = _votes(edge, face, curve, pts)
                out.append(Piece(pts, vote, weight, group))
        return out

    def _whole_section(self, plane):
        """Face index (in ``self.index``) -> the whole shape's section edges on that face.

        An edge whose middle lies outside its face's trimmed part is left out: on an unsewn
        model the section can bridge a region the trims cut away (hammer.iges, the mouth of
        the claw's V-slot).
        """
        from OCP.BRep import BRep_Tool
        from OCP.BRepAdaptor import BRepAdaptor_Curve
        from OCP.BRepAlgoAPI import BRepAlgoAPI_Section
        from OCP.BRepClass import BRepClass_FaceClassifier
        from OCP.TopAbs import TopAbs_EDGE, TopAbs_OUT
        from OCP.TopExp import TopExp_Explorer
        from OCP.TopoDS import TopoDS, TopoDS_Face

        sec = BRepAlgoAPI_Section(self.shape, plane, False)
        sec.SetNonDestructive(True)
        sec.ComputePCurveOn1(True)
        sec.Approximation(False)
        sec.Build()
        out = {}
        if not sec.IsDone():
            return out
        ex = TopExp_Explorer(sec.Shape(), TopAbs_EDGE)
        while ex.More():
            edge = TopoDS.Edge(ex.Current())
            ex.Next()
            face = TopoDS_Face()
            if not sec.HasAncestorFaceOn1(edge, face):
                continue
            curve = BRepAdaptor_Curve(edge)
            t = 0.5 * (curve.FirstParameter() + curve.LastParameter())
            try:
                uv = BRep_Tool.CurveOnSurface_s(edge, face, curve.FirstParameter(), curve.LastParameter()).Value(t)
            except Exception:  # no p-curve: keep the edge
                uv = None
            if uv is not None and BRepClass_FaceClassifier(face, uv, 1e-7).State() == TopAbs_OUT:
                continue
            out.setdefault(self.index.FindIndex(face), []).append(edge)
        return out

    def cut_height(self, z, below):
        """``z``, or ``z - below`` where a flat face lies on the plane (within ``below``).

        A face in the plane has its whole boundary in the section, on top of the walls'
        edges there; pointslice takes such a face as above the plane (the layer shows the
        material below it), and so does the reference.
        """
        flat = (self.z_range[:, 1] - self.z_range[:, 0] < below) & (np.abs(self.z_range.mean(axis=1) - z) < below)
        return z - below if flat.any() else z

    def reference(self, z, join, below=None):
        """The :class:`Reference` at ``z``; section ends within ``join`` mm are joined.

        ``below``: how far under a flat face lying on the plane to cut instead (default
        ``join / 50``).
        """
        zc = self.cut_height(z, below or join / 50)
        pieces = self.pieces(zc)
        if any(not c.closed for c in chain_pieces(pieces, join)):
            pieces = self.pieces(zc, whole=True)
        if any(not c.closed for c in chain_pieces(pieces, join)):
            pieces = self.pieces(zc, whole=True, boundary=join)
        return build_reference(z, pieces, join, lambda a, b: self.on_faces(a, b, zc, 2 * join),
                               tolerance=lambda p: self.tolerance_at(p, zc, join),
                               edges=lambda p: self.edges_at(p, zc, join))

    def on_faces(self, a, b, z, tol):
        """Whether the chord from ``a`` to ``b`` in the plane ``z`` stays within ``tol`` of
        the shape's faces (points every ``tol / 2``, the middle first)."""
        from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
        from OCP.BRepExtrema import BRepExtrema_DistShapeShape
        from OCP.gp import gp_Pnt

        n = max(2, int(np.ceil(np.linalg.norm(b - a) / (tol / 2))))
        t = np.linspace(0, 1, n + 1)[1:-1]
        order = np.argsort(np.abs(t - 0.5))
        for x, y in (a + t[order, None] * (b - a)):
            v = BRepBuilderAPI_MakeVertex(gp_Pnt(float(x), float(y), float(z))).Vertex()
            d = BRepExtrema_DistShapeShape(v, self.shape)
            if not d.IsDone() or d.Value() > tol:
                return False
        return True


def _end_misses(pieces, crossings, tol):
    """How many of the pieces' ends lie farther than ``tol`` from every crossing (and from
    every other end: the face's own section joins there), plus how many crossings no end
    reaches."""
    if not pieces:
        return len(crossings)
    ends = np.array([[p.points[0], p.points[-1]] for p in pieces]).reshape(-1, 2)
    d = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    np.fill_diagonal(d, np.inf)
    joined = (d <= tol).any(axis=1)
    if not len(crossings):
        return int((~joined).sum())
    to_cross = np.linalg.norm(ends[:, None] - crossings[None], axis=2)
    missed_ends = (~joined & (to_cross.min(axis=1) > tol)).sum()
    return int(missed_ends + (to_cross.min(axis=0) > tol).sum())


def _miss_distance(pieces, crossings, tol):
    """How far (mm, summed) the ends :func:`_end_misses` counts lie from the nearest crossing,
    and the crossings it counts from the nearest end."""
    if not pieces or not len(crossings):
        return np.inf
    ends = np.array([[p.points[0], p.points[-1]] for p in pieces]).reshape(-1, 2)
    d = np.linalg.norm(ends[:, None] - ends[None], axis=2)
    np.fill_diagonal(d, np.inf)
    joined = (d <= tol).any(axis=1)
    to_cross = np.linalg.norm(ends[:, None] - crossings[None], axis=2)
    ends_off = to_cross.min(axis=1)[~joined]
    cross_off = to_cross.min(axis=0)
    return float(ends_off[ends_off > tol].sum() + cross_off[cross_off > tol].sum())


def chain_pieces(pieces, join):
    """Join pieces of the same group end to end, nearest ends first, within ``join`` mm.

    Returns a list of :class:`Chain`.
    """
    chains = []
    for g in sorted({p.group for p in pieces}):
        chains += _chain_group([p for p in pieces if p.group == g], join, g)
    return chains


def _chain_group(pieces, join, group, accept=None, distinct_faces=False):
    """Chains of one group's pieces; with ``distinct_faces``, two ends on one and the same face
    are never joined (a chord from a face to itself runs along its own free edge)."""
    n = len(pieces)
    if n == 0:
        return []
    ends = np.array([[p.points[0], p.points[-1]] for p in pieces]).reshape(-1, 2)  # 2i start, 2i+1 end
    end_face = np.array([p.faces for p in pieces], int).reshape(-1)
    pairs = np.array(sorted(cKDTree(ends).query_pairs(join)), int).reshape(-1, 2)
    d = np.linalg.norm(ends[pairs[:, 0]] - ends[pairs[:, 1]], axis=1)
    link = np.full(2 * n, -1)
    for a, b in pairs[np.argsort(d, kind="stable")]:
        if distinct_faces and end_face[a] >= 0 and end_face[a] == end_face[b]:
            continue
        if link[a] < 0 and link[b] < 0 and (accept is None or accept(ends[a], ends[b])):
            link[a], link[b] = b, a
    seen = np.zeros(n, bool)
    out = []
    # open chains first (start from a free end), then what is left is loops
    starts = [e for e in range(2 * n) if link[e] < 0] + list(range(0, 2 * n, 2))
    for e0 in starts:
        if seen[e0 // 2]:
            continue
        parts, vote, weight, e = [], 0.0, 0.0, e0
        closed = False
        first_face = end_face[e0]
        while True:
            i = e // 2
            seen[i] = True
            forward = e % 2 == 0  # entered at its start: walk it forwards
            p = pieces[i]
            parts.append(p.points if forward else p.points[::-1])
            vote += p.vote if forward else -p.vote
            weight += p.weight
            other = e + 1 if forward else e - 1
            last_face = end_face[other]
            nxt = link[other]
            if nxt < 0:
                break
            if seen[nxt // 2]:
                closed = nxt == e0
                break
            e = nxt
        pts = np.vstack(parts)
        gap = float(np.linalg.norm(pts[0] - pts[-1]))
        if closed:
            pts = np.vstack([pts, pts[:1]])
        out.append(Chain(pts, closed, vote, weight, group, 0.0 if closed else gap,
                         (int(first_face), int(last_face))))
    return out




def _inside(loop, pts):
    """(m,) bool: even-odd inside test of points against a closed polyline."""
    from matplotlib.path import Path

    return Path(loop, closed=True).contains_points(pts) if len(pts) else np.zeros(0, bool)


def _depths(loops):
    """Nesting depth of each loop: how many of the others contain a point of it."""
    depth = np.zeros(len(loops), int)
    reps = np.array([lb[len(lb) // 3] for lb in loops])
    for a, la in enumerate(loops):
        inside = _inside(la, reps)
        inside[a] = False
        depth += inside
    return depth


def _winding_region(loops, signs):
    """The union of the faces of the loops' arrangement where sum(sign x inside) > 0."""
    if not loops:
        return shapely.GeometryCollection()
    lines = shapely.set_precision(shapely.MultiLineString(loops), SNAP)
    faces = shapely.get_parts(shapely.polygonize([shapely.node(lines)]))
    if not len(faces):
        return shapely.GeometryCollection()
    reps = np.array([f.point_on_surface().coords[0] for f in faces])
    w = np.zeros(len(faces))
    for loop, s in zip(loops, signs):
        w += s * _inside(loop, reps)
    keep = faces[w > 0.5]
    return shapely.make_valid(shapely.union_all(keep)) if len(keep) else shapely.GeometryCollection()


def loop_signs(chains):
    """+1 (outer) or -1 (hole) per closed chain of faces in no solid, and the normals' sense.

    Returns
    -------
    signs : (k,) float64
    flip : float
        -1 where the outermost loops' normals point inwards (then every vote is read reversed).
    """
    loops = [c.points for c in chains]
    areas = np.array([shoelace_area(p) for p in loops])
    votes = np.array([c.vote / c.weight if c.weight > 0 else 0.0 for c in chains])
    signs = np.sign(votes) * np.sign(areas)
    depth = _depths(loops)
    top = depth == 0
    length = np.array([np.linalg.norm(np.diff(p, axis=0), axis=1).sum() for p in loops])
    flip = 1.0
    if (length * signs)[top].sum() < 0:
        # the outermost loops say hole: the sheets' normals point inwards throughout
        signs, flip = -signs, -1.0
    weak = np.abs(votes) < CONSISTENT_VOTE
    signs[weak] = np.where(depth[weak] % 2 == 0, 1.0, -1.0)
    signs[top] = 1.0  # nothing around it to be a hole in
    return signs, flip


def bridge_chains(chains, reach, accept):
    """Join the ends of open chains of faces in no solid (nearest first, up to ``reach``
    apart) where ``accept`` says the straight chord between them lies on the model (within eps
    of its faces), and the two ends lie on different faces: a chord from a face's section back
    to the same face runs along that face's own free edge, where a sheet ends (the apex of
    sunglasses_lens.igs at z 19.95: the plane cuts the sheet in an arc whose ends lie on its
    trimmed edge, and the sheet's edge is no part of the section)."""
    # only faces in no solid: a solid's section is closed unless OpenCascade missed a piece,
    # and a chord over a face lying within eps of the plane (spring.igs's ground end at
    # z 0.05) stays near the faces wherever it runs
    closed = [c for c in chains if c.closed or c.group >= 0]
    opened = [c for c in chains if not c.closed and c.group < 0]
    out = []
    for g in sorted({c.group for c in opened}):
        mine = [Piece(c.points, c.vote, c.weight, g, c.faces) for c in opened if c.group == g]
        out += _chain_group(mine, reach, g, accept, distinct_faces=True)
    return closed + out


def within_tolerance(chains, join, tolerance, reach, edges=None):
    """Join the ends of a solid's open chains that lie within ``join`` plus the shape's own
    tolerance at each end (``tolerance(point)``, mm) of each other, or (``edges(point)``: the
    tolerant edges that reach the point) within the tolerance of one same edge, nearest first,
    at most ``reach`` apart: the faces meet there as far as OpenCascade's edges say they do.

    One edge: where the edge rises slowly through the plane, its tolerance in 3D is many times
    that in the plane (spring.igs's seam at z 0.05 and 72.45, tolerance 0.053 to 0.079 mm: the
    two faces' sections end 0.1 to 0.2 mm apart, each end within the seam's tolerance).
    """
    opened = [c for c in chains if not c.closed and c.group >= 0]
    if not opened:
        return chains
    rest = [c for c in chains if c.closed or c.group < 0]
    known = {}

    def tol(p):
        key = (float(p[0]), float(p[1]))
        if key not in known:
            known[key] = tolerance(p)
        return known[key]

    out = []
    for g in sorted({c.group for c in opened}):
        mine = [Piece(c.points, c.vote, c.weight, g, c.faces) for c in opened if c.group == g]
        out += _chain_group(mine, reach, g, lambda a, b: np.linalg.norm(a - b) <= join + tol(a) + tol(b)
                            or (edges is not None and bool(edges(a).keys() & edges(b).keys())))
    return rest + out


def build_reference(z, pieces, join, accept=None, reach=np.inf, tolerance=None, edges=None):
    """:class:`Reference` from the section pieces of one plane.

    ``accept(a, b)``: whether the ends ``a`` and ``b`` of open chains may be joined by a
    straight chord (an unsewn model whose faces meet within eps: hammer.iges at z 192.15,
    under a face 0.8 degrees off the plane, where the faces' sections end 12.9 mm apart);
    ``reach`` bounds the chord's length. ``tolerance(point)``: the shape's own tolerance
    there (mm), within which a solid's open chains are joined (:func:`within_tolerance`), as
    are two ends that ``edges(point)`` (a mapping of the tolerant edges that reach the point)
    finds on one edge.
    """
    chains = chain_pieces(pieces, join)
    if tolerance is not None and any(not c.closed and c.group >= 0 for c in chains):
        chains = within_tolerance(chains, join, tolerance, TOLERANCE_REACH, edges)
    if accept is not None and any(not c.closed for c in chains):
        chains = bridge_chains(chains, min(reach, 1e6), accept)
    closed = [c for c in chains if c.closed and len(c.points) >= 4]
    regions, flip = [], 1.0
    for g in sorted({c.group for c in closed}):
        mine = [c for c in closed if c.group == g]
        if g >= 0:  # a solid: its loops nest even-odd
            signs = np.where(_depths([c.points for c in mine]) % 2 == 0, 1.0, -1.0)
        else:
            signs, flip = loop_signs(mine)
        regions.append(_winding_region([c.points for c in mine], signs))
    region = polygons_of(shapely.union_all(regions)) if regions else shapely.GeometryCollection()
    opened = [c for c in chains if not c.closed]
    region = _tube_ends(region, opened, flip)
    outline = region_rings(region)
    for c in opened:
        line = shapely.LineString(c.points)
        rest = line.difference(region) if not region.is_empty else line
        for part in shapely.get_parts(rest):
            if part.geom_type == "LineString" and len(part.coords) >= 2:
                outline.append(np.asarray(part.coords))
    max_gap = max((c.gap for c in opened), default=0.0)
    solid_open = sum(c.group >= 0 for c in opened)
    return Reference(float(z), region, outline, len(closed), len(opened), max_gap, solid_open)


def polygons_of(geom):
    """The polygons of a geometry, made valid (lines and points left by make_valid dropped)."""
    geom = shapely.make_valid(geom)
    parts = [g for g in shapely.get_parts(geom) if g.geom_type in ("Polygon", "MultiPolygon")]
    return shapely.union_all(parts) if parts else shapely.GeometryCollection()


def _tube_ends(region, opened, flip):
    """Add what open chains enclose where both their ends lie inside the region.

    A tube passing into a body and ending inside it (the teapot's handle and spout) is cut
    near its end into an arc whose ends lie in the body: the arc and the body's material
    enclose the part of the tube outside the body. The arc is closed by its chord (inside the
    body) and added where its normals say the material is inside it.
    """
    if region.is_empty or not opened:
        return region
    ends = np.array([[c.points[0], c.points[-1]] for c in opened]).reshape(-1, 2)
    inside = shapely.contains_xy(region, ends[:, 0], ends[:, 1]).reshape(-1, 2).all(axis=1)
    add = []
    for c, ok in zip(opened, inside):
        if not ok or c.weight == 0 or len(c.points) < 3:
            continue
        loop = np.vstack([c.points, c.points[:1]])
        if flip * np.sign(c.vote) * np.sign(shoelace_area(loop)) > 0:
            add.append(polygons_of(shapely.Polygon(loop)))
    return polygons_of(shapely.union_all([region, *add])) if add else region


def region_rings(region):
    """(k, 2) arrays of every exterior and interior ring of a (Multi)Polygon."""
    rings = []
    for g in shapely.get_parts(region):
        if g.geom_type != "Polygon" or g.is_empty:
            continue
        rings += [np.asarray(r.coords) for r in (g.exterior, *g.interiors)]
    return rings
