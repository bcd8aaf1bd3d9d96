"""Rhino trims: closed trimmed Breps built with rhino3dm, read back through pointslice.

Each solid is written to a .3dm file and read back; its rebuilt (u, v) loops must be closed,
simple and oriented, and a few layers sliced from it must be closed contours whose regions
have the analytic section's area. Solids with seams and poles in different places and at
several orientations; for faces trimmed by curves that are not iso-lines (which rhino3dm has
no way to build), the Brep's loops are given as rhino3dm curves on a rhino3dm surface.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import shapely
from scipy.integrate import quad
from scipy.optimize import brentq

from pointslice import slice_model
from pointslice.export.regions import layer_polygons
from pointslice.model import Model, Surface
from pointslice.model.rhino import (
    LoopProblem,
    face_loops,
    nurbs_to_surface,
    read_3dm,
    rebuild_loop,
    sample_trims,
    surface_topology,
)
from pointslice.model.trims import trim_region
from pointslice.planar import shoelace_area

r = pytest.importorskip("rhino3dm", reason="needs the rhino extra: pip install 'pointslice[rhino]'")

EPS = 0.05
TOL = 1e-3  # the files' absolute tolerance (rhino3dm's default)
P = r.Point3d


# -- building solids ---------------------------------------------------------------------------
def revolve(points, start=0.0, caps=(True, True), line=False):
    """A closed solid of revolution about z of a profile in the (x, z) plane, capped."""
    crv = r.LineCurve(P(*points[0]), P(*points[1])) if line else r.NurbsCurve.Create(False, 3, [P(*p) for p in points])
    rs = r.RevSurface.Create(crv, r.Line(P(0, 0, 0), P(0, 0, 1)), start, start + 2 * np.pi)
    return r.Brep.CreateFromRevSurface(rs, *caps), crv


def torus(big, small, start=0.0, seam_v=0.0):
    """A torus about z; ``start`` and ``seam_v`` move its two seams."""
    crv = r.NurbsCurve.CreateFromCircle(r.Circle(P(0, 0, 0), small))
    crv.Rotate(np.pi / 2, r.Vector3d(1, 0, 0), P(0, 0, 0))  # into the (x, z) plane
    crv.Translate(r.Vector3d(big, 0, 0))
    if seam_v:
        crv.ChangeClosedCurveSeam(crv.Domain.T0 + seam_v)
    rs = r.RevSurface.Create(crv, r.Line(P(0, 0, 0), P(0, 0, 1)), start, start + 2 * np.pi)
    return r.Brep.CreateFromRevSurface(rs, False, False)


def rotation(angle, axis):
    return r.Transform.Rotation(angle, r.Vector3d(*axis), P(0, 0, 0))


def rotated(brep, angle, axis=(1, 0, 0)):
    b = brep.Duplicate()
    b.Transform(rotation(angle, axis))
    return b


def write(tmp_path, name, *breps):
    f = r.File3dm()
    f.Settings.ModelUnitSystem = r.UnitSystem.Millimeters
    for b in breps:
        f.Objects.AddBrep(b)
    path = tmp_path / f"{name}.3dm"
    assert f.Write(str(path), 7)
    return path


# -- analytic sections ---------------------------------------------------------------------------
def disk_cut(rho, delta):
    """Area of a disk of radius rho on the side of a line at signed distance delta from its centre
    that holds the centre when delta > 0."""
    if delta >= rho:
        return np.pi * rho**2
    if delta <= -rho:
        return 0.0
    return rho**2 * np.arccos(-delta / rho) + delta * np.sqrt(rho**2 - delta**2)


def torus_section(big, small, axis_up):
    """Area of a torus's section by the plane z = h: axis vertical (an annulus) or along y."""
    def area(h):
        if axis_up:
            if abs(h) >= small:
                return 0.0
            w = np.sqrt(small**2 - h**2)
            return np.pi * ((big + w) ** 2 - (big - w) ** 2)
        # (sqrt(x^2 + h^2) - big)^2 + y^2 <= small^2: integrate the chord in y over x
        def chord(x):
            d = small**2 - (np.hypot(x, h) - big) ** 2
            return 2 * np.sqrt(d) if d > 0 else 0.0
        reach = big + small
        return 2 * quad(chord, 0, reach, limit=200, points=[np.sqrt(max((big - small) ** 2 - h**2, 0)),
                                                            np.sqrt(max(big**2 - h**2, 0))])[0]
    return area


def profile_radius(crv):
    """Radius of a solid of revolution about z at height h, from its profile curve (x, z)."""
    t0, t1 = crv.Domain.T0, crv.Domain.T1

    def area(h):
        t = brentq(lambda s: crv.PointAt(s).Z - h, t0, t1)
        return np.pi * crv.PointAt(t).X ** 2
    return area


