"""Valid output: simple contours, none crossing another, valid regions, no zero-area ring
(issue 13, must-show 5), checked with shapely on densely sampled curves."""

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from pointslice import Model, api, slice_model
from pointslice.export.regions import Defect, layer_polygons, layer_rings, roles, validate_layer
from pointslice.fitting import bspline
from pointslice.fitting.bspline import cut_loops, fit_chain, is_simple
from pointslice.model import cylinder, sphere, torus
from pointslice.params import SliceParams
from pointslice.slicing.boundary import unfold_flat
from pointslice.slicing.grid import Grid
from pointslice.slicing.output import Layer

EPS = 0.05


def slice_planes(model, planes, layer_height=0.1, epsilon=EPS, scale=1.0):
    """Only the layers ``planes`` (indices) of a model, each sliced as the whole run would."""
    params = SliceParams(layer_height=layer_height, epsilon=epsilon, jobs=1)
    model, params, plan, bbox, z, _ = api.prepare(model, params, scale)
    api.init_worker(model, plan, params, Grid.around(bbox, epsilon), z)
    try:
        return [layer for i in planes for layer in api.run_chunk((i, i + 1))[0]], z
    finally:
        api.release_worker()


def dense_simple(contour, spacing=0.002):
    """Independent of the checker: shapely on the curve sampled evenly every ``spacing``."""
    pts = contour.sample(spacing=spacing)
    if contour.closed:
        pts = pts[:-1]
        return shapely.LinearRing(pts).is_simple
    return shapely.LineString(pts).is_simple


# teapot layers where two bodies meet (spout and handle into the body) and the spout's tip
TEAPOT_BAD = (165, 194, 264, 409, 493, 494, 495)
# z 49.55, 57 nm under the spout's highest point: its exact section there is a loop about
# 0.02 x 0.16 mm, itself under eps^2 in area
SPOUT_TOP = 495
# acute notches where the handle meets the body (z 17.45 and 17.95)
TEAPOT_NOTCH = (174, 179)


@pytest.fixture(scope="module")
def teapot_bad():
    layers, z = slice_planes("teapot", TEAPOT_BAD + TEAPOT_NOTCH)
    return layers, z


def test_teapot_junction_layers_valid(teapot_bad):
    layers, z = teapot_bad
    for layer in layers:
        # the planes are z0 + (k + 1/2) lambda above the lowest point
        assert layer.z == pytest.approx(z[0] + layer.index * 0.1)
        assert validate_layer(layer, EPS) == [], layer.index
        for c in layer.contours:
            assert dense_simple(c), (layer.index, "self-crossing")
            if c.closed:
                # (the spout top's loop is smaller than eps^2: measured against the exact
                # section in the next test)
                least = 0.0 if layer.index == SPOUT_TOP else EPS**2
                assert shapely.Polygon(c.sample(spacing=0.002)).area > least, (layer.index, "zero area")
        region = layer_polygons(layer, EPS / 20)
        assert region.is_valid and not region.is_empty


def test_teapot_spout_top_is_the_exact_tiny_loop(teapot_bad):
    # the spout lip's highest point (z 49.550057) lies on the seam of patches 18 and 19: the
    # exact section at z 49.55 is a closed loop about 0.02 x 0.16 mm, not an open stretch
    # (it came out open, a 0.15 mm gap, its band four cells of one column). Every contour
    # closed, enclosing area, and the layer within eps/2 of OpenCascade's section both ways
    # (the section's side finds the tip loop: the next contour is 40 mm away)
    pytest.importorskip("OCP")
    from pointslice.evaluation.accuracy import surfaces_to_shape
    from pointslice.evaluation.exact import compare_layer, exact_section
    from pointslice.model import load_model

    layers, _ = teapot_bad
    (top,) = [layer for layer in layers if layer.index == SPOUT_TOP]
    assert top.contours and all(c.closed for c in top.contours) and not top.gaps
    for c, role in zip(top.contours, top.roles):
        assert role in ("outer", "hole")
        assert shapely.Polygon(c.sample(spacing=0.002)).area > 0
    assert validate_layer(top, EPS) == []
    exact = exact_section(surfaces_to_shape(load_model("teapot")), top.z)
    far = compare_layer(top, exact, step=0.002)
    assert far.to_exact_max < EPS / 2 and far.to_contours_max < EPS / 2, far


