"""Assemblies of touching solids keep the chambers they enclose (issue 13, "Cavities kept").

Two assemblies are built with OpenCascade, written as STEP and sliced: a square chamber
enclosed by four wall solids touching at their ends, and a tube in two halves. Each layer must
be the union's outline with the chamber as a hole, against the exact squares and circles.
"""

import numpy as np
import pytest

pytest.importorskip("OCP", reason="needs the cad extra: pip install 'pointslice[cad]'")
shapely = pytest.importorskip("shapely", reason="needs shapely (the cad extra)")

from OCP.BRep import BRep_Builder  # noqa: E402
from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut, BRepAlgoAPI_Splitter  # noqa: E402
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakeSphere  # noqa: E402
from OCP.collections import List_TopoDS_Shape  # noqa: E402
from OCP.gp import gp_Pnt  # noqa: E402
from OCP.IFSelect import IFSelect_RetDone  # noqa: E402
from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer  # noqa: E402
from OCP.TopoDS import TopoDS_Compound  # noqa: E402

from pointslice import load_model, slice_model  # noqa: E402
from pointslice.export.regions import layer_polygons  # noqa: E402
from pointslice.model.assembly import face_bodies  # noqa: E402
from pointslice.slicing.bodies import body_index  # noqa: E402

EPS = 0.05
SIDE, WALL, HEIGHT = 10.0, 1.0, 2.0  # the box of walls: outer square, wall thickness
R_OUT, R_IN = 5.0, 3.0  # the tube


def _box(x0, y0, x1, y1, h=HEIGHT):
    return BRepPrimAPI_MakeBox(gp_Pnt(x0, y0, 0), gp_Pnt(x1, y1, h)).Shape()


def _compound(solids):
    b, c = BRep_Builder(), TopoDS_Compound()
    b.MakeCompound(c)
    for s in solids:
        b.Add(c, s)
    return c


def _write(shape, path):
    w = STEPControl_Writer()
    w.Transfer(shape, STEPControl_AsIs)
    assert w.Write(str(path)) == IFSelect_RetDone
    return path


def _walls():
    """Four solids: bottom and top walls the full side long, left and right between them."""
    a, t = SIDE, WALL
    return _compound([_box(0, 0, a, t), _box(0, a - t, a, a), _box(0, t, t, a - t), _box(a - t, t, a, a - t)])


def _ring():
    return BRepAlgoAPI_Cut(BRepPrimAPI_MakeCylinder(R_OUT, HEIGHT).Shape(),
                           BRepPrimAPI_MakeCylinder(R_IN, HEIGHT).Shape()).Shape()


def _tube_halves():
    """The tube cut in two by half-space boxes (y < 0 and y > 0): two solids."""
    big = 2 * R_OUT
    ring = _ring()
    return _compound([BRepAlgoAPI_Cut(ring, _box(-big, y0, big, y1)).Shape() for y0, y1 in ((0, big), (-big, 0))])


def _circle(r, spacing=EPS / 100):
    """(n, 2) points every ``spacing`` (about) around a circle about the axis."""
    t = np.linspace(0, 2 * np.pi, int(2 * np.pi * r / spacing), endpoint=False)
    return np.c_[r * np.cos(t), r * np.sin(t)]


def _square(x0, x1, spacing=EPS / 100):
    """(n, 2) points every ``spacing`` (about) around the square [x0, x1]^2, counter-clockwise."""
    t = np.linspace(x0, x1, int((x1 - x0) / spacing), endpoint=False)
    back = x0 + x1 - t
    lo, hi = np.full_like(t, x0), np.full_like(t, x1)
    return np.vstack([np.c_[t, lo], np.c_[hi, t], np.c_[back, hi], np.c_[lo, back]])


def _two_way(points, exact):
    """Largest distance either way between a contour's points and the exact ring's, mm (both
    dense: nearest points stand for the curves within half their spacing)."""
    from scipy.spatial import cKDTree

    return max(float(cKDTree(exact).query(points)[0].max()), float(cKDTree(points).query(exact)[0].max()))