# -- checking --------------------------------------------------------------------------------------
def rebuilt_loops(path):
    """(face index, is outer, RebuiltLoop) for every loop of every Brep face in a file."""
    f = r.File3dm.Read(str(path))
    out = []
    for obj in f.Objects:
        brep = obj.Geometry
        for i in range(len(brep.Faces)):
            face = brep.Faces[i]
            surf = nurbs_to_surface(face.ToNurbsSurface())
            topo = surface_topology(surf, TOL)
            for k, lp in enumerate([face.OuterLoop] + [q for q in face.Loops if q.LoopType == r.BrepLoopType.Inner]):
                out.append((i, k == 0, rebuild_loop(surf, topo, sample_trims(brep, lp), k == 0)))
    return out


def assert_loops_valid(loops):
    for face, outer, res in loops:
        assert res.ok, (face, res.problems)
        uv = res.uv
        assert len(uv) >= 3
        assert shapely.LinearRing(uv).is_simple, face
        assert (shoelace_area(uv) > 0) == outer, face  # outer counter-clockwise, holes clockwise


def assert_sections(res, area_at, max_rel=0.01):
    """Every contour closed; each layer's region has the analytic area (within eps of the outline)."""
    dz = res.model.translate[2]
    checked = 0
    for layer in res.layers:
        assert layer.contours, layer.index
        assert all(c.closed for c in layer.contours), (layer.index, layer.z)
        region = layer_polygons(layer, EPS / 20)
        want = area_at(layer.z - dz)
        # the outline is within eps/4 of the true one, almost everywhere
        slack = max(max_rel * want, region.length * EPS / 8)
        assert abs(region.area - want) < slack, (layer.index, layer.z - dz, region.area, want)
        checked += 1
    assert checked >= 3


# -- primitive solids, written and read back -------------------------------------------------------
def test_cylinder_at_three_orientations(tmp_path):
    rad, height = 1.5, 3.0
    base = r.Brep.CreateFromCylinder(r.Cylinder(r.Circle(P(0, 0, 0), rad), height), True, True)
    # upright: discs; on its side: rectangles 2 sqrt(R^2 - h^2) x height; tilted: see below
    cases = [
        (base, lambda h: np.pi * rad**2),
        (rotated(base, np.pi / 2), lambda h: 2 * np.sqrt(max(rad**2 - h**2, 0)) * height),
    ]
    for k, (brep, area) in enumerate(cases):
        path = write(tmp_path, f"cyl{k}", brep)
        assert_loops_valid(rebuilt_loops(path))
        res = slice_model(str(path), layer_height=0.6, epsilon=EPS, jobs=1)
        assert not res.model.notes
        assert_sections(res, area)
    # tilted 0.5 rad: planes that cut the side only give ellipses pi R^2 / cos(tilt)
    tilt = 0.5
    path = write(tmp_path, "cyl_tilted", rotated(base, tilt))
    assert_loops_valid(rebuilt_loops(path))
    res = slice_model(str(path), layer_height=0.6, epsilon=EPS, jobs=1)
    dz = res.model.translate[2]
    low, high = rad * np.sin(tilt), height * np.cos(tilt) - rad * np.sin(tilt)
    middle = [lay for lay in res.layers if low + 0.1 < lay.z - dz < high - 0.1]
    assert middle
    for layer in res.layers:
        assert layer.contours and all(c.closed for c in layer.contours), layer.index
    for layer in middle:
        assert layer_polygons(layer, EPS / 20).area == pytest.approx(np.pi * rad**2 / np.cos(tilt), rel=0.01)


def test_sphere_poles_and_seam_in_several_places(tmp_path):
    rad = 1.6
    sphere = r.Brep.CreateFromSphere(r.Sphere(P(0, 0, 0), rad))
    for k, (angle, axis) in enumerate([(0.0, (1, 0, 0)), (np.pi / 2, (1, 0, 0)), (0.7, (1, 1, 0)), (2.0, (0, 0, 1))]):
        path = write(tmp_path, f"sphere{k}", rotated(sphere, angle, axis))
        loops = rebuilt_loops(path)
        assert_loops_valid(loops)
        (_, _, res), = loops  # one face: singular trim, seam, singular trim, seam
        assert abs(shoelace_area(res.uv)) == pytest.approx(2 * np.pi * np.pi * rad**2, rel=1e-3)  # the whole domain
        out = slice_model(str(path), layer_height=0.7, epsilon=EPS, jobs=1)
        assert_sections(out, lambda h: np.pi * max(rad**2 - h**2, 0.0))
    # a reversed face (normals inward) keeps its loops in the surface's own sense
    flipped = sphere.Duplicate()
    flipped.Flip()
    assert flipped.Faces[0].OrientationIsReversed
    path = write(tmp_path, "flipped", flipped)
    assert_loops_valid(rebuilt_loops(path))
    assert not read_3dm(path).notes


