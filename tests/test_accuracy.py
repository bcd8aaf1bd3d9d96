"""Accuracy bounds against exact answers (sphere, torus, a tilted cylinder, two-sided), and the
exact reference and its two figures against analytic answers."""

import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pointslice import Model, slice_model
from pointslice.model import revolve, sphere

EPS = 0.05


def two_sided(layer, exact_curves):
    """Max and mean distance, both ways, between a layer's contours and exact point curves."""
    got = np.vstack([c.sample(spacing=0.002) for c in layer.contours])
    ref = np.vstack(exact_curves)
    d1 = cKDTree(ref).query(got)[0]
    d2 = cKDTree(got).query(ref)[0]
    return max(d1.max(), d2.max()), 0.5 * (d1.mean() + d2.mean())


def about_axis(layer, radii, spacing=0.005):
    """Max and mean distance, both ways, between a layer's contours and circles about the z
    axis of the given radii, from the circles' own equation.

    Each contour is closed and goes all the way round the axis (no gap in angle wider than
    ``spacing`` at its radius): every point of its circle then has a contour point at its own
    angle, so the distance from the circle is at most the largest radial error |‖p‖ - r| of
    the contour's points plus half a gap's chord, and the distance from the contour is that
    radial error exactly.
    """
    assert len(layer.contours) == len(radii), (layer.index, len(layer.contours))
    worst, means = 0.0, []
    by_size = sorted(layer.contours, key=lambda c: np.linalg.norm(c.sample(64), axis=1).mean())
    for c, r in zip(by_size, sorted(radii)):
        assert c.closed, layer.index
        pts = c.sample(spacing=spacing)
        err = np.abs(np.linalg.norm(pts, axis=1) - r)
        ang = np.sort(np.arctan2(pts[:, 1], pts[:, 0]))
        gap = np.diff(np.r_[ang, ang[0] + 2 * np.pi]).max() * r
        assert gap < 2 * spacing, (layer.index, gap)
        worst = max(worst, err.max() + gap / 2)
        means.append(err.mean())
    return worst, float(np.mean(means))


def circle(cx, cy, r, n=20000):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[cx + r * np.cos(t), cy + r * np.sin(t)]


def check_bounds(maxes, means):
    maxes, means = np.asarray(maxes), np.asarray(means)
    assert maxes.max() < 0.5 * EPS, maxes.max()
    assert np.percentile(maxes, 99) < 0.25 * EPS
    assert means.mean() < 0.05 * EPS


def test_sphere_bounds(sphere_result):
    rows = [about_axis(layer, [np.sqrt(400 - (layer.z - 20) ** 2)]) for layer in sphere_result.layers]
    check_bounds(*zip(*rows))


def test_torus_bounds(torus_result):
    rows = []
    for layer in torus_result.layers:
        h = np.sqrt(100 - (layer.z - 10) ** 2)
        rows.append(about_axis(layer, [30 - h, 30 + h]))
    check_bounds(*zip(*rows))


def test_tilted_cylinder_bounds():
    theta = np.radians(30)
    r = 10.0
    lin = np.array([0, 0, 1, 1], float)
    tube = revolve([[r, -30], [r, 30]], [1, 1], lin, 1)
    rot = np.array([[1, 0, 0], [0, np.cos(theta), -np.sin(theta)], [0, np.sin(theta), np.cos(theta)]])
    res = slice_model(Model([tube.transformed(matrix=rot)], source="tilted tube"), layer_height=0.5, epsilon=EPS, jobs=2)
    tz = res.model.translate[2]
    t = np.linspace(0, 2 * np.pi, 40000, endpoint=False)
    rows = []
    for layer in res.layers:
        c = layer.z - tz  # plane height in the tube's own frame
        if abs(c) > 30 * np.cos(theta) - r * np.sin(theta) - 1:  # keep to whole ellipses
            continue
        ell = np.c_[r * np.cos(t), -c * np.tan(theta) + r / np.cos(theta) * np.sin(t)]
        assert len(layer.contours) == 1 and layer.contours[0].closed
        rows.append(two_sided(layer, [ell]))
    assert len(rows) > 50
    check_bounds(*zip(*rows))


