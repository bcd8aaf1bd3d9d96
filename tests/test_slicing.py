"""Whole-pipeline results against analytic sections."""

import numpy as np
import pytest
from conftest import radial_errors
from hypothesis import given, settings
from hypothesis import strategies as st

from pointslice import Model, slice_model
from pointslice.model import sphere

EPS = 0.05


def test_sphere_every_layer_one_closed_circle(sphere_result):
    layers = sphere_result.layers
    assert len(layers) == 400  # 40 mm at 0.1 mm
    for layer in layers:
        assert len(layer.contours) == 1, layer.index
        c = layer.contours[0]
        assert c.closed
        r = np.sqrt(20**2 - (layer.z - 20) ** 2)
        err = radial_errors(c, (0, 0), r)
        assert np.abs(err).max() < EPS, (layer.index, np.abs(err).max())


def test_sphere_refined_accuracy(sphere_result):
    worst = []
    for layer in sphere_result.layers:
        r = np.sqrt(20**2 - (layer.z - 20) ** 2)
        worst.append(np.abs(radial_errors(layer.contours[0], (0, 0), r)).max())
    worst = np.array(worst)
    assert worst.max() < 0.5 * EPS
    assert np.percentile(worst, 99) < 0.25 * EPS


def test_torus_two_circles_in_middle_band(torus_result):
    for layer in torus_result.layers:
        dz = layer.z - 10  # placed on the plate: centre at z = 10
        h = np.sqrt(10**2 - dz**2)
        radii = sorted([30 - h, 30 + h])
        assert len(layer.contours) == 2, layer.index
        got = sorted(layer.contours, key=lambda c: np.abs(c.control_points).max())
        for c, r in zip(got, radii):
            assert c.closed
            assert np.abs(radial_errors(c, (0, 0), r)).max() < EPS, (layer.index, r)


def test_closed_contours_are_counter_clockwise(torus_result):
    for layer in torus_result.layers[::20]:
        for c in layer.contours:
            p = c.sample(500)
            area = 0.5 * np.sum(p[:-1, 0] * p[1:, 1] - p[1:, 0] * p[:-1, 1])
            assert area > 0


@pytest.mark.parametrize("radius", [0.2, 0.5])
def test_thin_pin_sections_are_round(radius):
    # a pin 4 to 10 cells across: a plane fitted over 3 x 3 cells sits inside the arc (by
    # 0.8 eps at 0.2 mm before the chord bias was undone); every section within eps / 8
    from pointslice.model import cylinder

    r = slice_model(cylinder(radius, 1.0), 0.1, EPS, jobs=1)
    centre = (r.bbox[0, :2] + r.bbox[1, :2]) / 2
    for layer in r.layers[1:-1]:
        (c,) = layer.contours
        assert np.abs(radial_errors(c, centre, radius)).max() < EPS / 8, layer.z


def test_paper_mode_within_eps():
    r = slice_model(sphere(8), layer_height=0.2, epsilon=EPS, refine="none", jobs=1)
    for layer in r.layers:
        rad = np.sqrt(8**2 - (layer.z - 8) ** 2)
        (c,) = layer.contours
        assert np.abs(radial_errors(c, (0, 0), rad)).max() < EPS
        assert c.max_error <= EPS


def test_teapot_layers(teapot_result):
    layers = teapot_result.layers
    assert len(layers) > 600
    for layer in layers:
        assert layer.contours, f"layer {layer.index} at z={layer.z} is empty"
        body = max(layer.contours, key=lambda c: c.n_samples)
        assert body.closed, f"layer {layer.index}: the body's contour is open"
    # open curves only where a plane cuts an open end (spout tip, handle ends, lid gap)
    opens = [(layer.index, layer.z) for layer in layers for c in layer.contours if not c.closed]
    assert len(opens) < 0.05 * len(layers)


def test_teapot_bpt_file_reads_like_builtin(shared_model):
    from pointslice.model import load_model, teapot
    from pointslice.model.builtin import TEAPOT_SCALE

    path = shared_model("teapot.bpt")
    a = load_model(path, scale=TEAPOT_SCALE)
    b = load_model(teapot())
    assert len(a.surfaces) == 32
    assert np.allclose(a.bbox(), b.bbox())


def test_jobs_do_not_change_the_result():
    m = sphere(6)
    a = slice_model(m, layer_height=0.3, epsilon=EPS, jobs=1, chunk_points=100_000)
    b = slice_model(m, layer_height=0.3, epsilon=EPS, jobs=2, chunk_points=100_000)
    assert len(a.layers) == len(b.layers)
    for la, lb in zip(a.layers, b.layers):
        assert len(la.contours) == len(lb.contours)
        for ca, cb in zip(la.contours, lb.contours):
            assert np.array_equal(ca.knots, cb.knots)
            assert np.array_equal(ca.control_points, cb.control_points)