def test_cone_apex_is_a_pole(tmp_path):
    rad, height = 1.5, 2.5
    cone, _ = revolve([(rad, 0, 0), (0, 0, height)], start=0.6, caps=(True, False), line=True)
    for k, flip in enumerate((0.0, np.pi)):  # apex up, then apex down
        path = write(tmp_path, f"cone{k}", rotated(cone, flip))
        assert_loops_valid(rebuilt_loops(path))
        out = slice_model(str(path), layer_height=0.5, epsilon=EPS, jobs=1)
        if flip:
            area = lambda h: np.pi * (rad * (1 + h / height)) ** 2  # noqa: E731 - apex at z = -height
        else:
            area = lambda h: np.pi * (rad * (1 - h / height)) ** 2  # noqa: E731
        assert_sections(out, area, max_rel=0.02)


def test_torus_two_seams(tmp_path):
    big, small = 1.6, 0.6
    for k, (start, seam_v, angle) in enumerate([(0.0, 0.0, 0.0), (2.0, 1.3, 0.0), (2.0, 1.3, np.pi / 2)]):
        path = write(tmp_path, f"torus{k}", rotated(torus(big, small, start, seam_v), angle))
        assert_loops_valid(rebuilt_loops(path))
        out = slice_model(str(path), layer_height=0.3 if angle == 0 else 0.8, epsilon=EPS, jobs=1)
        assert_sections(out, torus_section(big, small, axis_up=angle == 0), max_rel=0.02)


def test_capped_nurbs_profile_and_box(tmp_path):
    vase, profile = revolve([(1.2, 0, 0), (1.8, 0, 0.8), (0.9, 0, 1.6), (1.3, 0, 2.4)], start=0.4)
    path = write(tmp_path, "vase", vase)
    assert_loops_valid(rebuilt_loops(path))
    out = slice_model(str(path), layer_height=0.5, epsilon=EPS, jobs=1)
    assert_sections(out, profile_radius(profile))
    box = r.Brep.CreateFromBox(r.Box(r.BoundingBox(0, 0, 0, 3, 2, 1.5)))
    path = write(tmp_path, "box", rotated(box, np.pi / 2, (0, 1, 0)))
    assert_loops_valid(rebuilt_loops(path))
    out = slice_model(str(path), layer_height=0.6, epsilon=EPS, jobs=1)
    assert_sections(out, lambda h: 1.5 * 2.0)


# -- faces trimmed by curves that are not iso-lines ---------------------------------------------
class FakeBrep:
    """A Brep face's topology as rhino3dm shows it (loops of trims, each with an edge index and a
    reversal flag, edges as 3-D curves), over real rhino3dm curves: rhino3dm can read such
    faces from a file but has no way to build them."""

    def __init__(self, loops, mesh=None):
        self.Edges = []
        built = []
        for kind, trims in loops:
            out = []
            for crv, rev in trims:
                if crv is None:
                    out.append(SimpleNamespace(EdgeIndex=-1, IsReversed=False))
                    continue
                if crv not in self.Edges:
                    self.Edges.append(crv)
                out.append(SimpleNamespace(EdgeIndex=self.Edges.index(crv), IsReversed=rev))
            built.append(SimpleNamespace(LoopType=kind, Trims=out))
        self.face = SimpleNamespace(OuterLoop=built[0], Loops=built, GetMesh=lambda kind: mesh)


def sheared_circle(rad, z0, sx=0.0, sy=0.0, transform=None):
    """The ellipse where the plane z = z0 + sx x + sy y cuts the cylinder x^2 + y^2 = rad^2,
    starting on its seam (x = rad, y = 0) and running counter-clockwise about z."""
    c = r.NurbsCurve.CreateFromCircle(r.Circle(P(0, 0, 0), rad))
    t = r.Transform.Identity()
    t.M20, t.M21, t.M23 = sx, sy, z0
    c.Transform(t)
    if transform is not None:
        c.Transform(transform)
    return c


def cut_cylinder(rad, spin, edge_offset=0.0):
    """A cylinder cut by z = 1 + 0.3 x' (below) and z = 4 - 0.2 y' (above), (x', y') turned by
    ``spin`` about z against the seam: the side face, trimmed, and the two caps as Breps. With
    ``edge_offset`` the edges lie that far outside the side face (as within a file's tolerance)."""
    ca, sa = np.cos(spin), np.sin(spin)
    lo = (1.0, 0.3 * ca, 0.3 * sa)  # z0, sx, sy of the bottom plane
    hi = (4.0, 0.2 * sa, -0.2 * ca)
    side = r.Cylinder(r.Circle(P(0, 0, 0), rad), 5.0).ToNurbsSurface()
    bottom, top = sheared_circle(rad + edge_offset, *lo), sheared_circle(rad + edge_offset, *hi)
    seam = r.LineCurve(bottom.PointAtStart, top.PointAtStart)
    brep = FakeBrep([(r.BrepLoopType.Outer, [(bottom, False), (seam, False), (top, True), (seam, True)])])
    caps = []
    for (z0, sx, sy), crv in ((lo, bottom), (hi, top)):
        plane = r.Plane(P(0, 0, z0), r.Vector3d(1, 0, sx), r.Vector3d(0, 1, sy))
        caps.append(r.Brep.CreateTrimmedPlane(plane, crv))

    def area(h):  # at most one cut reaches each height
        for z0, sx, sy in (lo, hi):
            g = np.hypot(sx, sy)
            if abs(h - z0) <= g * rad:
                keep_below = z0 == hi[0]
                delta = (h - z0) / g if not keep_below else (z0 - h) / g
                return disk_cut(rad, delta)
        return np.pi * rad**2 if lo[0] < h < hi[0] else 0.0
    return side, brep, caps, area


