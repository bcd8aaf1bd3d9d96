"""The density guarantee: every surface point lies within delta of a sample."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree

from pointslice.model import Model, Surface, sphere, teapot
from pointslice.sampling import plan_sampling, sample


def random_surface(seed, rational, collapsed):
    rng = np.random.default_rng(seed)
    p, q = rng.integers(1, 4, size=2)
    nu, nv = p + 1 + rng.integers(0, 4), q + 1 + rng.integers(0, 4)
    ku = np.r_[np.zeros(p + 1), np.sort(rng.random(nu - p - 1)), np.ones(p + 1)]
    kv = np.r_[np.zeros(q + 1), np.sort(rng.random(nv - q - 1)), np.ones(q + 1)]
    gu, gv = np.meshgrid(np.linspace(0, 10, nu), np.linspace(0, 10, nv), indexing="ij")
    ctrl = np.stack([gu, gv, np.zeros_like(gu)], -1) + rng.normal(0, 3, (nu, nv, 3))
    if collapsed:
        ctrl[0] = ctrl[0].mean(axis=0)  # a whole edge collapsed into one point
    w = rng.uniform(0.3, 3.0, (nu, nv)) if rational else None
    return Surface((p, q), ku, kv, ctrl, w)


def max_gap(model, spacing, n=40000, seed=0):
    plan = plan_sampling(model, spacing)
    pts = sample(model, plan)
    tree = cKDTree(pts)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for s in model.surfaces:
        (u0, u1), (v0, v1) = s.domain
        q = s.evaluate(rng.uniform(u0, u1, n), rng.uniform(v0, v1, n))
        worst = max(worst, tree.query(q)[0].max())
    return worst, len(pts)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.booleans(), st.booleans())
def test_guarantee_on_random_surfaces(seed, rational, collapsed):
    surf = random_surface(seed, rational, collapsed)
    delta = 0.2
    worst, _ = max_gap(Model([surf], source="random"), delta, n=5000, seed=seed)
    assert worst < delta


@pytest.mark.parametrize("delta", [0.05, 0.1])
def test_guarantee_on_sphere(delta):
    worst, n = max_gap(sphere(10), delta)
    assert worst < delta
    # not wildly oversampled: the area over delta^2 is a lower bound of what a grid needs
    assert n < 4 * (4 * np.pi * 10**2) / delta**2


def test_guarantee_on_teapot_collapsed_patches():
    worst, _ = max_gap(teapot(), 0.3, n=3000)
    assert worst < 0.3


def test_z_window_keeps_only_its_points():
    m = sphere(5)
    plan = plan_sampling(m, 0.1)
    pts = sample(m, plan, 1.0, 1.5)
    assert len(pts) and pts[:, 2].min() >= 1.0 and pts[:, 2].max() <= 1.5
    assert np.all(np.diff(pts[:, 2]) >= 0)
    everything = sample(m, plan)
    inside = everything[(everything[:, 2] >= 1.0) & (everything[:, 2] <= 1.5)]
    assert len(inside) == len(pts)


def test_estimate_before_sampling():
    m = sphere(10)
    est = plan_sampling(m, 0.1, estimate_only=True)
    plan = plan_sampling(m, 0.1)
    # the estimate uses looser bounds: never below the real count
    assert est.n_points >= plan.n_points


def test_guarantee_on_triangles_including_slivers():
    from pointslice.sampling.density import TriangleSet

    rng = np.random.default_rng(5)
    tri = rng.uniform(0, 10, (40, 3, 3))
    tri[:5, 2] = tri[:5, 0] + 1e-3 * (tri[:5, 1] - tri[:5, 0])  # slivers: apex nearly on an edge
    delta = 0.2
    ts = TriangleSet.plan(tri, delta)
    pts = ts.sample(np.arange(len(ts.origin)))
    # cheap on slivers: about area / delta^2 plus the edges, not longest edge^2
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
    perimeter = np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2).sum()
    assert len(pts) < 2 * area / delta**2 + 4 * perimeter / delta + 10 * len(tri)
    tree = cKDTree(pts)
    w = rng.dirichlet([1, 1, 1], size=(len(tri), 2000))
    q = np.einsum("tkw,twc->tkc", w, tri).reshape(-1, 3)
    assert tree.query(q)[0].max() < delta


def test_plan_past_the_net_budget_keeps_no_nets_and_samples_the_same(monkeypatch):
    """A model whose Bezier nets pass ``NET_BUDGET`` is planned without them (peak memory must
    not grow with the area) and each chunk re-makes the nets it samples: the same points,
    the teapot's collapsed patches included."""
    from pointslice.sampling import density

    m = teapot()
    kept = plan_sampling(m, 0.3)
    monkeypatch.setattr(density, "NET_BUDGET", 0)
    bare = plan_sampling(m, 0.3)
    assert all(ps.control is not None for ps in kept.patches)
    assert all(ps.control is None for ps in bare.patches)
    for zlo, zhi in [(-np.inf, np.inf), (10.0, 10.7), (30.0, 45.0)]:
        np.testing.assert_array_equal(sample(m, kept, zlo, zhi), sample(m, bare, zlo, zhi))