def test_paper_statistic_matches_the_analytic_distance(sphere_result):
    from dataclasses import replace

    from pointslice.evaluation.accuracy import paper_statistics

    sub = replace(sphere_result, layers=sphere_result.layers[::20])
    p = paper_statistics(sub)
    # the same curve samples, measured analytically: |distance from the centre - 20|
    per_layer = []
    for layer in sub.layers:
        xy = np.vstack([c.sample(spacing=4 * EPS) for c in layer.contours])
        d = np.abs(np.linalg.norm(np.c_[xy, np.full(len(xy), layer.z)] - [0, 0, 20], axis=1) - 20)
        per_layer.append((d.min(), d.max(), d.mean()))
    mins, maxs, means = map(np.array, zip(*per_layer))
    assert abs(p.max_error - maxs.mean()) < 1e-7
    assert abs(p.mean_error - means.mean()) < 1e-7
    assert abs(p.min_error - mins.mean()) < 1e-7
    assert p.max_error < 0.1 * EPS


def test_projection_finds_a_coarse_face_beside_a_dense_one():
    # a plane 100 mm wide (starting nodes 0.5 mm apart) and, 0.1 mm above it, a strip 1 mm wide
    # with many knots (dense nodes): for points on the plane under the strip, half way between
    # the plane's nodes, the nearest nodes are all the strip's; the distance is the plane's, 0
    from pointslice.evaluation.accuracy import SurfaceDistance
    from pointslice.model import Surface

    xx, yy = np.meshgrid([-50.0, 50.0], [-50.0, 50.0], indexing="ij")
    plane = Surface.bezier(np.stack([xx, yy, np.zeros_like(xx)], axis=-1))
    n = 60
    ku = np.r_[0.0, np.linspace(0, 1, n), 1.0]
    u = np.linspace(0, 1, n)
    ctrl = np.stack(np.meshgrid(1.0 + u, [-20.0, 20.0], indexing="ij"), axis=-1)
    strip = Surface((1, 1), ku, np.array([0.0, 0, 1, 1]), np.concatenate([ctrl, np.full((n, 2, 1), 0.1)], axis=-1), None)
    model = Model((plane, strip))
    node_x = -50 + 100 / 199 * np.arange(200)
    x = 0.5 * (node_x[101] + node_x[102])  # 1.005, inside the strip's footprint
    pts = np.column_stack([np.full(50, x), np.linspace(-5, 5, 50), np.zeros(50)])
    assert np.abs(SurfaceDistance(model, recheck=0.005)(pts)).max() < 1e-6
    # the nearest nodes alone get it wrong: the check above is not vacuous
    assert SurfaceDistance(model)(pts).max() > 0.09


def test_paper_mode_is_near_the_paper():
    res = slice_model(sphere(10), layer_height=0.5, epsilon=EPS, refine="none", jobs=2)
    rows = [two_sided(layer, [circle(0, 0, np.sqrt(100 - (layer.z - 10) ** 2))]) for layer in res.layers]
    maxes, means = map(np.array, zip(*rows))
    # cell centres: within eps everywhere, the mean a fraction of a cell (the paper: 0.25 eps)
    assert maxes.max() < EPS
    assert 0.05 * EPS < means.mean() < 0.35 * EPS


def test_control_points_drop_as_eps_grows():
    # the teapot, not a sphere: a circle's knots come from its turning (16 spans) at every
    # eps, while the teapot's creases and long flat runs need fewer knots at a looser tolerance
    counts = []
    for eps in (0.05, 0.1, 0.2):
        res = slice_model("teapot", layer_height=8.0, epsilon=eps, jobs=2)
        counts.append(sum(c.n_control for layer in res.layers for c in layer.contours))
    assert counts[0] > counts[1] > counts[2]