def solid_model(tmp_path, name, faces, caps):
    """A model of rebuilt faces (surface, FakeBrep) plus cap Breps read from a file."""
    surfaces = list(read_3dm(write(tmp_path, name, *caps)).surfaces)
    notes = []
    for k, (ns, brep) in enumerate(faces):
        surf = nurbs_to_surface(ns, f"side {k}")
        loops, face_notes = face_loops(brep, brep.face, surf, TOL)
        notes += face_notes
        surfaces.append(Surface(surf.degree, surf.knots_u, surf.knots_v, surf.control, surf.weights, tuple(loops)))
    return Model(surfaces, source=name), notes


def assert_outer_loop_valid(surf, brep):
    """The face's outer loop rebuilt from its trims is closed, simple and oriented."""
    res = rebuild_loop(surf, surface_topology(surf, TOL), sample_trims(brep, brep.face.OuterLoop), True)
    assert_loops_valid([(0, True, res)])


def sliced_trimmed_solid(tmp_path, name, face, brep, caps, layer_height):
    """One trimmed face plus its caps as a .3dm solid: its outer loop checked, read back with
    no trim note, and sliced."""
    assert_outer_loop_valid(nurbs_to_surface(face), brep)
    model, notes = solid_model(tmp_path, name, [(face, brep)], caps)
    assert not notes
    return slice_model(model, layer_height=layer_height, epsilon=EPS, jobs=1)


@pytest.mark.parametrize("spin, offset", [(0.0, 0.0), (2.2, 0.0), (4.0, 0.6 * TOL)])
def test_cylinder_cut_by_oblique_planes(tmp_path, spin, offset):
    side, brep, caps, area = cut_cylinder(1.5, spin, offset)
    assert_sections(sliced_trimmed_solid(tmp_path, f"cut{spin}", side, brep, caps, 0.45), area)


def tilted_dome(rad, tilt, d, spin, collapsed=False):
    """The part of a sphere below the plane n . x = d, n tilted by ``tilt`` from z, and the flat
    disc closing it; ``spin`` turns the cut about z against the sphere's seam. The south pole's
    trim is singular (no edge), or with ``collapsed`` has an edge of zero length there."""
    sphere = r.Sphere(P(0, 0, 0), rad).ToNurbsSurface()
    surf = nurbs_to_surface(sphere)
    (u0, _), (v0, _) = surf.domain
    n = np.array([np.sin(tilt) * np.cos(spin), np.sin(tilt) * np.sin(spin), np.cos(tilt)])
    # where the seam meridian (u = u0) meets the plane: the cut circle starts there
    vc = brentq(lambda v: surf.evaluate([u0], [v])[0] @ n - d, v0, np.pi / 2)
    start = surf.evaluate([u0], [vc])[0]
    centre, rho = d * n, np.sqrt(rad**2 - d**2)
    xaxis = (start - centre) / rho
    yaxis = np.cross(n, xaxis)
    plane = r.Plane(P(*centre), r.Vector3d(*xaxis), r.Vector3d(*yaxis))
    circle = r.NurbsCurve.CreateFromCircle(r.Circle(P(0, 0, 0), rho))
    circle.Transform(r.Transform.PlaneToPlane(r.Plane.WorldXY(), plane))
    meridian = sphere.IsoCurve(1, u0).Trim(v0, vc)
    # south pole (singular), up the seam at u1, round the cut against u, down the seam at u0
    pole = None
    if collapsed:
        south = P(0, 0, -rad)
        pole = r.NurbsCurve.Create(False, 1, [south, south])
    brep = FakeBrep([(r.BrepLoopType.Outer, [(pole, False), (meridian, False), (circle, True), (meridian, True)])])
    cap = r.Brep.CreateTrimmedPlane(plane, circle)

    def area(h):
        ring = rad**2 - h**2
        if ring <= 0:
            return 0.0
        g = np.hypot(n[0], n[1])
        return disk_cut(np.sqrt(ring), (d - n[2] * h) / g)
    return sphere, brep, [cap], area