def _check_layers(result, outer, hole, walls, count=4):
    """Every layer: one outer, one hole, each on its exact ring (area and distance both ways),
    and the union's region with no wall left where the solids touch.

    ``outer``, ``hole``: (n, 2) points densely along the exact rings, or callables of z giving
    them; ``walls``: (k, 2) points on the lines where two solids touch.
    """
    assert len(result.layers) == count
    for layer in result.layers:
        where = f"layer {layer.index} (z {layer.z:g})"
        exact = {role: ring(layer.z) if callable(ring) else ring for role, ring in (("outer", outer), ("hole", hole))}
        assert sorted(layer.roles) == ["hole", "outer"], f"{where}: roles {layer.roles}"
        assert all(c.closed for c in layer.contours)
        for contour, role in zip(layer.contours, layer.roles):
            ring = shapely.LinearRing(exact[role])
            # the curve's end repeats its start (to rounding: leave it out, as export does)
            points = contour.sample(spacing=EPS / 100)[:-1]
            area = shapely.Polygon(points).area
            # a contour off by eps/10 all round changes the area by perimeter x eps/10
            assert abs(area - shapely.Polygon(ring).area) <= ring.length * EPS / 10, f"{where}: {role} area {area:.5f}"
            assert shapely.LinearRing(points).is_simple, f"{where}: {role} crosses itself"
            assert _two_way(points, exact[role]) <= EPS / 4, f"{where}: {role} off the exact ring"
        region = layer_polygons(layer, EPS / 20)
        assert region.is_valid
        exact_region = shapely.Polygon(exact["outer"], [exact["hole"]])
        assert abs(region.area - exact_region.area) <= exact_region.length * EPS / 10
        # where two solids touch, the material runs on: the region's boundary is the wall's
        # half thickness away, not a wall of its own
        pts = shapely.points(walls)
        assert region.contains(pts).all(), f"{where}: a contact line is not inside the material"
        assert shapely.distance(region.boundary, pts).min() >= 0.4 * WALL, f"{where}: a wall where solids touch"


def test_body_ids_per_solid(tmp_path):
    walls = load_model(str(_write(_walls(), tmp_path / "walls.step")))
    assert len({s.body for s in walls.surfaces}) == 4
    assert body_index(walls) is not None
    # one solid: every surface body 0, and the layers are sliced as before
    one = load_model(str(_write(_ring(), tmp_path / "ring.step")))
    assert {s.body for s in one.surfaces} == {0}
    assert body_index(one) is None


def test_shared_faces_go_to_both_solids():
    """A split (BRepAlgoAPI_Splitter) leaves the cut face shared by both pieces: each piece
    keeps it among its walls."""
    sp = BRepAlgoAPI_Splitter()
    args, tools = List_TopoDS_Shape(), List_TopoDS_Shape()
    args.Append(_ring())
    tools.Append(_box(-2 * R_OUT, 0, 2 * R_OUT, 2 * R_OUT, HEIGHT + 1))
    sp.SetArguments(args)
    sp.SetTools(tools)
    sp.Build()
    bodies = face_bodies(sp.Shape())
    # each half: outer and inner half-cylinders, top, bottom and two cut faces
    assert sorted(np.bincount(bodies)) == [6, 6]


def test_box_of_four_walls_keeps_its_chamber(tmp_path):
    path = _write(_walls(), tmp_path / "walls.step")
    r = slice_model(str(path), layer_height=0.5, epsilon=EPS, jobs=1)
    a, t = SIDE, WALL
    outer, hole = _square(0, a), _square(t, a - t)
    # the four contact faces, seen from above
    contacts = np.array([[t / 2, t], [t / 2, a - t], [a - t / 2, t], [a - t / 2, a - t]])
    _check_layers(r, outer, hole, contacts)


def test_tube_in_two_halves_keeps_its_bore(tmp_path):
    path = _write(_tube_halves(), tmp_path / "tube.step")
    r = slice_model(str(path), layer_height=0.5, epsilon=EPS, jobs=1)
    mid = (R_OUT + R_IN) / 2
    _check_layers(r, _circle(R_OUT), _circle(R_IN), np.array([[mid, 0.0], [-mid, 0.0]]))


def test_spherical_chamber_between_two_blocks(tmp_path):
    """A block with a spherical void, split through the void's centre: the chamber's walls
    are curved and belong to two solids, and its circle changes from layer to layer."""
    a, h, r = 20.0, 10.0, 6.0
    block = BRepAlgoAPI_Cut(_box(0, 0, a, a, h), BRepPrimAPI_MakeSphere(gp_Pnt(a / 2, a / 2, h / 2), r).Shape()).Shape()
    halves = [BRepAlgoAPI_Cut(block, _box(x0, -1, x1, a + 1, h + 1)).Shape() for x0, x1 in ((a / 2, a + 1), (-1, a / 2))]
    path = _write(_compound(halves), tmp_path / "chamber.step")
    res = slice_model(str(path), layer_height=2.0, epsilon=EPS, jobs=1)

    def chamber(z):
        return _circle(np.sqrt(r**2 - (z - h / 2) ** 2)) + a / 2

    # the two solids touch on x = a/2 outside the sphere: on its lines y in (0, 10 - r') and beyond
    walls = np.array([[a / 2, 1.0], [a / 2, a - 1.0]])
    _check_layers(res, _square(0, a), chamber, walls, count=5)