def test_accuracy_command(tmp_path, capsys):
    pytest.importorskip("OCP", reason="the exact check needs the cad extra")
    from pointslice.cli import main

    out = tmp_path / "acc.json"
    rc = main(["accuracy", "sphere", "--layer-height", "4", "--layers", "4", "--jobs", "1", "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "average maximum" in text and "curve distance" in text and "region distance" in text
    data = json.loads(out.read_text())
    assert data["exact"]["layers"] == 4 == len(data["exact"]["per_layer"])
    # a sphere: both figures are within eps / 2 on every layer
    assert data["exact"]["curve"]["worst"] < 0.5 * EPS
    assert data["exact"]["region"]["worst"] < 0.5 * EPS
    assert data["exact"]["curve"]["within_half_eps"] == 1.0


def rounded_square(half, r, height, theta):
    """Walls of a square prism whose vertical edges are filleted with radius r: four planes and
    four quarter cylinders, turned by theta about z."""
    from pointslice.model.surface import Surface

    c, s = np.cos(theta), np.sin(theta)
    turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    k = half - r
    faces = []
    for q in range(4):
        a = q * np.pi / 2
        ca, sa = np.cos(a), np.sin(a)
        rot = np.array([[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]])
        wall = np.array([[[half, -k, 0], [half, -k, height]], [[half, k, 0], [half, k, height]]])
        arc = np.array([[k + r, k], [half, half], [k, k + r]])  # quarter circle about (k, k)
        fillet = np.stack([np.c_[arc, np.zeros(3)], np.c_[arc, np.full(3, height)]], axis=1)
        w = np.array([[1, 1], [np.sqrt(0.5)] * 2, [1, 1]])
        for cp, wt in ((wall, None), (fillet, w)):
            faces.append(Surface.bezier(cp @ (turn @ rot).T, wt, name=f"face {len(faces)}"))
    return Model(faces, source="rounded square")


@pytest.mark.parametrize("theta", [0.0, 0.3])
def test_fillet_smaller_than_a_cell(theta):
    # a 0.04 mm fillet (0.8 eps) between two walls: made sharp, the corner stands
    # r (sqrt 2 - 1) = 0.33 eps off it
    half, r = 5.0, 0.04
    res = slice_model(rounded_square(half, r, 2.0, theta), layer_height=0.4, epsilon=EPS, jobs=1)
    t = np.linspace(0, 2 * np.pi, 4000, endpoint=False)[:, None]
    k = half - r
    corners = np.array([[k, k], [-k, k], [-k, -k], [k, -k]])
    exact = [np.c_[np.full(20000, side), np.linspace(-k, k, 20000)] for side in (half, -half)]
    exact += [np.c_[np.linspace(-k, k, 20000), np.full(20000, side)] for side in (half, -half)]
    exact += [cc + r * np.c_[np.cos(t), np.sin(t)][(np.sign(np.cos(t)) == np.sign(cc[0])).ravel() & (np.sign(np.sin(t)) == np.sign(cc[1])).ravel()] for cc in corners]
    c, s = np.cos(theta), np.sin(theta)
    exact = [e @ np.array([[c, s], [-s, c]]) + res.model.translate[:2] for e in exact]
    maxes = []
    for layer in res.layers[1:-1]:
        assert len(layer.contours) == 1 and layer.contours[0].closed
        maxes.append(two_sided(layer, exact)[0])
    assert len(maxes) >= 3
    assert max(maxes) < 0.25 * EPS, np.array(maxes) / EPS


def prism(outline, height, theta):
    """Vertical walls on a closed polygon (one bilinear patch per edge), turned by theta."""
    from pointslice.model.surface import Surface

    c, s = np.cos(theta), np.sin(theta)
    xy = np.asarray(outline, float) @ np.array([[c, s], [-s, c]])
    faces = []
    for a, b in zip(xy, np.roll(xy, -1, axis=0)):
        cp = np.array([[[*a, 0.0], [*a, height]], [[*b, 0.0], [*b, height]]])
        faces.append(Surface.bezier(cp, name=f"wall {len(faces)}"))
    return Model(faces, source="prism"), xy


def polygon_distance(points, poly):
    """Distance from each point to the closed polygon's edges."""
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("pkj,kj->pk", points[:, None] - a, ab) / np.einsum("kj,kj->k", ab, ab), 0, 1)
    return np.linalg.norm(points[:, None] - (a + t[..., None] * ab), axis=2).min(axis=1)


def prism_errors(outline, theta):
    model, poly = prism(outline, 2.0, theta)
    res = slice_model(model, layer_height=0.4, epsilon=EPS, jobs=1)
    poly = poly + res.model.translate[:2]
    edges = [np.linspace(a, b, 2000) for a, b in zip(poly, np.roll(poly, -1, axis=0))]
    out = []
    for layer in res.layers[1:-1]:
        assert len(layer.contours) == 1 and layer.contours[0].closed
        got = layer.contours[0].sample(spacing=0.002)
        back = cKDTree(got).query(np.vstack(edges))[0].max()
        out.append(max(polygon_distance(got, poly).max(), back))
    return np.array(out)


@pytest.mark.parametrize("theta", [0.0, 0.3])
def test_step_smaller_than_a_cell(theta):
    # a 0.04 mm shoulder (0.8 eps) on one wall: fitted through, it becomes an S
    outline = [(0, 0), (10, 0), (10, 5), (10.04, 5), (10.04, 10), (0, 10)]
    err = prism_errors(outline, theta)
    assert err.max() < 0.25 * EPS, err / EPS


def test_obtuse_creases_stay_sharp():
    # a 12-gon turns 30 degrees at each vertex, below the corner angle (40): the faces differ
    # on either side, so each vertex is a crease all the same
    t = np.arange(12) * np.pi / 6
    err = prism_errors(np.c_[np.cos(t), np.sin(t)] * 6.0, 0.1)
    assert err.max() < 0.15 * EPS, err / EPS


# --- the exact reference (evaluation/reference.py) and the two figures (evaluation/distances.py)


def _occ():
    return pytest.importorskip("OCP", reason="the exact reference needs the cad extra")


def _compound(*shapes):
    from OCP.BRep import BRep_Builder
    from OCP.TopoDS import TopoDS_Compound

    builder, comp = BRep_Builder(), TopoDS_Compound()
    builder.MakeCompound(comp)
    for s in shapes:
        builder.Add(comp, s)
    return comp


def _reference(shape, z, join=0.025):
    from pointslice.evaluation.reference import ExactSections

    return ExactSections(shape).reference(z, join)


def _ring_distance(ref, centre, radius):
    """Largest distance of the reference outline from a circle."""
    pts = np.vstack(ref.outline)
    return np.abs(np.linalg.norm(pts - centre, axis=1) - radius).max()


@pytest.mark.parametrize("built_in", [False, True])
def test_reference_of_a_sphere_is_a_disc(built_in):
    _occ()
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeSphere
    from OCP.gp import gp_Pnt

    if built_in:  # the built-in's NURBS patches, faces in no solid: signs from their normals
        from pointslice.evaluation.accuracy import surfaces_to_shape

        shape, centre = surfaces_to_shape(sphere(20)), np.zeros(3)
    else:
        shape, centre = BRepPrimAPI_MakeSphere(gp_Pnt(1, 2, 3), 20.0).Shape(), np.array([1.0, 2.0, 3.0])
    z = centre[2] + 7.0
    r = np.sqrt(400 - 49)
    ref = _reference(shape, z)
    assert ref.region.geom_type == "Polygon" and not ref.region.interiors
    assert ref.loops == 1 and ref.open_chains == 0
    assert abs(ref.region.area - np.pi * r * r) < 2e-3 * np.pi * r * r
    assert _ring_distance(ref, centre[:2], r) < 1e-3


@pytest.mark.parametrize("built_in", [False, True])
def test_reference_of_a_torus_keeps_its_hole(built_in):
    _occ()
    import shapely
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeTorus

    from pointslice.model import torus

    if built_in:
        from pointslice.evaluation.accuracy import surfaces_to_shape

        shape, zc = surfaces_to_shape(torus(30, 10)), 0.0
    else:
        shape, zc = BRepPrimAPI_MakeTorus(30.0, 10.0).Shape(), 0.0
    h = np.sqrt(100 - 36)
    ref = _reference(shape, zc + 6.0)
    assert ref.region.geom_type == "Polygon" and len(ref.region.interiors) == 1
    assert not shapely.contains_xy(ref.region, 0.0, 0.0)  # the hole is a hole
    area = np.pi * ((30 + h) ** 2 - (30 - h) ** 2)
    assert abs(ref.region.area - area) < 2e-3 * area
    inner, outer = sorted(ref.outline, key=lambda p: np.linalg.norm(p, axis=1).mean())
    assert np.abs(np.linalg.norm(inner, axis=1) - (30 - h)).max() < 1e-3
    assert np.abs(np.linalg.norm(outer, axis=1) - (30 + h)).max() < 1e-3


def test_reference_of_overlapping_cylinders_is_their_union():
    _occ()
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeCylinder
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt

    r, d = 5.0, 6.0  # two solids, not fused: the section has each circle whole
    cyl = [BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(x, 0, 0), gp_Dir(0, 0, 1)), r, 10.0).Shape() for x in (0.0, d)]
    ref = _reference(_compound(*cyl), 5.0)
    assert ref.region.geom_type == "Polygon" and not ref.region.interiors
    # the union of two discs: 2 pi r^2 minus the lens 2 r^2 acos(d / 2r) - d/2 sqrt(4 r^2 - d^2)
    lens = 2 * r * r * np.arccos(d / (2 * r)) - d / 2 * np.sqrt(4 * r * r - d * d)
    assert abs(ref.region.area - (2 * np.pi * r * r - lens)) < 1e-3 * ref.region.area
    # no interior wall: every outline point is on one circle and outside the other disc
    pts = np.vstack(ref.outline)
    d0, d1 = (np.linalg.norm(pts - [x, 0], axis=1) for x in (0.0, d))
    assert np.minimum(np.abs(d0 - r), np.abs(d1 - r)).max() < 1e-3
    assert np.minimum(d0, d1).min() > r - 1e-3
    assert len(ref.outline) == 1