@pytest.mark.parametrize("tilt, spin, collapsed", [(0.4, 0.0, False), (0.4, 2.5, True), (1.1, 4.0, False)])
def test_sphere_cut_by_a_tilted_plane(tmp_path, tilt, spin, collapsed):
    sphere, brep, caps, area = tilted_dome(1.6, tilt, 0.5, spin, collapsed)
    assert_sections(sliced_trimmed_solid(tmp_path, f"dome{spin}", sphere, brep, caps, 0.5), area, max_rel=0.02)


# -- what the checks report ------------------------------------------------------------------------
def test_a_wrong_way_loop_is_reported_and_reversed(tmp_path):
    side, brep, caps, area = cut_cylinder(1.5, 0.0)
    # the same loop listed the other way round: clockwise, which openNURBS never writes
    outer = brep.face.OuterLoop
    flipped = [SimpleNamespace(EdgeIndex=t.EdgeIndex, IsReversed=not t.IsReversed) for t in outer.Trims[::-1]]
    brep.face.OuterLoop = brep.face.Loops[0] = SimpleNamespace(LoopType=outer.LoopType, Trims=flipped)
    model, notes = solid_model(tmp_path, "flipped", [(side, brep)], caps)
    assert len(notes) == 1 and LoopProblem.ORIENTATION.value in notes[0]
    (loop,) = model.surfaces[-1].trims
    assert shoelace_area(loop) > 0  # taken the right way round
    out = slice_model(model, layer_height=0.9, epsilon=EPS, jobs=1)
    assert_sections(out, area)


def test_render_mesh_agreement(tmp_path):
    """A render mesh of the trimmed face (an independent picture) agrees; one of the whole
    cylinder (the trims ignored) is reported."""
    rad = 1.5
    side, _, _, _ = cut_cylinder(rad, 0.0)
    surf = nurbs_to_surface(side)

    def cylinder_mesh(z_lo, z_hi, n=96):
        m = r.Mesh()
        a = np.linspace(0, 2 * np.pi, n, endpoint=False)
        for ang in a:  # bottom row then top row, on the cut planes
            x, y = rad * np.cos(ang), rad * np.sin(ang)
            m.Vertices.Add(x, y, z_lo(x, y))
            m.Vertices.Add(x, y, z_hi(x, y))
        for i in range(n):
            j = (i + 1) % n
            m.Faces.AddFace(2 * i, 2 * j, 2 * j + 1, 2 * i + 1)
        return m

    good = cylinder_mesh(lambda x, y: 1 + 0.3 * x, lambda x, y: 4 - 0.2 * y)
    whole = cylinder_mesh(lambda x, y: 0.0, lambda x, y: 5.0)  # area 5/3 of the face's
    moved = cylinder_mesh(lambda x, y: 1.8 + 0.3 * x, lambda x, y: 4.8 - 0.2 * y)  # same area, 0.8 up
    for mesh, words in ((good, None), (whole, "area"), (moved, "outside")):
        _, brep, _, _ = cut_cylinder(rad, 0.0)
        brep.face.GetMesh = lambda kind, m=mesh: m
        loops, notes = face_loops(brep, brep.face, surf, TOL)
        if words is None:
            assert not notes, notes
        else:
            assert len(notes) == 1 and LoopProblem.MESH.value in notes[0] and words in notes[0], notes


def test_hole_in_a_curved_face():
    """An inner loop of four iso-curves on the cut cylinder's side: rebuilt clockwise, and the
    trimmed region's 3-D area is the side's (2 pi R x 3, the cuts' tilts cancel) less the window's."""
    from pointslice.model.rhino import region_area

    rad = 1.5
    side, brep, _, _ = cut_cylinder(rad, 0.0)
    surf = nurbs_to_surface(side)
    (u0, u1), _ = surf.domain
    ua, ub, va, vb = u0 + 0.3 * (u1 - u0), u0 + 0.55 * (u1 - u0), 2.0, 3.0
    left, right = side.IsoCurve(1, ua).Trim(va, vb), side.IsoCurve(1, ub).Trim(va, vb)
    low, high = side.IsoCurve(0, va).Trim(ua, ub), side.IsoCurve(0, vb).Trim(ua, ub)
    # clockwise: up the left side, along the top, down the right side, back along the bottom
    hole = FakeBrep([(r.BrepLoopType.Inner, [(left, False), (high, False), (right, True), (low, True)])])
    outer = brep.face.OuterLoop
    edges = brep.Edges + hole.Edges
    inner = hole.face.OuterLoop
    inner.Trims = [SimpleNamespace(EdgeIndex=t.EdgeIndex + len(brep.Edges), IsReversed=t.IsReversed) for t in inner.Trims]
    brep.Edges = edges
    brep.face.Loops = [outer, inner]
    loops, notes = face_loops(brep, brep.face, surf, TOL)
    assert not notes, notes
    assert len(loops) == 2 and shoelace_area(loops[0]) > 0 > shoelace_area(loops[1])
    pa, pb = surf.evaluate([ua, ub], [va, va])
    angle = np.mod(np.arctan2(pb[1], pb[0]) - np.arctan2(pa[1], pa[0]), 2 * np.pi)
    want = 2 * np.pi * rad * 3.0 - rad * angle * (vb - va)
    region = trim_region(Surface(surf.degree, surf.knots_u, surf.knots_v, surf.control, surf.weights, tuple(loops)))
    assert region_area(surf, region) == pytest.approx(want, rel=2e-3)


