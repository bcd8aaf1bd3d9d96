"""Sub-cell refinement pieces against independent references."""

import numpy as np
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
