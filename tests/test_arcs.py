"""G2/G3 walls: arcs fitted to the offsets of the exact curves, checked by recomputing each
arc from its G-code (gcodeparser, a parser written by others) against the analytic circle."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pointslice import Model, slice_model
from pointslice.export.arcs import fit_arcs
from pointslice.export.formats import ExportOptions, export
from pointslice.export.profiles import Profile
from pointslice.model import revolve

EPS = 0.05
LAM = 0.2
LIN = np.array([0, 0, 1, 1], float)
R = 8.0
PROFILE = Profile(layer_height=LAM, first_layer_height=LAM, perimeters=2, top_solid_layers=2,
                  bottom_solid_layers=2, arcs=True)


def test_fit_arcs_on_a_circle_and_a_line():
    # a slot: two half circles of radius 3 joined by straight sides 10 long, 0.05 mm samples
    rng = np.random.default_rng(1)
    t = np.linspace(-np.pi / 2, np.pi / 2, 200)
    right = np.column_stack([10 + 3 * np.cos(t), 3 * np.sin(t)])
    left = np.column_stack([-3 * np.cos(t), -3 * np.sin(t)])
    top = np.column_stack([np.linspace(10, 0, 200), np.full(200, 3.0)])
    bottom = np.column_stack([np.linspace(0, 10, 200), np.full(200, -3.0)])
    loop = np.vstack([bottom, right[1:], top[1:], left[1:]])
    loop += rng.normal(scale=1e-4, size=loop.shape)  # noise well under the tolerance
    tol = 0.002
    pieces = fit_arcs(loop, tol)
    assert pieces.end[-1] == len(loop) - 1
    # two straight sides, two half circles: a handful of pieces, not hundreds
    assert len(pieces.end) <= 8
    starts = np.concatenate([[0], pieces.end[:-1]])
    for s, e, arc, c, ccw in zip(starts, pieces.end, pieces.arc, pieces.centre, pieces.ccw):
        span = loop[s:e + 1]
        if arc:
            assert ccw  # the loop runs counter-clockwise
            r = np.hypot(*(span - c).T)
            assert np.abs(r - np.hypot(*(loop[s] - c))).max() <= tol + 1e-12
            # the centres are the half circles' (0, 0) and (10, 0), the radius 3
            assert min(np.hypot(*(c - (0, 0))), np.hypot(*(c - (10, 0)))) < 0.01
            assert abs(r.mean() - 3) < 0.01
        else:
            a, b = loop[s], loop[e]
            u, v = b - a, span - a
            d = np.abs(u[0] * v[:, 1] - u[1] * v[:, 0]) / np.hypot(*u)
            assert d.max() <= tol + 1e-12
    arc_len = sum(e - s for s, e, a in zip(starts, pieces.end, pieces.arc) if a)
    assert arc_len >= 0.9 * 2 * 199  # the half circles are arcs, not lines


@pytest.fixture(scope="module")
def cylinder_gcode(tmp_path_factory):
    side = revolve([[R, 0], [R, 1.0]], [1, 1], LIN, 1, "side")
    bottom = revolve([[0, 0], [R, 0]], [1, 1], LIN, 1, "bottom")
    top = revolve([[R, 1.0], [0, 1.0]], [1, 1], LIN, 1, "top")
    result = slice_model(Model([side, bottom, top], source="cyl"), layer_height=LAM, epsilon=EPS, jobs=1)
    out = tmp_path_factory.mktemp("arcs")
    (path,) = export(result, out, ["gcode"], ExportOptions(PROFILE))["gcode"]
    # how far the fitted contours themselves lie from the analytic circle (the slicer's
    # error, not the exporter's), from the B-splines sampled densely
    spline_dev = max(np.abs(np.hypot(*c.sample(count=20000).T) - R).max()
                     for layer in result.layers for c in layer.contours)
    return path, result, spline_dev


def _wall_arcs(path):
    """(start, end, centre, clockwise, E, type) of every G2/G3 move, from gcodeparser."""
    from gcodeparser import parse_gcode_lines

    x = y = 0.0
    kind = None
    arcs, lines = [], []
    for raw in path.read_text().splitlines():
        if raw.startswith(";TYPE:"):
            kind = raw[6:]
            continue
        for g in parse_gcode_lines([raw]):
            p = g.params
            if g.command_str in ("G0", "G1", "G2", "G3"):
                nx, ny = float(p.get("X", x)), float(p.get("Y", y))
                if g.command_str in ("G2", "G3"):
                    c = (x + float(p["I"]), y + float(p["J"]))
                    arcs.append(((x, y), (nx, ny), c, g.command_str == "G2", float(p.get("E", 0)), kind))
                elif float(p.get("E", 0)) > 0 and (nx, ny) != (x, y):
                    lines.append(((x, y), (nx, ny), float(p["E"]), kind))
                x, y = nx, ny
    return arcs, lines


def test_arcs_lie_on_the_exact_offsets(cylinder_gcode):
    path, result, spline_dev = cylinder_gcode
    assert spline_dev < EPS / 10
    arcs, lines = _wall_arcs(path)
    w = PROFILE.extrusion_width
    walls = [a for a in arcs if a[5] in ("External perimeter", "Perimeter")]
    assert len(walls) > 0
    b = result.bbox
    centre = np.array(PROFILE.bed_centre)  # the part's box centre goes there
    assert np.allclose([(b[0, 0] + b[1, 0]) / 2, (b[0, 1] + b[1, 1]) / 2], 0, atol=1e-6)
    worst = 0.0
    for start, end, c, cw, e, kind in walls:
        start, end, c = np.array(start), np.array(end), np.array(c)
        r = np.hypot(*(start - c))
        assert abs(np.hypot(*(end - c)) - r) < 2e-4  # a consistent arc (4 decimals written)
        a0 = np.arctan2(*(start - c)[::-1])
        turn = np.mod(np.arctan2(*(end - c)[::-1]) - a0, 2 * np.pi)
        turn = turn - 2 * np.pi if cw else turn
        t = np.linspace(0, 1, 200)
        pts = c + r * np.column_stack([np.cos(a0 + turn * t), np.sin(a0 + turn * t)])
        want = R - w / 2 if kind == "External perimeter" else R - 1.5 * w
        worst = max(worst, np.abs(np.hypot(*(pts - centre).T) - want).max())
        # E per mm of arc as for a bead 0.45 x 0.2 over the 1.75 mm filament
        bead = (w - LAM) * LAM + np.pi * LAM ** 2 / 4
        assert e / (r * abs(turn)) == pytest.approx(bead / (np.pi * 1.75 ** 2 / 4), rel=1e-3)
    # the arcs lie within eps/10 of the exact offsets of the contours (and of the circle
    # within the contours' own error)
    assert worst <= PROFILE.arc_tolerance * EPS + spline_dev, worst
    # a circle's wall is a few arcs, not a polygon: no wall line at all here
    wall_lines = [m for m in lines if m[3] in ("External perimeter", "Perimeter")]
    n_layers = len(result.layers)
    assert len(walls) <= 8 * 2 * n_layers
    assert len(wall_lines) <= len(walls) // 4


def test_sparse_samples_on_lines_are_not_an_arc():
    # an L of two long edges, three samples: the circle through them strays far from the
    # path between the samples, so the fit must give two lines
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    pieces = fit_arcs(pts, 0.002)
    assert not pieces.arc.any() and pieces.end.tolist() == [1, 2]
    # a square's four corners and back: four lines
    sq = np.array([[0, 0], [5, 0], [5, 5], [0, 5], [0, 0]], float)
    assert not fit_arcs(sq, 0.002).arc.any()


# two discs, radii 5 and 3, centres 7.5 apart: their union's boundary has two notches where
# the circles cross at 37 degrees (the outside wedge), corners of the contour that evenly
# spaced samples cut by a chord
DISCS = ((0.0, 0.0, 5.0), (7.5, 0.0, 3.0))


def _union_outline(step):
    """Samples every ``step`` of the union's boundary, from the analytic circles (the notch
    points, where they cross, included)."""
    (x1, _, r1), (x2, _, r2) = DISCS
    xc = (x2**2 + r1**2 - r2**2) / (2 * x2)  # the crossing points (xc, +-yc)
    yc = np.sqrt(r1**2 - xc**2)
    a1 = np.arctan2(yc, xc - x1)  # big circle: from the lower notch round the left side
    a2 = np.arctan2(yc, xc - x2)  # small circle: from the upper notch round the right side
    t1 = np.linspace(a1, 2 * np.pi - a1, int(2 * (np.pi - a1) * r1 / step))
    t2 = np.linspace(-a2, a2, int(2 * a2 * r2 / step))
    big = np.column_stack([x1 + r1 * np.cos(t1), r1 * np.sin(t1)])  # upper notch to lower
    small = np.column_stack([x2 + r2 * np.cos(t2), r2 * np.sin(t2)])
    return np.vstack([big, small[1:-1]])


@pytest.fixture(scope="module")
def discs_result():
    import shapely

    from pointslice.api import SliceResult
    from pointslice.fitting.bspline import fit_chain
    from pointslice.params import SliceParams
    from pointslice.slicing.output import Layer

    contour = fit_chain(_union_outline(0.01), True, 2e-4, corner_angle=40)
    u, mult = np.unique(contour.knots, return_counts=True)
    assert (mult[1:-1] >= contour.degree).sum() >= 1  # the notches are corners of the curve
    layers = tuple(Layer(i, LAM * (i + 0.5), (contour,)) for i in range(3))
    bbox = np.array([[-5.0, -5.0, 0.0], [10.5, 5.0, 3 * LAM]])
    result = SliceResult(SliceParams(layer_height=LAM, epsilon=EPS), Model([], source="discs", points=bbox), bbox, layers,
                         0, {}, {})
    # the exact region: shapely's union of the two circles at 2048 segments a quarter (chords
    # within 2e-6 mm of the circles), its boundary every 0.001 mm
    exact = shapely.union_all([shapely.Point(x, y).buffer(r, quad_segs=2048) for x, y, r in DISCS])
    tree = cKDTree(shapely.get_coordinates(shapely.segmentize(exact.boundary, 0.001)))
    fit_dev = shapely.distance(exact.boundary, shapely.points(contour.sample(count=4000))).max()
    return result, tree, fit_dev


@pytest.mark.parametrize("arcs", [True, False])
def test_walls_go_into_the_notches_of_a_union(discs_result, arcs, tmp_path):
    from dataclasses import replace

    result, tree, fit_dev = discs_result
    assert fit_dev < 5e-4
    prof = replace(PROFILE, arcs=arcs)
    (path,) = export(result, tmp_path, ["gcode"], ExportOptions(prof))["gcode"]
    arc_moves, lines = _wall_arcs(path)
    pts = []
    for start, end, c, cw, _, kind in arc_moves:
        if kind == "External perimeter":
            start, end, c = np.array(start), np.array(end), np.array(c)
            r = np.hypot(*(start - c))
            a0 = np.arctan2(*(start - c)[::-1])
            turn = np.mod(np.arctan2(*(end - c)[::-1]) - a0, 2 * np.pi)
            turn = turn - 2 * np.pi if cw else turn
            t = a0 + turn * np.linspace(0, 1, max(int(abs(turn) * r / 0.005), 2))
            pts.append(c + r * np.column_stack([np.cos(t), np.sin(t)]))
    for start, end, _, kind in lines:
        if kind == "External perimeter":
            n = max(int(np.hypot(*np.subtract(end, start)) / 0.005), 2)
            pts.append(np.linspace(start, end, n))
    assert pts and (arcs or not arc_moves)
    pts = np.vstack(pts) - np.array(PROFILE.bed_centre) + (bbox_centre := result.bbox[:, :2].mean(axis=0))
    assert np.allclose(bbox_centre, [2.75, 0.0])
    d = tree.query(pts)[0]
    # every wall point at w/2 from the union's boundary, within eps/10 (and the contour's own
    # distance from the circles): at the notches too, where the wall is an arc about the
    # notch point
    w = prof.extrusion_width
    notch = np.hypot(pts[:, 0] - 4.8167, np.abs(pts[:, 1]) - 1.3437) < 2 * w
    assert notch.sum() > 10
    assert np.abs(d - w / 2).max() <= prof.arc_tolerance * EPS + fit_dev, np.abs(d - w / 2).max()


def test_polyline_rings_hold_eps_over_20_at_corners_and_tight_bends(discs_result):
    # the rings every polyline format shares (CLI, PNG, 3MF): within eps / 20 of the B-spline
    # both ways, at the union's notches (corners of the curve) and round the ends of a thin
    # ellipse (radius b^2 / a = 0.03 mm there, where 0.05 mm spacing strays 0.01 mm)
    import shapely

    from pointslice.export.common import rings
    from pointslice.fitting.bspline import fit_chain
    from pointslice.slicing.output import Layer

    result, _, _ = discs_result
    t = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    ellipse = fit_chain(np.column_stack([3.0 * np.cos(t), 0.3 * np.sin(t)]), True, 2e-5, corner_angle=40)
    for contour in (result.layers[0].contours[0], ellipse):
        layer = Layer(0, 0.05, (contour,))
        (ring,) = rings(result, layer)
        dense = contour.sample(count=200000)
        ring_line = shapely.LinearRing(ring.points)
        worst = shapely.distance(ring_line, shapely.points(dense)).max()
        assert worst <= EPS / 20, worst
        # the other way: every point of the ring's chords near the curve (its dense
        # polyline's chords, 0.0002 mm apart, lie within 1e-8 mm of it)
        chords = shapely.points(shapely.get_coordinates(shapely.segmentize(ring_line, 0.001)))
        tree = shapely.STRtree(shapely.linestrings(np.stack([dense[:-1], dense[1:]], axis=1)))
        back = tree.query_nearest(chords, return_distance=True)[1].max()
        assert back <= EPS / 20 + 1e-8, back


@pytest.mark.parametrize("tol", [2e-4, 7.5e-4, 5e-3])
def test_flat_polylines_hold_their_tolerance_both_ways(discs_result, tol):
    # the G-code's wall rings (each Bezier segment halved until its control points bound it
    # near its chord): within tol of the B-spline both ways (the curve densely sampled,
    # 200000 points, against the polyline; the chords' points against that dense curve), the
    # notches (corners of the curve) among the points, on the union of two discs and round
    # a thin ellipse's ends (radius of curvature b^2 / a = 0.03 mm)
    import shapely

    from pointslice.export.regions import flat_polyline
    from pointslice.fitting.bspline import fit_chain

    result, _, _ = discs_result
    t = np.linspace(0, 2 * np.pi, 20000, endpoint=False)
    ellipse = fit_chain(np.column_stack([3.0 * np.cos(t), 0.3 * np.sin(t)]), True, 2e-5, corner_angle=40)
    for contour in (result.layers[0].contours[0], ellipse):
        pts = flat_polyline(contour, tol)
        ring = shapely.LinearRing(pts)
        dense = contour.sample(count=200000)
        assert shapely.distance(ring, shapely.points(dense)).max() <= tol
        chords = shapely.points(shapely.get_coordinates(shapely.segmentize(ring, 0.001)))
        # the dense polyline's chords are within 1e-8 mm of the curve (0.0002 mm apart, radii
        # from 0.03 mm): the distance to the nearest of them
        tree = shapely.STRtree(shapely.linestrings(np.stack([dense[:-1], dense[1:]], axis=1)))
        assert tree.query_nearest(chords, return_distance=True)[1].max() <= tol + 1e-8
    contour = result.layers[0].contours[0]
    u, mult = np.unique(contour.knots[contour.degree:-contour.degree], return_counts=True)
    corners = contour.spline()(np.r_[contour.knots[contour.degree], u[1:-1][mult[1:-1] >= contour.degree]])
    assert len(corners) == 2 and cKDTree(flat_polyline(contour, 7.5e-4)).query(corners)[0].max() < 1e-9