def test_trim_region_keeps_only_polygons():
    """A loop with a spike (make_valid gives a polygon and a line) and a crossing hole: the
    region is a valid polygon, combined by even-odd, never a mixed collection."""
    spike = np.array([(0.25, 0.25), (0.75, 0.25), (0.75, 0.75), (0.25, 0.75), (0.25, 0.25), (0.0, 0.0)])
    bow = np.array([(0.3, 0.3), (0.4, 0.4), (0.4, 0.3), (0.3, 0.4)])  # two triangles of 0.0025
    flat = np.array([(0.5, 0.5), (0.6, 0.6), (0.7, 0.7)])  # no area at all
    base = Surface.bezier(np.array([[[0, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 1, 0]]], float))
    surf = Surface(base.degree, base.knots_u, base.knots_v, base.control, base.weights, trims=(spike, bow, flat))
    region = trim_region(surf)
    assert region.is_valid and region.geom_type in ("Polygon", "MultiPolygon")
    assert region.area == pytest.approx(0.25 - 2 * 0.0025)


def test_extrusion_of_a_periodic_curve(tmp_path):
    """An extruded periodic NURBS curve, capped: the side face's knots are unclamped (periodic)
    and its seam is where the curve starts; sections are the curve's area (upright) and that
    over cos(tilt) where a plane cuts the side only (tilted)."""
    t = np.linspace(0, 2 * np.pi, 9)[:-1]
    rho = 1 + 0.3 * np.cos(3 * t)
    crv = r.NurbsCurve.Create(True, 3, [P(1.6 * np.cos(a) * g, 1.2 * np.sin(a) * g, 0) for a, g in zip(t, rho)])
    dom = crv.Domain
    ring = [crv.PointAt(s) for s in np.linspace(dom.T0, dom.T1, 4000, endpoint=False)]
    area = shapely.Polygon([(p.X, p.Y) for p in ring]).area  # the profile's own area, from rhino3dm
    height, tilt = 2.5, 0.6
    brep = r.Extrusion.Create(crv, height, True).ToBrep(True)
    for k, angle in enumerate((0.0, tilt)):
        path = write(tmp_path, f"blob{k}", rotated(brep, angle))
        assert_loops_valid(rebuilt_loops(path))
        out = slice_model(str(path), layer_height=0.5, epsilon=EPS, jobs=1)
        assert not out.model.notes
        for layer in out.layers:
            assert layer.contours and all(c.closed for c in layer.contours), layer.index
        if angle == 0:
            assert_sections(out, lambda h: area)
            continue
        dz = out.model.translate[2]
        zs = np.array([p.Y * np.sin(angle) for p in ring])  # the base's heights once tilted
        reach = max(abs(zs.min()), zs.max())
        middle = [lay for lay in out.layers if reach + 0.1 < lay.z - dz < height * np.cos(angle) - reach - 0.1]
        assert middle
        for layer in middle:
            assert layer_polygons(layer, EPS / 20).area == pytest.approx(area / np.cos(angle), rel=0.01)


def test_poles_and_seam_in_v():
    """The tilted dome on its sphere with u and v swapped: the poles now free v and the seam is
    in v, and the loop (listed the other way round, as the swap mirrors the domain) is rebuilt
    counter-clockwise; its region's 3-D area is the zone's, 2 pi R (R + d)."""
    from pointslice.model.rhino import region_area

    rad, d = 1.6, 0.5
    sphere, brep, _, _ = tilted_dome(rad, 0.4, d, 2.5)
    s = nurbs_to_surface(sphere)
    swapped = Surface(s.degree[::-1], s.knots_v, s.knots_u, s.control.transpose(1, 0, 2), s.weights.T)
    topo = surface_topology(swapped, TOL)
    assert list(topo.closed) == [False, True] and {a for a, _, _ in topo.poles} == {1}  # v free
    loop = brep.face.OuterLoop
    loop.Trims = [SimpleNamespace(EdgeIndex=t.EdgeIndex, IsReversed=not t.IsReversed) for t in loop.Trims[::-1]]
    res = rebuild_loop(swapped, topo, sample_trims(brep, loop), True)
    assert_loops_valid([(0, True, res)])
    region = trim_region(Surface(swapped.degree, swapped.knots_u, swapped.knots_v, swapped.control,
                                 swapped.weights, (res.uv,)))
    assert region_area(swapped, region) == pytest.approx(2 * np.pi * rad * (rad + d), rel=2e-3)


