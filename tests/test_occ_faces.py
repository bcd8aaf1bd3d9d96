"""No face left behind: the fallback surface of a face NURBS conversion fails on, and truncated
BRep files refused quickly."""

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("OCP", reason="needs the cad extra: pip install 'pointslice[cad]'")
shapely = pytest.importorskip("shapely", reason="needs shapely (the cad extra)")

from pointslice.errors import ModelError  # noqa: E402
from pointslice.model import Model, occ  # noqa: E402
from pointslice.model.occ_faces import FaceRoute, face_area, face_warnings  # noqa: E402
from pointslice.model.trims import trim_region  # noqa: E402
from pointslice.sampling import plan_sampling, sample  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def grid_area(surf, n=300):
    """The area of a surface's trimmed region: a fine grid of cells, those centred inside."""
    (u0, u1), (v0, v1) = surf.domain
    u, v = np.linspace(u0, u1, n), np.linspace(v0, v1, n)
    pts = surf.evaluate_grid(u, v)
    cell = np.linalg.norm(np.cross(np.diff(pts, axis=0)[:, :-1], np.diff(pts, axis=1)[:-1]), axis=-1)
    mu, mv = np.meshgrid(0.5 * (u[1:] + u[:-1]), 0.5 * (v[1:] + v[:-1]), indexing="ij")
    if surf.trims:
        cell = cell * shapely.contains_xy(trim_region(surf), mu, mv)
    return cell.sum()


def pierced_torus():
    """A torus (R 20, r 6) with a cylinder (radius 4) cut through its tube from above: its
    faces carry trim loops, the hole's face a full-period cylinder."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeCylinder, BRepPrimAPI_MakeTorus
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt

    torus = BRepPrimAPI_MakeTorus(gp_Ax2(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 20.0, 6.0).Shape()
    cyl = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(20, 0, -10), gp_Dir(0, 0, 1)), 4.0, 20.0).Shape()
    return BRepAlgoAPI_Cut(torus, cyl).Shape()


@pytest.fixture
def no_conversion(monkeypatch):
    """NurbsConvert and the faces' own B-splines made to fail: every face takes the fallback."""
    def fail(face, *args):
        raise ValueError("conversion disabled for the test")

    monkeypatch.setattr(occ, "_convert", fail)
    monkeypatch.setattr(occ, "_bspline_of", lambda face: None)


def test_fallback_surface_lies_on_the_exact_face(no_conversion):
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.gp import gp_Pnt

    shape = pierced_torus()
    routes, issues = [], []
    surfaces, notes = occ.shape_to_surfaces(shape, "torus", issues, routes)
    assert routes and all(r is FaceRoute.INTERPOLANT for r in routes), routes
    assert not issues and not notes
    assert any(len(s.trims) for s in surfaces)
    # the trimmed area of each fallback surface is OpenCascade's area of its face
    faces = list(occ._faces(shape_divided(shape)))
    assert len(faces) == len(surfaces)
    for surf, face in zip(surfaces, faces):
        assert grid_area(surf) == pytest.approx(face_area(face), rel=5e-3), surf.name
    # points sampled through the fallback lie on the exact faces (OpenCascade's own distance)
    model = Model(surfaces, source="torus")
    pts = sample(model, plan_sampling(model, 0.5))
    assert len(pts) > 1000
    pick = pts[np.random.default_rng(1).choice(len(pts), 60, replace=False)]
    for p in pick:
        d = BRepExtrema_DistShapeShape(BRepBuilderAPI_MakeVertex(gp_Pnt(*map(float, p))).Vertex(), shape)
        assert d.Value() < 1e-3, p
    # and nothing is sampled in the hole: no point within 3.9 of the cylinder's axis inside the tube
    inside = (np.hypot(pts[:, 0] - 20, pts[:, 1]) < 3.9) & (np.abs(pts[:, 2]) < 5.9)
    assert not inside.any()


def shape_divided(shape):
    from OCP.ShapeUpgrade import ShapeUpgrade_ShapeDivideClosed

    div = ShapeUpgrade_ShapeDivideClosed(shape)
    div.Perform()
    return div.Result()


