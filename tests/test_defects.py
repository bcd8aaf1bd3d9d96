"""Defective models: each against the clean model's exact section, both ways within eps."""

import numpy as np
import pytest
import shapely
from scipy.spatial import cKDTree

from pointslice import Model, slice_model
from pointslice.model import sphere
from pointslice.testing import defects

EPS = 0.05
R = 10.0
LH = 0.5


@pytest.fixture(scope="module")
def split():
    return defects.split_bezier(sphere(R))  # 8 patches, the pole patches with collapsed edges


def circle(cx, cy, r, n=8000):
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return np.c_[cx + r * np.cos(t), cy + r * np.sin(t)]


def both_ways(contours, exact):
    got = np.vstack([c.sample(spacing=0.005) for c in contours])
    return max(cKDTree(exact).query(got)[0].max(), cKDTree(got).query(exact)[0].max())


def check_sphere_layers(result, cx=0.0, cy=0.0):
    for layer in result.layers:
        assert len(layer.contours) == 1 and layer.contours[0].closed, (layer.index, len(layer.contours))
        r = np.sqrt(R**2 - (layer.z - R) ** 2)
        assert both_ways(layer.contours, circle(cx, cy, r)) < EPS, layer.index


def run(model):
    return slice_model(model, layer_height=LH, epsilon=EPS, jobs=2)


def test_split_sphere_is_clean(split):
    check_sphere_layers(run(split))


@pytest.mark.parametrize("gap", [0.25 * EPS, 0.5 * EPS, 0.9 * EPS])
def test_cracks_below_eps(split, gap):
    check_sphere_layers(run(defects.crack(split, 1, gap)))


def test_duplicated_patch(split):
    check_sphere_layers(run(defects.duplicate(split, 2)))


def test_flipped_patch(split):
    check_sphere_layers(run(defects.flip(split, 5)))


def test_far_from_origin(split):
    check_sphere_layers(run(defects.moved(split, (1e5, 1e5, 0))), 1e5, 1e5)


def test_overlapping_bodies_give_the_union_outline():
    a = sphere(R)
    b = Model([s.transformed(translate=(12.0, 0, 0)) for s in sphere(R).surfaces], source="b")
    res = run(defects.union(a, b))
    for layer in res.layers:
        r = np.sqrt(max(R**2 - (layer.z - R) ** 2, 0))
        union = shapely.Point(0, 0).buffer(r, 256).union(shapely.Point(12, 0).buffer(r, 256))
        rings = list(getattr(union, "geoms", [union]))
        assert len(layer.contours) == len(rings), layer.index  # no inner walls
        exact = np.vstack([np.asarray(shapely.segmentize(g.exterior, 0.002).coords) for g in rings])
        assert both_ways(layer.contours, exact) < EPS, layer.index


def test_fin_inside_is_ignored(split):
    res = run(defects.fin(split, inside=True))
    check_sphere_layers(res)
    assert sum(layer.dropped for layer in res.layers) > 0  # and it says so


def test_fin_outside_is_cut_off_and_said(split):
    """A dangling sheet outside the solid is traced out and back as a zero-width spike: the
    spike is cut, the layer is the sphere's circle both ways within eps, and the layer says so."""
    res = run(defects.fin(split, inside=False, length=3.0))
    for layer in res.layers:
        (c,) = layer.contours
        assert c.closed
        r = np.sqrt(R**2 - (layer.z - R) ** 2)
        assert both_ways(layer.contours, circle(0, 0, r)) < EPS, layer.index
    # the fin spans the middle quarter of the height: those layers report a spike cut off
    crossed = [layer for layer in res.layers if abs(layer.z - R) < 0.2 * R]
    assert crossed and all(layer.spikes == 1 for layer in crossed)
    for layer in crossed:  # where: the fin's outer edge, x = R + 3 on y = 0, reaching out from the circle
        ((x, y, length, width),) = layer.spike_sites
        r = np.sqrt(R**2 - (layer.z - R) ** 2)
        assert abs(x - (R + 3.0)) < 2 * EPS and abs(y) < 2 * EPS, (layer.index, layer.spike_sites)
        assert abs(length - (R + 3.0 - r)) < 2 * EPS and width < EPS, (layer.index, layer.spike_sites)
    assert all(layer.spikes == 0 for layer in res.layers if abs(layer.z - R) > 0.3 * R)


def test_touching_bodies_are_not_cut_as_spikes():
    """Two spheres that touch at one point: the chain passes the pinch twice, with a body on
    each side; nothing may be cut (the fold encloses a whole circle)."""
    a = sphere(R)
    b = Model([s.transformed(translate=(2 * R, 0, 0)) for s in sphere(R).surfaces], source="b")
    res = run(defects.union(a, b))
    assert sum(layer.spikes for layer in res.layers) == 0
    mid = min(res.layers, key=lambda layer: abs(layer.z - R))
    area = sum(abs(shapely.Polygon(c.sample(spacing=0.01)).area) for c in mid.contours)
    assert area == pytest.approx(2 * np.pi * (R**2 - (mid.z - R) ** 2), rel=0.01)


def test_missing_patch_is_reported_and_can_be_closed(split):
    holed = defects.remove(split, 1)  # a quarter of the lower half: a hole far larger than eps
    res = run(holed)
    opened = [layer for layer in res.layers if layer.gaps]
    assert opened, "the hole must show as open contours"
    for layer in opened:
        (c,) = layer.contours
        assert not c.closed
        (x, y, width) = layer.gaps[0]
        r = np.sqrt(R**2 - (layer.z - R) ** 2)
        assert width == pytest.approx(np.sqrt(2) * r, abs=3 * EPS)  # a quarter circle's chord
    closed = run_closed(holed, 100.0)
    assert all(c.closed for layer in closed.layers for c in layer.contours)
    assert sum(layer.closed_gaps for layer in closed.layers) == len(opened)


def run_closed(model, width):
    return slice_model(model, layer_height=LH, epsilon=EPS, jobs=2, close_gaps=width)


def test_cracked_teapot_gives_the_clean_layers():
    """A body patch of the teapot moved along the body by 0.9 eps: a crack at one side.

    The layers are the clean teapot's layers within eps, both ways (the clean layers are
    themselves checked against OpenCascade in the accuracy table; the sphere defects above
    are checked against the exact answer directly).
    """
    from pointslice import api
    from pointslice.evaluation.planes import slice_planes
    from pointslice.model import teapot
    from pointslice.params import SliceParams

    clean = teapot()
    cracked = defects.crack(clean, 4, 0.9 * EPS)  # patch 4: a body patch, a surface of revolution
    params = SliceParams(layer_height=2.0, epsilon=EPS, jobs=2)
    # every plane the moved patch reaches within eps (its control net bounds it; the other
    # patches are the clean ones, untouched, so the planes it misses are the clean planes)
    placed, _, _, _, z, _ = api.prepare(cracked, params)
    zs = placed.surfaces[4].control[..., 2]
    picks = np.flatnonzero((z >= zs.min() - EPS) & (z <= zs.max() + EPS))
    assert 3 <= len(picks) < len(z)
    res = slice_planes(cracked, params, indices=picks)
    ref = slice_planes(clean, params, indices=picks)
    assert [a.index for a in res.layers] == list(picks)
    assert [round(a.z, 9) for a in res.layers] == [round(b.z, 9) for b in ref.layers]
    for layer, clean_layer in zip(res.layers, ref.layers):
        assert len(layer.contours) == len(clean_layer.contours), layer.index
        exact = np.vstack([c.sample(spacing=0.001) for c in clean_layer.contours])
        assert both_ways(layer.contours, exact) < EPS, layer.index