def test_rhino_breps_are_bodies(tmp_path):
    """The same four walls as four Rhino Breps: one body each, the chamber kept."""
    r = pytest.importorskip("rhino3dm", reason="needs the rhino extra")
    f = r.File3dm()
    f.Settings.ModelUnitSystem = r.UnitSystem.Millimeters
    a, t = SIDE, WALL
    for x0, y0, x1, y1 in [(0, 0, a, t), (0, a - t, a, a), (0, t, t, a - t), (a - t, t, a, a - t)]:
        f.Objects.AddBrep(r.Brep.CreateFromBoundingBox(r.BoundingBox(r.Point3d(x0, y0, 0), r.Point3d(x1, y1, HEIGHT))))
    path = tmp_path / "walls.3dm"
    assert f.Write(str(path), 7)
    assert len({s.body for s in load_model(str(path)).surfaces}) == 4
    res = slice_model(str(path), layer_height=0.5, epsilon=EPS, jobs=1)
    contacts = np.array([[t / 2, t], [t / 2, a - t], [a - t / 2, t], [a - t / 2, a - t]])
    _check_layers(res, _square(0, a), _square(t, a - t), contacts)


def _sub_shapes(shape, kind):
    from OCP.TopExp import TopExp_Explorer

    ex, out = TopExp_Explorer(shape, kind), []
    while ex.More():
        out.append(ex.Current())
        ex.Next()
    return out


def test_closed_shells_are_bodies_open_shells_are_not():
    """A closed shell outside any solid encloses material like a solid; an open one may be one
    wall of a hollow (the tube's inner wall alone), so its faces stay with the rest."""
    from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID
    from OCP.TopoDS import TopoDS_Shell

    walls = [_sub_shapes(s, TopAbs_SHELL)[0] for s in _sub_shapes(_walls(), TopAbs_SOLID)]
    assert sorted(set(face_bodies(_compound(walls)))) == [0, 1, 2, 3]
    # the tube's faces in two open shells: its inner wall (the smallest face: 2 pi 3 x 2
    # against 2 pi 5 x 2 and the annuli's 16 pi), and the rest
    b = BRep_Builder()
    faces = _sub_shapes(_ring(), TopAbs_FACE)
    inner = min(range(len(faces)), key=lambda i: _face_area(faces[i]))
    shells = []
    for part in ([f for i, f in enumerate(faces) if i != inner], [faces[inner]]):
        sh = TopoDS_Shell()
        b.MakeShell(sh)
        for f in part:
            b.Add(sh, f)
        shells.append(sh)
    assert set(face_bodies(_compound(shells))) == {0}


def _face_area(face):
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    g = GProp_GProps()
    BRepGProp.SurfaceProperties_s(face, g)
    return g.Mass()


def test_hollow_of_an_open_shell_is_not_filled(tmp_path):
    """A thick tube as open shells, its inner wall missing a 0.2 mm strip (a lost face): the
    inner wall's section is an open curve inside the outer contour. It is not dropped as a fin
    inside the material (the bore is no material): it stays, with its gap reported where the
    strip is, and ``close_gaps`` makes it the bore's hole."""
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopoDS import TopoDS_Shell

    faces = _sub_shapes(_ring(), TopAbs_FACE)
    inner = min(range(len(faces)), key=lambda i: _face_area(faces[i]))  # see above
    slotted = _sub_shapes(BRepAlgoAPI_Cut(faces[inner], _box(-0.1, -R_OUT, 0.1, 0, HEIGHT + 1)).Shape(), TopAbs_FACE)
    b, shell = BRep_Builder(), TopoDS_Shell()
    b.MakeShell(shell)
    for f in [f for i, f in enumerate(faces) if i != inner] + slotted:
        b.Add(shell, f)
    path = str(_write(shell, tmp_path / "neck.step"))
    res = slice_model(path, layer_height=0.5, epsilon=EPS, jobs=1)
    for layer in res.layers:
        assert sorted(layer.roles) == ["open", "outer"], f"layer {layer.index}: {layer.roles}"
        ((x, y, width),) = layer.gaps
        assert np.hypot(x, y + R_IN) < EPS and abs(width - 0.2) < EPS
    closed = slice_model(path, layer_height=0.5, epsilon=EPS, jobs=1, close_gaps=0.3)
    _check_layers(closed, _circle(R_OUT), _circle(R_IN), np.array([[(R_OUT + R_IN) / 2, 0.0]]))
