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
    sx, sy, ok, flat, _ = _crossing(moments(p))
    vals, vecs = np.linalg.eigh(np.cov(p.T, bias=True))
    normal = vecs[:, 0]
    d = normal @ p.mean(axis=0)
    ref = normal[:2] * d / (normal[:2] @ normal[:2])
    assert ok == (np.linalg.norm(ref) <= MAX_SHIFT)
    assert flat < 1e-5
    assert np.allclose([sx, sy], ref, atol=1e-6)
    assert np.isclose(flat, vals[0] / vals[1], atol=1e-9)