def test_teapot_handle_notch_matches_the_exact_outline(teapot_bad):
    # OpenCascade's exact section of the same surfaces, its interior walls removed: the
    # notch's tip was 1.27 and 4.7 eps off before the walls were intersected there
    pytest.importorskip("OCP")
    from scipy.spatial import cKDTree

    from pointslice.evaluation.accuracy import surfaces_to_shape
    from pointslice.evaluation.exact import exact_section, outline_loops
    from pointslice.model import load_model

    shape = surfaces_to_shape(load_model("teapot"))
    layers, _ = teapot_bad
    for layer in layers:
        if layer.index not in TEAPOT_NOTCH:
            continue
        exact = np.vstack(outline_loops(exact_section(shape, layer.z)))
        pts = np.vstack([c.sample(spacing=0.002) for c in layer.contours])
        assert cKDTree(exact).query(pts)[0].max() < EPS / 2, layer.index
        assert cKDTree(pts).query(exact)[0].max() < EPS / 2, layer.index


def _circle_union_distance(pts, centres, r):
    """Distance of each point from the outline of the union of discs of radius r."""
    d = np.stack([np.linalg.norm(pts - c, axis=1) - r for c in centres])
    return np.abs(d.min(axis=0))


@pytest.mark.parametrize("d", [12.0, 17.0, 19.0])
def test_two_cylinders_union_has_the_junction_corner(d):
    # the notch between the two walls opens at 106, 64 and 36 degrees: at the sharper two
    # the cells cannot enter its tip, and the samples bridge it a cell short
    r = 10.0
    a = cylinder(r, 3.0)
    b = Model([s.transformed(translate=(d, 0, 0)) for s in a.surfaces], source="b")
    result = slice_model(Model(a.surfaces + b.surfaces, source="two cylinders"), 1.0, EPS, jobs=1)
    centres = np.array([[0.0, 0.0], [d, 0.0]])
    # the circles meet at x = d / 2, y = +-sqrt(r^2 - (d / 2)^2)
    corners = np.array([[d / 2, np.sqrt(r**2 - (d / 2) ** 2)], [d / 2, -np.sqrt(r**2 - (d / 2) ** 2)]])
    for layer in result.layers:
        (c,) = layer.contours  # one outline, no inner walls
        assert c.closed
        assert validate_layer(layer, EPS) == []
        assert dense_simple(c)
        pts = c.sample(spacing=0.005)
        assert _circle_union_distance(pts, centres, r).max() < EPS
        for x in corners:
            near = np.linalg.norm(pts - x, axis=1)
            assert near.min() < EPS / 4, (layer.index, near.min())
            # no loop at the junction: the curve stays outside both discs' interiors
            inside = np.linalg.norm(pts[near < 1.0][:, None] - centres, axis=2).min(axis=1)
            assert inside.min() > r - EPS


def test_sphere_and_torus_layers_valid():
    for model in (sphere(8.0), torus(12.0, 4.0)):
        result = slice_model(model, 0.8, EPS, jobs=1)
        for layer in result.layers:
            assert validate_layer(layer, EPS) == [], (model.source, layer.index)


def _ring(points, closed=True):
    return bspline._polyline(np.asarray(points, float), closed, len(points))


def test_checker_finds_each_defect():
    bow = _ring([[0, 0], [1, 1], [1, 0], [0, 1]])  # a figure eight
    flat = _ring([[5, 0], [6, 0], [7, 0], [6, 0]])  # out and back along a line
    a = _ring([[10, 0], [12, 0], [12, 2], [10, 2]])
    b = _ring([[11, 1], [13, 1], [13, 3], [11, 3]])  # crosses a
    found = {p.defect for p in validate_layer(Layer(0, 0.0, (bow, flat, a, b)), EPS)}
    assert found == {Defect.SELF_CROSSING, Defect.ZERO_AREA, Defect.CROSSING, Defect.INVALID_REGION}
    good = Layer(0, 0.0, (_ring([[0, 0], [4, 0], [4, 4], [0, 4]]), _ring([[1, 1], [1, 2], [2, 2], [2, 1]])))
    assert validate_layer(good, EPS) == []


def test_cut_loops_cuts_a_small_loop_only():
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    q = np.column_stack([10 * np.cos(t), 10 * np.sin(t)])
    # a tip traced past itself: two samples folded back across the chord between them
    q[50:52] = q[52] + np.array([[0.01, -0.03], [-0.02, 0.04]])
    assert not shapely.LinearRing(q).is_simple
    cut, keep = cut_loops(q, True, EPS**2)
    assert shapely.LinearRing(cut).is_simple
    assert len(cut) >= len(q) - 3 and np.all(np.diff(keep) >= 0)
    # a figure eight's lobes are bodies, not defects: left alone
    s = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    eight = np.column_stack([np.sin(s), np.sin(s) * np.cos(s)]) * 5
    assert len(cut_loops(eight, True, EPS**2)[0]) == len(eight)