def test_cut_crossing_the_seam_twice(tmp_path):
    """A sphere less the cap x . n > d around its seam: the cut circle crosses the seam twice,
    so the one loop has eight trims (two singular, four on the seam, two arcs) and the region
    is the domain less a notch on each side; the zone's area is 2 pi R (R + d)."""
    from pointslice.model.rhino import region_area

    rad, tilt, d = 1.6, 1.4, 0.8
    sphere = r.Sphere(P(0, 0, 0), rad).ToNurbsSurface()
    surf = nurbs_to_surface(sphere)
    (u0, _), (v0, v1) = surf.domain
    n = np.array([np.sin(tilt), 0.0, np.cos(tilt)])
    f = lambda v: surf.evaluate([u0], [v])[0] @ n - d  # noqa: E731 - the seam meridian against the plane
    top = v0 + (v1 - v0) * np.argmax([f(v) for v in np.linspace(v0, v1, 200)]) / 199
    va, vb = brentq(f, v0, top), brentq(f, top, v1)
    a, b = surf.evaluate([u0, u0], [va, vb])
    centre, rho = d * n, np.sqrt(rad**2 - d**2)
    xaxis = (a - centre) / rho
    yaxis = np.cross(n, xaxis)
    plane = r.Plane(P(*centre), r.Vector3d(*xaxis), r.Vector3d(*yaxis))
    circle = r.NurbsCurve.CreateFromCircle(r.Circle(P(0, 0, 0), rho))
    circle.Transform(r.Transform.PlaneToPlane(r.Plane.WorldXY(), plane))
    t0, t1 = circle.Domain.T0, circle.Domain.T1

    def angle(q):  # of a point about the circle's centre, from A, in [0, 2 pi)
        w = np.asarray(q, float) - centre
        return np.mod(np.arctan2(w @ yaxis, w @ xaxis), 2 * np.pi)

    point = lambda t: (lambda p: (p.X, p.Y, p.Z))(circle.PointAt(t))  # noqa: E731
    tb = brentq(lambda t: angle(point(t)) - angle(b), t0 + 1e-9 * (t1 - t0), t1 - 1e-9 * (t1 - t0))
    first, second = circle.Trim(t0, tb), circle.Trim(tb, t1)  # A -> B and B -> A
    first_negative_y = first.PointAt(0.5 * (first.Domain.T0 + first.Domain.T1)).Y < 0
    # the notch at u1 (y < 0) is run from A to B, the one at u0 (y > 0) from B to A
    at_u1 = (first, False) if first_negative_y else (second, True)
    at_u0 = (second, False) if first_negative_y else (first, True)
    low, high = sphere.IsoCurve(1, u0).Trim(v0, va), sphere.IsoCurve(1, u0).Trim(vb, v1)
    brep = FakeBrep([(r.BrepLoopType.Outer, [(None, False), (low, False), at_u1, (high, False),
                                             (None, False), (high, True), at_u0, (low, True)])])
    assert_outer_loop_valid(surf, brep)
    loops, notes = face_loops(brep, brep.face, surf, TOL)
    assert not notes
    region = trim_region(Surface(surf.degree, surf.knots_u, surf.knots_v, surf.control, surf.weights, tuple(loops)))
    assert region_area(surf, region) == pytest.approx(2 * np.pi * rad * (rad + d), rel=2e-3)
    model, notes = solid_model(tmp_path, "notched", [(sphere, brep)], [r.Brep.CreateTrimmedPlane(plane, circle)])

    def area(h):
        ring = rad**2 - h**2
        return disk_cut(np.sqrt(ring), (d - n[2] * h) / n[0]) if ring > 0 else 0.0
    assert_sections(slice_model(model, layer_height=0.7, epsilon=EPS, jobs=1), area, max_rel=0.02)


WRITE_WITH_MESH = """
import os, sys
import numpy as np
import rhino3dm as r
rad, height, top, path = 1.5, 3.0, float(sys.argv[1]), sys.argv[2]
brep = r.Brep.CreateFromCylinder(r.Cylinder(r.Circle(r.Point3d(0, 0, 0), rad), height), True, True)
mesh, n = r.Mesh(), 96
for a in np.linspace(0, 2 * np.pi, n, endpoint=False):
    mesh.Vertices.Add(rad * np.cos(a), rad * np.sin(a), 0.0)
    mesh.Vertices.Add(rad * np.cos(a), rad * np.sin(a), top)
for i in range(n):
    j = (i + 1) % n
    mesh.Faces.AddFace(2 * i, 2 * j, 2 * j + 1, 2 * i + 1)
side = [i for i in range(len(brep.Faces)) if brep.Faces[i].IsClosed(0) or brep.Faces[i].IsClosed(1)][0]
brep.Faces[side].SetMesh(mesh, r.MeshType.Render)
f = r.File3dm()
f.Objects.AddBrep(brep)
ok = f.Write(path, 7)
sys.stdout.flush()
os._exit(0 if ok else 1)  # rhino3dm 8 crashes freeing a Brep whose face mesh was set from Python
"""


