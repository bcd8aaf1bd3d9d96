"""Sub-cell refinement pieces against independent references."""

import numpy as np

from pointslice.slicing.refine import smallest_eigen


def test_closed_form_eigen_matches_lapack():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(5000, 3, 3))
    cov = a @ a.transpose(0, 2, 1)
    cov[:5] = np.diag([1.0, 1.0, 1e-9])  # nearly flat point sets, as on a plane
    cov[5:10] = np.diag([2.0, 2.0, 2.0])  # isotropic: any unit vector will do
    vals, vec = smallest_eigen(cov)
    ref_vals, ref_vecs = np.linalg.eigh(cov)
    assert np.allclose(vals, ref_vals, atol=1e-9)
    assert np.allclose(np.linalg.norm(vec, axis=1), 1)
    dots = np.abs(np.einsum("ij,ij->i", vec[10:], ref_vecs[10:, :, 0]))
    assert np.allclose(dots, 1, atol=1e-6)