def _l_prism(outline, height=4.0):
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon
    from OCP.BRepPrimAPI import BRepPrimAPI_MakePrism
    from OCP.gp import gp_Pnt, gp_Vec

    poly = BRepBuilderAPI_MakePolygon()
    for x, y in outline:
        poly.Add(gp_Pnt(x, y, 0))
    poly.Close()
    face = BRepBuilderAPI_MakeFace(poly.Wire()).Face()
    return BRepPrimAPI_MakePrism(face, gp_Vec(0, 0, height)).Shape()


L_SHAPE = [(0, 0), (10, 0), (10, 4), (4, 4), (4, 10), (0, 10)]


def test_reference_of_an_l_shaped_notch():
    _occ()
    import shapely

    ref = _reference(_l_prism(L_SHAPE), 2.0)
    exact = shapely.Polygon(L_SHAPE)
    assert ref.region.symmetric_difference(exact).area < 1e-6
    assert shapely.hausdorff_distance(ref.region.exterior, exact.exterior) < 1e-6


def test_region_distance_of_a_candidate_that_fills_a_notch():
    import shapely

    from pointslice.evaluation.distances import curve_distance, region_distance

    # a square with a notch 0.03 deep and 0.12 wide in its top side; the candidate fills it
    depth, step = 0.03, 0.005
    ref = shapely.Polygon([(0, 0), (2, 0), (2, 2), (1.06, 2), (1.06, 2 - depth), (0.94, 2 - depth), (0.94, 2), (0, 2)])
    cand = shapely.Polygon([(0, 0), (2, 0), (2, 2), (0, 2)])
    extra, missed = region_distance(cand, ref, step)
    assert abs(extra - depth) < 1e-9 and missed == 0.0
    to_ref, to_cand = curve_distance([np.asarray(cand.exterior.coords)], [np.asarray(ref.exterior.coords)], step)
    assert abs(to_cand - depth) < 1e-9 and abs(to_ref - depth) < 1e-9
    # an acute V notch (half-angle 10 degrees, 0.1 deep) cut straight across: the curve
    # distance is the notch's depth, the region distance the largest distance of the filled
    # triangle from the notch's flanks, at its mouth's ends: 0.1 tan(10 deg) cos(10 deg)
    half, deep = np.radians(10), 0.1
    w = deep * np.tan(half)
    vee = shapely.Polygon([(0, 0), (2, 0), (2, 2), (1 + w, 2), (1, 2 - deep), (1 - w, 2), (0, 2)])
    extra, _ = region_distance(cand, vee, step)
    assert abs(extra - w * np.cos(half)) < 1e-9
    _, to_cand = curve_distance([np.asarray(cand.exterior.coords)], [np.asarray(vee.exterior.coords)], step)
    assert abs(to_cand - deep) < 1e-9