@settings(max_examples=5, deadline=None)
@given(st.floats(-500, 500), st.floats(-500, 500))
def test_xy_translation_moves_contours_only(dx, dy):
    base = sphere(4)
    moved = Model([s.transformed(translate=(dx, dy, 0)) for s in base.surfaces], source="moved")
    for model, (cx, cy) in ((base, (0, 0)), (moved, (dx, dy))):
        r = slice_model(model, layer_height=0.5, epsilon=EPS, jobs=1)
        for layer in r.layers:
            rad = np.sqrt(4**2 - (layer.z - 4) ** 2)
            (c,) = layer.contours
            assert np.abs(radial_errors(c, (cx, cy), rad)).max() < 0.5 * EPS


@settings(max_examples=4, deadline=None)
@given(st.floats(0.0, 1.0))
def test_z_shift_keeps_sections(shift):
    # planes are placed from the model's lowest point, so lifting the model changes nothing
    base = sphere(3)
    lifted = Model([s.transformed(translate=(0, 0, 7 + shift)) for s in base.surfaces], source="lifted")
    a = slice_model(base, layer_height=0.4, epsilon=EPS, jobs=1)
    b = slice_model(lifted, layer_height=0.4, epsilon=EPS, jobs=1)
    assert [round(la.z, 9) for la in a.layers] == [round(lb.z, 9) for lb in b.layers]
    for la, lb in zip(a.layers, b.layers):
        pa, pb = la.contours[0].sample(400), lb.contours[0].sample(400)
        ra, rb = np.linalg.norm(pa, axis=1).mean(), np.linalg.norm(pb, axis=1).mean()
        assert abs(ra - rb) < 0.25 * EPS


def test_flat_face_exactly_on_a_slicing_plane():
    """A stepped cylinder whose step face lies on the plane z = 5.05 (= (50 + 1/2) 0.1).

    The face counts as above the plane, so that layer shows the wider part below it: one
    closed circle of radius 10, no speckle of spurious curves.
    """
    from pointslice.model import revolve

    lin = np.array([0, 0, 1, 1], float)
    parts = [
        revolve([[0, 0], [10, 0]], [1, 1], lin, 1),
        revolve([[10, 0], [10, 5.05]], [1, 1], lin, 1),
        revolve([[10, 5.05], [5, 5.05]], [1, 1], lin, 1),
        revolve([[5, 5.05], [5, 10]], [1, 1], lin, 1),
        revolve([[5, 10], [0, 10]], [1, 1], lin, 1),
    ]
    r = slice_model(Model(parts, source="step"), layer_height=0.1, epsilon=EPS, jobs=2)
    layer = r.layers[50]
    assert abs(layer.z - 5.05) < 1e-9
    (c,) = layer.contours
    assert c.closed
    assert np.abs(radial_errors(c, (0, 0), 10.0)).max() < EPS
    for other in (r.layers[49], r.layers[51]):
        (c,) = other.contours
        rad = 10.0 if other.z < 5.05 else 5.0
        assert np.abs(radial_errors(c, (0, 0), rad)).max() < EPS


@settings(max_examples=40, deadline=None)
@given(st.floats(0.02, 0.4), st.floats(0.05, 0.5), st.integers(1, 30), st.integers(0, 2**32 - 1))
def test_layer_buckets_hold_every_slab_point(lam, eps_ratio, k, seed):
    # the grouping must give each plane exactly the points a mask of its slab selects, in order
    from pointslice.api import slabs

    eps = eps_ratio * lam * 2
    rng = np.random.default_rng(seed)
    planes = 3.0 + (np.arange(k) + 0.5) * lam
    pts = rng.uniform([0, 0, planes[0] - 2 * eps], [1, 1, planes[-1] + 2 * eps], size=(2000, 3))
    # points on the slab edges, where the bucket index rounds either way
    edge = np.repeat(planes, 4) + np.tile([-eps, eps, 0, -eps * (1 - 1e-15)], k)
    pts[: len(edge), 2] = edge
    zmin, zmax = planes[0] - eps, planes[-1] + eps
    out, starts, n_in = slabs(pts, planes, lam, eps, zmin, zmax)
    assert n_in == int(((pts[:, 2] >= zmin) & (pts[:, 2] <= zmax)).sum())
    for i, zi in enumerate(planes):
        want = pts[(pts[:, 2] >= zi - eps) & (pts[:, 2] < zi + eps)]
        assert np.array_equal(out[starts[i] : starts[i + 1]], want)