def test_fit_of_a_tip_traced_past_itself_is_simple():
    # the samples at an acute tip of the teapot's spout lip (layer 493), in cells: the two
    # samples at the tip fold back across each other
    tip = np.array([[7.810, 2.344], [6.847, 2.177], [5.881, 1.975], [4.909, 1.823], [3.943, 1.631],
                    [2.872, 1.109], [1.929, 0.880], [0.964, 0.689], [-0.027, -0.019], [-0.001, 0.044],
                    [0.017, -0.882], [0.838, -1.314], [1.848, -1.403], [2.816, -1.586], [3.867, -1.933],
                    [4.875, -2.020], [5.845, -2.143]]) * EPS
    assert not shapely.LineString(tip).is_simple
    c = fit_chain(tip, False, EPS / 5, 3, hard_tolerance=EPS, corner_angle=40.0)
    assert is_simple(c, 0.1 * EPS) and dense_simple(c, 0.0005)
    # still the samples' curve: every sample within eps of it
    dist = np.linalg.norm(tip[:, None] - c.sample(spacing=0.001)[None], axis=2).min(axis=1)
    assert dist.max() < EPS


def test_unfold_flat_opens_an_out_and_back_ring():
    xy = np.array([[0.0, -1.5], [0.0, -0.5], [0.2, 0.5], [-0.1, 0.0], [0.2, 0.5], [0.0, -0.5]])
    chain = np.zeros((6, 2), np.int64)
    out, _, _, closed = unfold_flat(xy, chain, None, True)
    assert not closed
    assert len(out) == 4 and shapely.LineString(out).is_simple
    ring = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 3.0], [0.0, 3.0]])
    assert unfold_flat(ring, chain[:4], None, True)[3]
    # a "ring" of one sample (a curve of a single BLACK cell) is a point, not an outer
    assert not unfold_flat(xy[:1], chain[:1], None, True)[3]


def _contours(data):
    # as the slicing makes them: fitted (the fit drops repeated points), a polyline where short
    return tuple(fit_chain(np.asarray(p, float), closed, EPS / 5, 3, hard_tolerance=EPS, corner_angle=40.0)
                 for p, closed in data)


points = st.lists(st.tuples(st.integers(-4, 4), st.integers(-4, 4)), min_size=1, max_size=7)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.tuples(points, st.booleans()), min_size=1, max_size=5))
def test_region_building_never_raises(data):
    # rings on a coarse lattice: repeated points, collinear rings, crossings, shared edges
    layer = Layer(0, 0.0, _contours([(np.asarray(p) * 0.5, closed) for p, closed in data]))
    assert {r.index for r in layer_rings(layer, EPS / 20)} <= set(range(len(layer.contours)))
    assert len(roles(layer, EPS / 20)) == len(layer.contours)
    region = layer_polygons(layer, EPS / 20)
    assert region.geom_type in ("Polygon", "MultiPolygon") and region.is_valid
    validate_layer(layer, EPS)


def test_sparse_random_cloud_slices_without_geos_errors():
    # a cloud too sparse for eps: contours cross and collapse; regions are still made
    # (this seed raised "Overlay input is mixed-dimension" from make_valid before)
    rng = np.random.default_rng(4)
    pts = rng.uniform([0, 0, 0], [4, 4, 1.5], (int(rng.integers(200, 3000)), 3))
    result = slice_model(Model(points=pts, source="cloud"), 0.3, 0.1, jobs=1)
    for layer in result.layers:
        region = layer_polygons(layer, 0.005)
        assert region.geom_type in ("Polygon", "MultiPolygon") and region.is_valid


@settings(max_examples=3, deadline=None, derandomize=True)
@given(st.integers(0, 2**31 - 1), st.integers(1, 3))
def test_random_patches_slice_to_valid_regions(seed, count):
    # free-form sheets in any position: open curves, tangencies, sheets crossing each other
    from pointslice.model.surface import Surface

    rng = np.random.default_rng(seed)
    surfaces = [Surface.bezier(rng.uniform([0, 0, 0], [4, 4, 2], (4, 4, 3))) for _ in range(count)]
    result = slice_model(Model(surfaces, source="patches"), 0.4, 0.1, jobs=1)
    for layer in result.layers:
        region = layer_polygons(layer, 0.005)
        assert region.geom_type in ("Polygon", "MultiPolygon") and region.is_valid
        for p in validate_layer(layer, 0.1):
            assert p.defect is not Defect.ZERO_AREA, (layer.index, p)