def test_region_distance_of_a_sliver_between_touching_bodies():
    import shapely

    from pointslice.evaluation.distances import curve_distance, region_distance

    # the reference is one 4 x 2 body (two touching solids); the candidate leaves a 0.02 crack
    gap = 0.02
    ref = shapely.box(0, 0, 4, 2)
    cand = shapely.union_all([shapely.box(0, 0, 2 - gap / 2, 2), shapely.box(2 + gap / 2, 0, 4, 2)])
    extra, missed = region_distance(cand, ref, 0.005)
    assert extra == 0.0 and abs(missed - gap / 2) < 1e-9
    # the crack's walls are 1 mm from the reference outline: the curve distance says 1
    lines = [np.asarray(g.exterior.coords) for g in cand.geoms]
    to_ref, _ = curve_distance(lines, [np.asarray(ref.exterior.coords)], 0.005)
    assert abs(to_ref - 1.0) < 1e-9


def test_region_distance_inside_a_missed_hole():
    import shapely

    from pointslice.evaluation.distances import region_distance

    # the candidate misses a disc of radius 0.5 in the middle: the farthest point from the
    # candidate is the disc's centre, inside the difference, not on its boundary
    ref = shapely.box(-3, -3, 3, 3)
    cand = ref.difference(shapely.Point(0, 0).buffer(0.5, quad_segs=256))
    _, missed = region_distance(cand, ref, 0.005)
    h = max(0.005, np.sqrt(np.pi * 0.25 / 20000))  # the grid's spacing
    assert 0.5 - h < missed <= 0.5 + 1e-6