def test_fallback_of_an_offset_surface(no_conversion):
    """An offset surface (no NURBS form) of a trimmed B-spline-free face, by evaluation alone."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.Geom import Geom_OffsetSurface, Geom_SphericalSurface
    from OCP.gp import gp_Ax3, gp_Dir, gp_Pnt

    sphere = Geom_SphericalSurface(gp_Ax3(gp_Pnt(0, 0, 0), gp_Dir(0, 0, 1)), 10.0)
    offset = Geom_OffsetSurface(sphere, 2.5)
    face = BRepBuilderAPI_MakeFace(offset, 0.3, 2.0, -0.6, 0.9, 1e-7).Face()
    surf, route, issue = occ.face_surface(face, 0, 1e-4)
    assert route is FaceRoute.INTERPOLANT and issue is None
    assert grid_area(surf) == pytest.approx(face_area(face), rel=5e-3)
    # the exact answer: a sphere of radius 12.5, the zone between the two latitudes
    exact = 12.5**2 * (2.0 - 0.3) * (np.sin(0.9) - np.sin(-0.6))
    assert grid_area(surf) == pytest.approx(exact, rel=5e-3)
    u, v = np.meshgrid(np.linspace(0.3, 2.0, 23), np.linspace(-0.6, 0.9, 19), indexing="ij")
    r = np.linalg.norm(surf.evaluate(u.ravel(), v.ravel()), axis=1)
    assert np.abs(r - 12.5).max() < 1e-4


def test_bearing_face_that_conversion_shrinks_is_kept(shared_model):
    """bearing.iges face 65: NurbsConvert gives it 2.3% less area; its own B-spline is used."""
    shape = occ.read_shape(shared_model("bearing.iges"))
    routes, issues = [], []
    surfaces, notes = occ.shape_to_surfaces(shape, "bearing", issues, routes)
    assert not issues and not notes
    assert len(surfaces) == len(routes) == 213
    assert routes[65] is not FaceRoute.CONVERTED
    face = list(occ._faces(shape_divided(shape)))[65]
    assert grid_area(surfaces[65]) == pytest.approx(face_area(face), rel=5e-3)


@pytest.mark.parametrize("name", ["spring.igs", "screw.step", "linkrods.step"])
def test_no_face_skipped(name, shared_model):
    shape = occ.read_shape(shared_model(name))
    issues = []
    surfaces, _ = occ.shape_to_surfaces(shape, name, issues)
    assert not issues
    assert len(surfaces) == sum(1 for _ in occ._faces(shape_divided(shape)))
    # every trim loop a simple polygon
    for s in surfaces:
        for lp in s.trims:
            assert shapely.Polygon(lp).is_valid, s.name


def test_face_warnings_name_the_layers():
    from dataclasses import replace

    from pointslice.model import sphere
    from pointslice.model.occ_faces import FaceIssue

    m = sphere()
    issue = FaceIssue(7, "Torus", 2.0, "no B-spline surface after conversion", (1.0, 2.0), True)
    m = replace(m, face_issues=(issue,)).transformed(scale=2.0, translate=(0, 0, 1.0))
    z = np.arange(0.05, 10, 0.1)
    (w,) = face_warnings(m, z)
    # source z 1..2 is model z 3..5: layers 30 to 49
    assert "face 7 (Torus, 8 mm^2) skipped" in w and "layers 30 to 49" in w, w


@pytest.mark.parametrize("fraction", [0.5, 0.95, 0.98, 0.99, 0.9999])
def test_truncated_brep_fails_fast(tmp_path, fraction, shared_model):
    data = shared_model("occ_bottle.brep").read_bytes()
    path = tmp_path / "cut.brep"
    path.write_bytes(data[: int(len(data) * fraction)])
    t = time.perf_counter()
    with pytest.raises(ModelError, match="cut.brep"):
        occ.read_shape(path)
    assert time.perf_counter() - t < 5


def test_truncated_brep_cli_one_line(tmp_path, shared_model):
    data = shared_model("occ_bottle.brep").read_bytes()
    path = tmp_path / "cut.brep"
    path.write_bytes(data[: int(len(data) * 0.98)])
    r = subprocess.run([sys.executable, "-m", "pointslice.cli", "info", str(path)], capture_output=True,
                       text=True, timeout=120, cwd=REPO)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cut.brep" in lines[0] and "truncated" in lines[0], r.stderr


def a_face_issue():
    from pointslice.model.occ_faces import FaceIssue

    # source z -10 to -5 of the built-in sphere (radius 20, placed on z = 0): model z 10 to 15
    return FaceIssue(3, "OffsetSurface", 0.5, "no route", (-10.0, -5.0), True)


def test_slice_warns_with_the_layers(monkeypatch):
    from dataclasses import replace

    from pointslice import slice_model
    from pointslice.model import sphere

    m = replace(sphere(), face_issues=(a_face_issue(),))
    r = slice_model(m, layer_height=2.0, epsilon=0.2, jobs=1)
    (w,) = [w for w in r.warnings if "face 3" in w]
    z = np.array([layer.z for layer in r.layers])
    hit = np.flatnonzero((z >= 10) & (z <= 15))
    assert len(hit) and f"layers {hit[0]} to {hit[-1]}" in w, (w, z)


def test_info_lists_unusable_faces(monkeypatch, capsys):
    import argparse
    from dataclasses import replace

    import pointslice.model
    from pointslice.cli import cmd_info
    from pointslice.model import sphere

    monkeypatch.setattr(pointslice.model, "load_model",
                        lambda *a, **k: replace(sphere(), face_issues=(a_face_issue(),)).on_build_plate())
    cmd_info(argparse.Namespace(model="x.step", scale=1.0, units=None, epsilon=0.5))
    out = capsys.readouterr().out
    assert "faces it cannot use: 1" in out
    assert "face 3: OffsetSurface, 0.5 mm^2, z 10 to 15 mm, not used" in out, out



def test_converted_trims_lie_on_the_edges(shared_model):
    # NurbsConvert approximates an analytic face's p-curves in the new parameters: soapbox.stp
    # face 84's (a cylinder) ran 0.012 mm off its edge, whose tolerance is 0.0077 mm; the edge
    # meets z 19.25 at 2 degrees, so the face's section ran on 0.3 mm past its neighbour's.
    # Every face's trim vertices within its edges' own tolerance of its outer wire.
    from OCP.BRep import BRep_Tool
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeVertex
    from OCP.BRepExtrema import BRepExtrema_DistShapeShape
    from OCP.BRepTools import BRepTools
    from OCP.gp import gp_Pnt
    from OCP.ShapeUpgrade import ShapeUpgrade_ShapeDivideClosed
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    div = ShapeUpgrade_ShapeDivideClosed(occ.read_shape(shared_model("soapbox.stp")))
    div.Perform()
    shape = div.Result()
    surfaces, _ = occ.shape_to_surfaces(shape)
    faces = list(occ._faces(shape))
    assert len(surfaces) == len(faces)
    for k in (84, 85, 40, 20):
        wire = BRepTools.OuterWire_s(faces[k])
        ex, tol = TopExp_Explorer(wire, TopAbs_EDGE), 0.0
        while ex.More():
            tol = max(tol, BRep_Tool.Tolerance_s(TopoDS.Edge(ex.Current())))
            ex.Next()
        uv = surfaces[k].trims[0][::5]
        for q in surfaces[k].evaluate(uv[:, 0], uv[:, 1]):
            d = BRepExtrema_DistShapeShape(BRepBuilderAPI_MakeVertex(gp_Pnt(*q)).Vertex(), wire)
            d.Perform()
            assert d.Value() <= tol, (k, q, d.Value(), tol)


def test_curve_points_match_opencascade(shared_model):
    """The p-curves and edges evaluated from their own data agree with OpenCascade's Value:
    lines to the bit, B-splines (rational ones too: the turbine's) to rounding."""
    from OCP.BRep import BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve, BRepAdaptor_Curve2d
    from OCP.GeomAbs import GeomAbs_BSplineCurve, GeomAbs_Line
    from OCP.gp import gp_Pnt, gp_Pnt2d
    from OCP.TopAbs import TopAbs_EDGE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    seen = set()
    for face in occ._faces(occ.read_shape(shared_model("turbine.stp"))):
        ex = TopExp_Explorer(face, TopAbs_EDGE)
        while ex.More():
            edge = TopoDS.Edge(ex.Current())
            ex.Next()
            curves = [(BRepAdaptor_Curve2d(edge, face), gp_Pnt2d)]
            if not BRep_Tool.Degenerated_s(edge):
                curves.append((BRepAdaptor_Curve(edge), gp_Pnt))
            for curve, kind in curves:
                ts = np.linspace(curve.FirstParameter(), curve.LastParameter(), 37)
                got = occ._curve_points(curve, ts, kind)
                want = np.array([curve.Value(t).Coord() for t in ts])
                if curve.GetType() == GeomAbs_Line:
                    assert np.array_equal(got, want)
                else:
                    assert np.abs(got - want).max() <= 1e-13 * max(1.0, np.abs(want).max())
                seen.add((curve.GetType(), kind, curve.IsRational() if curve.GetType() == GeomAbs_BSplineCurve
                          else None))
    assert {(GeomAbs_Line, gp_Pnt2d, None), (GeomAbs_BSplineCurve, gp_Pnt, True)} <= seen, seen

