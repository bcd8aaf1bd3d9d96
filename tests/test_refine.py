"""Sub-cell refinement pieces against independent references."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pointslice.slicing.refine import MAX_SHIFT, _crossing


def moments(p):
    x, y, z = p.T
    return np.array([len(p), x.sum(), y.sum(), z.sum(), (x * x).sum(), (x * y).sum(), (x * z).sum(),
                     (y * y).sum(), (y * z).sum(), (z * z).sum()])


@settings(max_examples=100, deadline=None)
@given(st.floats(0, 2 * np.pi), st.floats(0.1, 1.5), st.floats(-0.4, 0.4), st.integers(0, 2**32 - 1))
def test_plane_trace_matches_lapack(azimuth, tilt, offset, seed):
    # points on a plane through (offset along its normal's xy direction) plus noise: the shift to
    # the trace from the closed-form eigenvector equals the one from numpy's eigh of the covariance
    rng = np.random.default_rng(seed)
    n = np.array([np.cos(azimuth) * np.sin(tilt), np.sin(azimuth) * np.sin(tilt), np.cos(tilt)])
    u = np.cross(n, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    st_ = rng.uniform(-1.5, 1.5, size=(60, 2))
    p = offset * n + st_[:, :1] * u + st_[:, 1:] * v + rng.normal(scale=1e-4, size=(60, 3))
    sx, sy, ok, flat = _crossing(moments(p))[:4]
    vals, vecs = np.linalg.eigh(np.cov(p.T, bias=True))
    normal = vecs[:, 0]
    d = normal @ p.mean(axis=0)
    ref = normal[:2] * d / (normal[:2] @ normal[:2])
    assert ok == (np.linalg.norm(ref) <= MAX_SHIFT)
    assert flat < 1e-5
    assert np.allclose([sx, sy], ref, atol=1e-6)
    assert np.isclose(flat, vals[0] / vals[1], atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 0.03), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(0.02, 0.2),
       st.floats(-0.1, 0.1), st.floats(0.02, 0.2), st.integers(0, 2**32 - 1))
def test_height_crossing_finds_the_zero_set(c0, cx, cy, cxx, cxy, cyy, seed):
    # a surface nearly parallel to the plane (a dome's cap): its height over the 3 x 3 box is a
    # quadratic, and the crossing found lies on the quadratic's zero set, in the centre cell
    from pointslice.slicing.refine import MIN_GRADIENT, height_crossing

    rng = np.random.default_rng(seed)
    xy = rng.uniform(-1.5, 1.5, size=(80, 2))
    x, y = xy.T

    def h(x, y):
        return c0 + cx * x + cy * y - cxx * x * x + cxy * x * y - cyy * y * y

    p = height_crossing(xy, h(x, y))
    if p is None:
        # no crossing found: then the cap misses the centre cell, or only touches it where it is
        # flat (no point of the cell's zero set where the surface clearly tilts). Known limit:
        # Newton starts at the cell centre, so a cap whose apex is there (no slope to follow)
        # is refused even when its zero set crosses the cell; that case is left out here.
        if np.hypot(cx, cy) < 2 * MIN_GRADIENT:
            return
        g = np.linspace(-0.5, 0.5, 101)
        gx, gy = np.meshgrid(g, g)
        grad = np.hypot(cx - 2 * cxx * gx + cxy * gy, cy + cxy * gx - 2 * cyy * gy)
        # (Newton follows the slope from the centre: a crossing elsewhere in the cell, off that
        # path, may go unfound; one within 0.15 cells of the centre may not)
        clear = (np.abs(h(gx, gy)) < 0.002) & (grad > 0.02) & (np.hypot(gx, gy) < 0.15)
        assert not clear.any(), (gx[clear][:3], gy[clear][:3])
        return
    assert np.abs(p).max() <= 0.6
    assert abs(h(*p)) < 1e-6


def test_height_crossing_refuses_a_crease():
    from pointslice.slicing.refine import height_crossing

    rng = np.random.default_rng(0)
    xy = rng.uniform(-1.5, 1.5, size=(80, 2))
    # two walls meeting along x = 0 (a ridge): z is not one smooth function of x, y
    assert height_crossing(xy, 0.2 - 0.8 * np.abs(xy[:, 0])) is None


def test_height_crossings_batch_matches_each_box():
    # several boxes solved together: each tilted cylinder z = s (x - x0) + q y^2 crosses the
    # plane along x = x0, one Newton step from the centre; too few points, or a crease, none;
    # points along one line (ill-conditioned normal equations) as height_crossing finds alone
    from pointslice.slicing.refine import height_crossing, height_crossings

    rng = np.random.default_rng(3)
    boxes, expected = [], []
    for x0 in (0.2, -0.3, 0.55):
        xy = rng.uniform(-1.5, 1.5, size=(70, 2))
        boxes.append((xy, 0.05 * (xy[:, 0] - x0) + 0.1 * xy[:, 1] ** 2))
        expected.append((x0, 0.0))
    xy = rng.uniform(-1.5, 1.5, size=(8, 2))
    boxes.append((xy, 0.05 * (xy[:, 0] - 0.1)))
    expected.append(None)
    xy = rng.uniform(-1.5, 1.5, size=(80, 2))
    boxes.append((xy, 0.2 - 0.8 * np.abs(xy[:, 0])))
    expected.append(None)
    t = rng.uniform(-1.5, 1.5, 40)
    boxes.append((np.c_[t, 0.5 * t], 0.05 * (t - 0.1)))
    expected.append("alone")
    start = np.concatenate([[0], np.cumsum([len(b[1]) for b in boxes])])
    shift, found = height_crossings(np.concatenate([b[0] for b in boxes]), np.concatenate([b[1] for b in boxes]), start)
    for (xy, h), want, s, f in zip(boxes, expected, shift, found):
        if want is None:
            assert not f
        elif want == "alone":
            alone = height_crossing(xy, h)
            assert f == (alone is not None) and (alone is None or np.allclose(s, alone, atol=1e-9))
        else:
            assert f and np.allclose(s, want, atol=1e-9)


def _ridge(top, radius, crest, wing, length):
    """An open box whose roof is a ridge along x: a flat crest face at height ``top`` for
    |y| <= ``crest``, falling off either side as z = top - (|y| - crest)^2 / (2 radius) (a face
    of its own each side, meeting the crest tangentially) out to |y| = ``crest + wing``; end
    walls at x = 0 and x = ``length`` under it, side walls at the roof's eaves, from z = 0.
    Every face is a Bezier patch that holds its piece exactly (the roof is quadratic in y)."""
    from pointslice import Model
    from pointslice.model import Surface

    def height(y):
        return top - np.maximum(np.abs(y) - crest, 0.0) ** 2 / (2 * radius)

    def roof_row(y0, y1, x):
        # a quadratic Bezier in y whose z is the roof's: the middle control point from the
        # value at the middle (z(1/2) = (z0 + 2 z1 + z2) / 4)
        ym = 0.5 * (y0 + y1)
        z0, z2, zm = height(y0), height(y1), height(ym)
        return np.array([[x, y0, z0], [x, ym, 2 * zm - 0.5 * (z0 + z2)], [x, y1, z2]])

    half = crest + wing
    spans = [(-half, -crest), (-crest, crest), (crest, half)]
    faces = []
    for y0, y1 in spans:
        faces.append(Surface.bezier(np.array([roof_row(y0, y1, 0.0), roof_row(y0, y1, length)]), name="roof"))
        for x in (0.0, length):
            top_row = roof_row(y0, y1, x)
            bottom = top_row.copy()
            bottom[:, 2] = 0.0
            faces.append(Surface.bezier(np.array([bottom, top_row]), name="end wall"))
    eave = height(half)
    for y in (-half, half):
        faces.append(Surface.bezier(np.array([[[0.0, y, 0.0], [0.0, y, eave]], [[length, y, 0.0], [length, y, eave]]]),
                                    name="side wall"))
    return Model(faces, source="ridge")


@pytest.mark.parametrize("degrees, cells", [(2.0, 1.2), (3.0, 2.0)])
def test_face_degrees_off_the_plane_beside_a_flat_one_is_placed_on_its_section(degrees, cells):
    # bearing.iges x1000 z 31.35: a face 1 to 2 degrees off the plane rises to a flat face lying
    # a micrometre above it. The plane fitted to the 3 x 3 box (the flat face's points in it,
    # and the face's own bend across the trace) is a thousandth of a cell off in height, which
    # the slope turns into a third of a cell in the plane (old code 0.38 eps there, and a false
    # step squared off beside it 0.77 eps inside). Here the plane z 0.55 cuts the ridge where its
    # fall-off faces are ``degrees`` off it, ``cells`` beside the flat crest: the section is the
    # rectangle |y| <= crest + y1, known exactly. Old code: 0.41 and 0.097 eps off along the
    # long sides (its plane fit; under 1.15 degrees the height field placed them already)
    import shapely

    from pointslice.evaluation.planes import slice_planes
    from pointslice.params import SliceParams

    eps, z0, crest = 0.05, 0.55, 0.2
    y1 = cells * eps  # the crossing's distance from the crest's edge
    radius = y1 / np.tan(np.radians(degrees))
    model = _ridge(z0 + y1**2 / (2 * radius), radius, crest, 0.3, 2.0)
    res = slice_planes(model, SliceParams(0.1, eps, jobs=1), heights=[z0])
    (layer,) = res.layers
    assert abs(layer.z - z0) < 1e-9
    (contour,) = layer.contours
    assert contour.closed
    w = crest + y1
    exact = shapely.affinity.translate(shapely.box(0.0, -w, 2.0, w).exterior, *res.model.translate[:2])
    curve = shapely.LineString(contour.sample(spacing=eps / 10))
    # along the long sides, away from the corners, where the end walls meet the roof (those
    # corners are off by up to 0.3 eps, before and after: not this test's business)
    sides = shapely.affinity.translate(shapely.box(0.2, -1.0, 1.8, 1.0), *res.model.translate[:2])
    off = shapely.hausdorff_distance(curve.intersection(sides), exact.intersection(sides), densify=0.01)
    assert off <= eps / 20
    assert shapely.hausdorff_distance(curve, exact, densify=0.01) <= eps