def test_sampled_section_of_a_sphere_face_is_its_circle():
    # the fallback for faces OpenCascade's section misses: the parameter-grid section, moved
    # onto the plane, chained into one loop
    _occ()
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeSphere
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    from pointslice.evaluation.reference import build_reference, sampled_section

    ex = TopExp_Explorer(BRepPrimAPI_MakeSphere(10.0).Shape(), TopAbs_FACE)
    face = TopoDS.Face(ex.Current())
    pieces = sampled_section(face, 6.0, -1)
    ref = build_reference(6.0, pieces, 0.025)
    assert ref.loops == 1 and ref.open_chains == 0
    pts = np.vstack([p.points for p in pieces])
    assert np.abs(np.linalg.norm(pts, axis=1) - 8.0).max() < 1e-6
    assert abs(ref.region.area - 64 * np.pi) < 1e-3 * 64 * np.pi


def test_flat_face_on_the_plane_is_taken_as_above_it():
    # a 10 x 10 block with a 4 x 4 block on top; the plane through the step's flat face
    # (z = 2) gives the lower block's square, as pointslice's layers do
    _occ()
    import shapely
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Fuse
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox
    from OCP.gp import gp_Pnt

    lower = BRepPrimAPI_MakeBox(gp_Pnt(0, 0, 0), gp_Pnt(10, 10, 2)).Shape()
    upper = BRepPrimAPI_MakeBox(gp_Pnt(3, 3, 2), gp_Pnt(7, 7, 4)).Shape()
    ref = _reference(BRepAlgoAPI_Fuse(lower, upper).Shape(), 2.0)
    assert ref.region.symmetric_difference(shapely.box(0, 0, 10, 10)).area < 1e-6