@pytest.mark.parametrize("top, agrees", [(3.0, True), (1.5, False)])
def test_render_mesh_read_from_a_file(tmp_path, top, agrees):
    """A cylinder whose side face stores a render mesh: of the whole side (no note), or of its
    lower half only (the note names the face and the mesh)."""
    import subprocess
    import sys

    path = tmp_path / "meshed.3dm"
    subprocess.run([sys.executable, "-c", WRITE_WITH_MESH, str(top), str(path)], check=True, timeout=60)
    model = read_3dm(path)
    if agrees:
        assert not model.notes
    else:
        (note,) = model.notes
        assert "face 0" in note and LoopProblem.MESH.value in note


def cross_drilled(rad=1.5, height=3.0, drill=0.6, zd=1.5, n=400):
    """A cylinder about z drilled through along y: the side face with two holes, the drill's
    wall (closed, its seam on top) between the two curves where the cylinders meet, and the
    two discs. The meeting curves are NURBS through 400 of their points, starting on the
    drill's seam (within 1e-4 of both cylinders)."""
    th = np.linspace(0, 2 * np.pi, n)
    x, z = drill * np.sin(th), zd + drill * np.cos(th)

    def meet(sign):
        pts = [P(a, sign * np.sqrt(rad**2 - a**2), b) for a, b in zip(x, z)]
        pts[-1] = pts[0]
        return r.NurbsCurve.Create(False, 3, pts)

    near, far = meet(-1.0), meet(1.0)  # y < 0 and y > 0; theta runs +u on the drill's wall
    main = r.Cylinder(r.Circle(P(0, 0, 0), rad), height).ToNurbsSurface()
    bottom = r.NurbsCurve.CreateFromCircle(r.Circle(P(0, 0, 0), rad))
    top = r.NurbsCurve.CreateFromCircle(r.Circle(P(0, 0, height), rad))
    seam = r.LineCurve(P(rad, 0, 0), P(rad, 0, height))
    # holes clockwise in the side's (u, v): the far one runs against theta, the near one with it
    side = FakeBrep([(r.BrepLoopType.Outer, [(bottom, False), (seam, False), (top, True), (seam, True)]),
                     (r.BrepLoopType.Inner, [(far, True)]), (r.BrepLoopType.Inner, [(near, False)])])
    plane = r.Plane(P(0, -rad - 0.5, zd), r.Vector3d(0, 0, 1), r.Vector3d(1, 0, 0))  # normal +y
    circle = r.Circle(P(0, 0, 0), drill)
    circle.Transform(r.Transform.PlaneToPlane(r.Plane.WorldXY(), plane))
    wall_surface = r.Cylinder(circle, 2 * rad + 1).ToNurbsSurface()
    wall_seam = r.LineCurve(near.PointAtStart, far.PointAtStart)
    wall = FakeBrep([(r.BrepLoopType.Outer, [(near, False), (wall_seam, False), (far, True), (wall_seam, True)])])
    caps = [r.Brep.CreateTrimmedPlane(r.Plane(P(0, 0, h), r.Vector3d(1, 0, 0), r.Vector3d(0, 1, 0)), c)
            for h, c in ((0.0, bottom), (height, top))]

    def area(h):
        if not 0 < h < height:
            return 0.0
        w = np.sqrt(max(drill**2 - (h - zd) ** 2, 0.0))  # the drill takes |x| < w
        return np.pi * rad**2 - 2 * (w * np.sqrt(rad**2 - w**2) + rad**2 * np.arcsin(w / rad))
    return [(main, side), (wall_surface, wall)], caps, area


def test_cross_drilled_cylinder(tmp_path):
    """A closed solid whose faces are trimmed by curves on two curved faces: holes in a closed
    face, and a closed face (the drill's wall) trimmed between two such curves."""
    faces, caps, area = cross_drilled()
    for ns, brep in faces:
        surf = nurbs_to_surface(ns)
        topo = surface_topology(surf, TOL)
        loops = brep.face.Loops
        assert_loops_valid([(0, k == 0, rebuild_loop(surf, topo, sample_trims(brep, lp), k == 0))
                            for k, lp in enumerate(loops)])
    model, notes = solid_model(tmp_path, "drilled", faces, caps)
    assert not notes
    out = slice_model(model, layer_height=0.35, epsilon=EPS, jobs=1)
    dz = out.model.translate[2]
    through = [lay for lay in out.layers if abs(lay.z - dz - 1.5) < 0.6]
    assert through and all(len(lay.contours) == 2 for lay in through)  # the drill splits the section
    assert_sections(out, area)
