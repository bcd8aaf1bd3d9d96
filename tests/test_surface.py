"""Surface evaluation against analytic shapes and finite differences; knot insertion."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pointslice.model import Surface, cylinder, sphere, torus
from pointslice.sampling import bernstein, bezier_control


def test_sphere_points_on_sphere():
    s = sphere(20).surfaces[0]
    rng = np.random.default_rng(0)
    p = s.evaluate(rng.random(5000), rng.random(5000))
    assert np.abs(np.linalg.norm(p, axis=1) - 20).max() < 1e-12


def test_torus_points_on_torus():
    s = torus(30, 10).surfaces[0]
    rng = np.random.default_rng(1)
    p = s.evaluate(rng.random(5000), rng.random(5000))
    r = np.hypot(p[:, 0], p[:, 1])
    assert np.abs(np.hypot(r - 30, p[:, 2]) - 10).max() < 1e-12


def test_cylinder_is_closed_solid_parts():
    m = cylinder(10, 20)
    side = m.surfaces[0].evaluate_grid(np.linspace(0, 1, 9), np.linspace(0, 1, 5))
    assert np.allclose(np.hypot(side[..., 0], side[..., 1]), 10)
    box = m.bbox()
    assert np.allclose(box, [[-10, -10, 0], [10, 10, 20]])


def test_grid_matches_scattered():
    s = torus().surfaces[0]
    u = np.linspace(0, 1, 13)
    v = np.linspace(0, 1, 7)
    g = s.evaluate_grid(u, v)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    assert np.allclose(g.reshape(-1, 3), s.evaluate(uu.ravel(), vv.ravel()), atol=1e-12)


def test_derivatives_match_finite_differences():
    s = sphere(20).surfaces[0]
    rng = np.random.default_rng(2)
    u = rng.uniform(0.05, 0.95, 300)
    v = rng.uniform(0.05, 0.95, 300)
    _, su, sv = s.derivatives(u, v)
    h = 1e-6
    fu = (s.evaluate(u + h, v) - s.evaluate(u - h, v)) / (2 * h)
    fv = (s.evaluate(u, v + h) - s.evaluate(u, v - h)) / (2 * h)
    assert np.allclose(su, fu, atol=1e-5 * 20)
    assert np.allclose(sv, fv, atol=1e-5 * 20)


@settings(max_examples=25, deadline=None)
@given(p=st.integers(1, 5), q=st.integers(1, 5), seed=st.integers(0, 2**16))
def test_derivatives_match_scipy_design_matrix(p, q, seed):
    # the compiled basis derivatives against scipy's BSpline.design_matrix of the hodograph
    # (the sparse path), on random rational surfaces with a double knot, at the ends and knots
    rng = np.random.default_rng(seed)
    nu, nv = p + 4, q + 5
    ku = np.r_[np.zeros(p + 1), np.sort(rng.random(nu - p - 1)), np.ones(p + 1)]
    kv = np.r_[np.zeros(q + 1), np.sort(rng.random(nv - q - 1)), np.ones(q + 1)]
    kv[q + 2] = kv[q + 1]
    s = Surface((p, q), ku, kv, rng.random((nu, nv, 3)) * 10, 0.5 + rng.random((nu, nv)))
    u = np.r_[rng.random(50), 0.0, 1.0, ku[p + 1 : -p - 1]]
    v = np.r_[rng.random(50), 1.0, 0.0, kv[q + 1 : q + 1 + len(ku) - 2 * p - 2]]
    n = min(len(u), len(v))
    u, v = u[:n], v[:n]
    pt, su, sv = s.derivatives(u, v)
    h = s.evaluate_homogeneous(u, v)
    hu = s.evaluate_homogeneous(u, v, du=1)
    hv = s.evaluate_homogeneous(u, v, dv=1)
    ref = h[:, :3] / h[:, 3:]
    scale = np.abs(np.r_[su, sv]).max()
    assert np.abs(pt - ref).max() < 1e-12
    assert np.abs(su - (hu[:, :3] - hu[:, 3:] * ref) / h[:, 3:]).max() < 1e-12 * scale
    assert np.abs(sv - (hv[:, :3] - hv[:, 3:] * ref) / h[:, 3:]).max() < 1e-12 * scale


def test_bezier_extraction_reproduces_span():
    s = torus().surfaces[0]
    rect = np.array([[0.25, 0.5, 0.5, 0.75], [0.3, 0.4, 0.1, 0.2]])
    ctrl = bezier_control(s, rect)
    t = np.linspace(0, 1, 11)
    for r, c in zip(rect, ctrl):
        h = np.einsum("ai,ijc,bj->abc", bernstein(t, 2), c, bernstein(t, 2))
        pts = h[..., :3] / h[..., 3:]
        u = r[0] + t * (r[1] - r[0])
        v = r[2] + t * (r[3] - r[2])
        assert np.allclose(pts, s.evaluate_grid(u, v), atol=1e-10)


def insert_knot(surf: Surface, x):
    """Boehm's knot insertion in u (independent of the evaluation code under test)."""
    p = surf.degree[0]
    t = surf.knots_u
    pw = surf.homogeneous
    k = np.searchsorted(t, x, side="right") - 1
    new = np.empty((pw.shape[0] + 1,) + pw.shape[1:])
    for i in range(pw.shape[0] + 1):
        if i <= k - p:
            new[i] = pw[i]
        elif i > k:
            new[i] = pw[i - 1]
        else:
            a = (x - t[i]) / (t[i + p] - t[i])
            new[i] = a * pw[i] + (1 - a) * pw[i - 1]
    knots = np.insert(t, k + 1, x)
    w = new[..., 3]
    return Surface(surf.degree, knots, surf.knots_v, new[..., :3] / w[..., None], w)


@settings(max_examples=25, deadline=None)
@given(st.floats(0.01, 0.99))
def test_knot_insertion_changes_nothing(x):
    s = sphere(20).surfaces[0]
    s2 = insert_knot(s, x)
    rng = np.random.default_rng(3)
    u, v = rng.random(200), rng.random(200)
    assert np.allclose(s.evaluate(u, v), s2.evaluate(u, v), atol=1e-10)


def test_projection_onto_sphere_is_radial():
    from pointslice.model.surface import project_points

    s = sphere(20).surfaces[0]
    rng = np.random.default_rng(4)
    d = rng.normal(size=(500, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    pts = d * rng.uniform(15, 25, (500, 1))
    u, v, dist = project_points(s, pts)
    assert np.allclose(dist, np.abs(np.linalg.norm(pts, axis=1) - 20), atol=1e-6)
    foot = s.evaluate(u, v)
    assert np.allclose(foot, d * 20, atol=1e-5)


def test_basis_rows_d1_values_are_basis_rows(seed=5):
    # both share one Cox-de Boor triangle: the values must agree to the bit, degree 0 included
    from pointslice.basis import basis_rows, basis_rows_d1

    rng = np.random.default_rng(seed)
    for k in range(6):
        t = np.r_[np.zeros(k + 1), np.sort(rng.random(6)), np.ones(k + 1)]
        u = np.r_[rng.random(500), 0.0, 1.0, t[k + 1 : -k - 1]]
        vals, first = basis_rows(u, t, k)
        vals1, ders, first1 = basis_rows_d1(u, t, k)
        assert np.array_equal(vals, vals1) and np.array_equal(first, first1)
        assert np.allclose(vals.sum(axis=1), 1.0) and np.allclose(ders.sum(axis=1), 0.0, atol=1e-9)
