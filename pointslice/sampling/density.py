"""Point clouds with a guaranteed density (the paper's Section 3).

Every knot span of a surface is a rational Bezier patch. We split it into sub-patches, get
each sub-patch's Bezier control points exactly (interpolating the homogeneous surface at
(p+1) x (q+1) nodes: it is a polynomial of that degree there), and bound its partial
derivatives from the control net. For a rational patch S = A / w in local parameters
(s, t) in [0, 1]^2 (Floater-style, derived from the quotient rule):

    S_s = (p / w) sum_ij B_i^{p-1}(s) B_j^q(t) [w_{i+1,j} (P_{i+1,j} - P_ij)
                                              + (w_{i+1,j} - w_ij) (P_ij - S)]
    |S_s| <= p / w_min * (w_max * max |P_{i+1,j} - P_ij| + max |w_{i+1,j} - w_ij| * D)

with D the diagonal of the control net's bounding box (S lies in the hull). A grid with
steps h_s <= delta / M_s and h_t <= delta / M_t puts every surface point within
M_s h_s / 2 + M_t h_t / 2 <= delta of a node (walk along s, then along t). Sub-division makes
the bound tight (weights even out, the net converges to the surface), so the cloud is not
much denser than it must be; collapsed edges only make M small, never infinite.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from math import comb

import numpy as np
import shapely
from numba import njit

from ..basis import basis_rows
from ..model import Model, Surface
from ..model.trims import trim_region

#: Target count of grid nodes along each direction of a sub-patch.
NODES_PER_SUBPATCH = 32
MAX_SPLIT = 512
PRESPLIT = 4
BEZIER_BLOCK = 4096  # rectangles per evaluation block
#: The plan keeps its sub-patches' Bezier nets while they take at most this many bytes in all;
#: past it (a large model: an 80 mm sphere's 220k nets are 61 MiB, which made peak memory grow
#: with the surface area) each chunk makes the nets it samples again. Below it they are kept,
#: since re-making many small groups' nets per chunk costs more than they weigh (the teapot's
#: 20 MiB would cost about 1 s a run).
NET_BUDGET = 32 * 2**20


class TrimState(IntEnum):
    """Where a sub-patch rectangle lies against its surface's trim loops (an ``int8`` per rect)."""

    OUTSIDE = 0  #: wholly outside the trimmed region: never sampled
    INSIDE = 1  #: wholly inside: every grid node is kept
    CROSSED = 2  #: a trim loop crosses it: its nodes are tested against the region


def bernstein(s, degree):
    """(len(s), degree + 1) float64: Bernstein polynomials of ``degree`` at ``s``."""
    s = np.asarray(s, dtype=np.float64)[:, None]
    i = np.arange(degree + 1)[None, :]
    c = np.array([comb(degree, k) for k in range(degree + 1)], dtype=np.float64)
    return c * s**i * (1 - s) ** (degree - i)


def bezier_control(surface: Surface, rects):
    """Exact homogeneous Bezier control nets of a surface over parameter rectangles.

    Parameters
    ----------
    surface : Surface
    rects : (r, 4) float64
        (u0, u1, v0, v1), each inside one knot span.

    Returns
    -------
    (r, p + 1, q + 1, 4) float64
    """
    p, q = surface.degree
    rects = np.asarray(rects, dtype=np.float64)
    if len(rects) > BEZIER_BLOCK:
        # keeps the (r, p+1, q+1, 4) intermediates to one block
        return np.concatenate([bezier_control(surface, rects[i:i + BEZIER_BLOCK])
                               for i in range(0, len(rects), BEZIER_BLOCK)])
    su = np.linspace(0, 1, p + 1)
    sv = np.linspace(0, 1, q + 1)
    r = len(rects)
    u = rects[:, 0:1] + su[None, :] * (rects[:, 1:2] - rects[:, 0:1])  # (r, p+1)
    v = rects[:, 2:3] + sv[None, :] * (rects[:, 3:4] - rects[:, 2:3])  # (r, q+1)
    # each rectangle lies in one knot span: evaluate that span's polynomial piece at its
    # nodes (its right end included), times the span's (p+1) x (q+1) block of the net
    ku, kv = surface.knots_u, surface.knots_v
    iu = np.clip(np.searchsorted(ku, 0.5 * (rects[:, 0] + rects[:, 1]), side="right") - 1, p, len(ku) - p - 2)
    iv = np.clip(np.searchsorted(kv, 0.5 * (rects[:, 2] + rects[:, 3]), side="right") - 1, q, len(kv) - q - 2)
    nu = basis_rows(u.ravel(), ku, p, np.repeat(iu, p + 1))[0].reshape(r, p + 1, p + 1)
    nv = basis_rows(v.ravel(), kv, q, np.repeat(iv, q + 1))[0].reshape(r, q + 1, q + 1)
    # to Bezier control points: the inverse Bernstein matrices on the node side
    mu = np.linalg.inv(bernstein(su, p)) @ nu  # (r, p+1, p+1)
    mv = np.linalg.inv(bernstein(sv, q)) @ nv
    pw = surface.homogeneous
    block = pw[(iu[:, None] - p + np.arange(p + 1))[:, :, None], (iv[:, None] - q + np.arange(q + 1))[:, None, :]]
    h = np.matmul(mu, block.reshape(r, p + 1, -1)).reshape(r, p + 1, q + 1, 4)
    return np.matmul(mv[:, None], h).reshape(r, p + 1, q + 1, 4)


BOUND_BLOCK = 4096


def derivative_bounds(control):
    """Upper bounds of |S_s| and |S_t| over each Bezier patch in local parameters.

    Parameters
    ----------
    control : (r, p + 1, q + 1, 4) float64
        Homogeneous Bezier control nets.

    Returns
    -------
    ms, mt : (r,) float64
    """
    if len(control) > BOUND_BLOCK:
        # in blocks: the temporaries are several times the nets, and the nets grow with the
        # model's area (peak memory must not)
        parts = [derivative_bounds(control[i : i + BOUND_BLOCK]) for i in range(0, len(control), BOUND_BLOCK)]
        return np.concatenate([a for a, _ in parts]), np.concatenate([b for _, b in parts])
    p, q = control.shape[1] - 1, control.shape[2] - 1
    w = control[..., 3]
    pts = control[..., :3] / w[..., None]
    wmin, wmax = w.min(axis=(1, 2)), w.max(axis=(1, 2))
    diag = np.linalg.norm(pts.max(axis=(1, 2)) - pts.min(axis=(1, 2)), axis=-1)

    def bound(axis, deg):
        dp = np.linalg.norm(np.diff(pts, axis=axis), axis=-1).max(axis=(1, 2))
        dw = np.abs(np.diff(w, axis=axis)).max(axis=(1, 2))
        return deg / wmin * (wmax * dp + dw * diag)

    return bound(1, p), bound(2, q)


def net_bounds(surface: Surface, rects, keep=True):
    """The rectangles' Bezier nets (or None), :func:`derivative_bounds` and z ranges, made a
    block of ``BEZIER_BLOCK`` at a time so that nets not kept are never all held.

    Returns
    -------
    control : (r, p + 1, q + 1, 4) float64 or None
    ms, mt : (r,) float64
    zrange : (r, 2) float64
        The smallest and largest z of each net's points (bounds the patch: weights are positive).
    """
    nets, ms, mt, zr = [], [], [], []
    for i in range(0, max(len(rects), 1), BEZIER_BLOCK):
        ctrl = bezier_control(surface, rects[i : i + BEZIER_BLOCK])
        a, b = derivative_bounds(ctrl)
        z = ctrl[..., 2] / ctrl[..., 3]
        nets.append(ctrl if keep else None)
        ms.append(a)
        mt.append(b)
        zr.append(np.column_stack([z.min(axis=(1, 2)), z.max(axis=(1, 2))]))
    control = np.concatenate(nets) if keep else None
    return control, np.concatenate(ms), np.concatenate(mt), np.concatenate(zr)


def _nodes(bound, spacing):
    return np.maximum(2, np.ceil(bound / spacing * (1 + 1e-12)).astype(np.int64) + 1)


def _split(rects, nu, nv):
    """Split each rectangle into nu x nv equal ones."""
    out = []
    for (u0, u1, v0, v1), a, b in zip(rects, nu, nv):
        us = np.linspace(u0, u1, a + 1)
        vs = np.linspace(v0, v1, b + 1)
        uu, vv = np.meshgrid(np.arange(a), np.arange(b), indexing="ij")
        uu, vv = uu.ravel(), vv.ravel()
        out.append(np.column_stack([us[uu], us[uu + 1], vs[vv], vs[vv + 1]]))
    return np.concatenate(out) if out else np.empty((0, 4))


@dataclass(frozen=True, eq=False)
class PatchSet:
    """The sub-patches of one surface and their sampling grids.

    Attributes
    ----------
    surface : int
        Index into the model's surfaces.
    rects : (r, 4) float64
        Parameter rectangles (u0, u1, v0, v1).
    control : (r, p + 1, q + 1, 4) float64 or None
        Homogeneous Bezier control nets; None where the plan did not keep them
        (``NET_BUDGET``): :meth:`nets` makes them again.
    nodes : (r, 2) int64
        Grid nodes in s and t.
    zrange : (r, 2) float64
        z extent of each control net (bounds the patch: weights are positive).
    edge_points : (e, 3) float64
        Samples along the trim loops of a trimmed surface, spaced at most delta / 2 apart, so
        that the density holds up to the trim: grid nodes just outside a loop are dropped.
    """

    surface: int
    rects: np.ndarray
    control: np.ndarray
    nodes: np.ndarray
    zrange: np.ndarray
    edge_points: np.ndarray = None
    trim_state: np.ndarray = None  # per rect, a TrimState (None: untrimmed)
    region: object = None  # prepared shapely polygon of the trims, for the crossed rects
    source: Surface = None  # the surface itself, for :meth:`nets` when ``control`` is None

    @property
    def counts(self):
        return self.nodes[:, 0] * self.nodes[:, 1]

    def nets(self, rs):
        """(len(rs), p + 1, q + 1, 4) float64: the Bezier nets of the sub-patches ``rs``, kept or
        made again (each net depends on its own rectangle only, so both are the same numbers)."""
        if self.control is not None:
            return self.control[rs]
        return bezier_control(self.source, self.rects[rs])


def trim_edge_points(surf: Surface, spacing):
    """(e, 3) float64 points along a surface's trim loops, at most ``spacing / 2`` apart."""
    out = []
    for loop in surf.trims:
        uv = np.vstack([loop, loop[:1]])
        p = surf.evaluate(uv[:, 0], uv[:, 1])
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        n = np.maximum(1, np.ceil(seg / (spacing / 2)).astype(np.int64))
        start = np.repeat(np.arange(len(seg)), n)
        frac = np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        t = (frac / np.repeat(n, n))[:, None]
        q = uv[start] * (1 - t) + uv[start + 1] * t
        out.append(surf.evaluate(q[:, 0], q[:, 1]))
    return np.concatenate(out) if out else np.empty((0, 3))


def _spread(edges, counts, zrange):
    """Counts spread evenly over the z intervals each item's z range reaches."""
    out = np.zeros(len(edges) - 1)
    if len(counts) == 0:
        return out
    lo = np.searchsorted(edges, zrange[:, 0], side="right") - 1
    hi = np.searchsorted(edges, zrange[:, 1], side="left")
    inside = (hi > 0) & (lo < len(out))
    lo = np.clip(lo, 0, len(out) - 1)
    hi = np.clip(np.maximum(hi, lo + 1), 1, len(out))
    share = np.where(inside, counts / np.maximum(hi - lo, 1), 0.0)
    delta = np.zeros(len(out) + 1)
    np.add.at(delta, lo, share)
    np.add.at(delta, hi, -share)
    return np.cumsum(delta)[:-1]


def _split_large(tri, spacing, max_nodes):
    """Split triangles 4-to-1 at their edge midpoints until each needs at most ``max_nodes``
    samples, so that a z window samples only the small pieces that reach it."""
    done = []
    while len(tri):
        e = np.linalg.norm(np.roll(tri, -1, axis=1) - tri, axis=2)
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        est = (e.max(axis=1) / spacing + 1) * (2 * area / np.maximum(e.max(axis=1), 1e-300) / spacing + 1)
        big = est > max_nodes
        done.append(tri[~big])
        t = tri[big]
        if not len(t):
            break
        m01, m12, m20 = (t[:, 0] + t[:, 1]) / 2, (t[:, 1] + t[:, 2]) / 2, (t[:, 2] + t[:, 0]) / 2
        tri = np.concatenate([
            np.stack([t[:, 0], m01, m20], 1), np.stack([m01, t[:, 1], m12], 1),
            np.stack([m20, m12, t[:, 2]], 1), np.stack([m01, m12, m20], 1),
        ])
    return np.concatenate(done) if done else np.zeros((0, 3, 3))


@dataclass(frozen=True, eq=False)
class TriangleSet:
    """A mesh's triangles, cut into right triangles, and the grid on each.

    Each triangle is split at the foot of its altitude onto the longest edge into two right
    triangles p0 + s e1 + t e2 (0 <= t <= s <= 1, e1 along the edge, e2 the altitude). A grid
    with steps delta along e1 and along e2 (t clipped to the hypotenuse) puts every point
    within delta / sqrt(2) of a node, and costs area / delta^2, not longest edge^2: slivers
    stay cheap.

    Attributes
    ----------
    origin, e1, e2 : (r, 3) float64
    nodes : (r, 2) int64
        Grid nodes along e1 and e2.
    zrange : (r, 2) float64
    """

    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    nodes: np.ndarray
    zrange: np.ndarray

    @classmethod
    def plan(cls, triangles, spacing, max_nodes=2048):
        t = _split_large(np.asarray(triangles, float), spacing, max_nodes)
        edge_len = np.linalg.norm(np.roll(t, -1, axis=1) - t, axis=2)  # edge i: vertex i -> i+1
        k = edge_len.argmax(axis=1)
        r = np.arange(len(t))
        a, b, c = t[r, k], t[r, (k + 1) % 3], t[r, (k + 2) % 3]
        ab = b - a
        foot = a + (np.einsum("ij,ij->i", c - a, ab) / np.einsum("ij,ij->i", ab, ab))[:, None] * ab
        origin = np.concatenate([a, b])
        e1 = np.concatenate([foot - a, foot - b])
        e2 = np.concatenate([c - foot, c - foot])
        nodes = np.column_stack([
            np.ceil(np.linalg.norm(e1, axis=1) / spacing).astype(np.int64) + 1,
            np.ceil(np.linalg.norm(e2, axis=1) / spacing).astype(np.int64) + 1,
        ])
        z = np.stack([origin[:, 2], origin[:, 2] + e1[:, 2], origin[:, 2] + e1[:, 2] + e2[:, 2]], axis=1)
        return cls(origin, e1, e2, nodes, np.column_stack([z.min(1), z.max(1)]))

    @property
    def counts(self):
        return self.nodes[:, 0] * self.nodes[:, 1]

    def sample(self, sel):
        """(k, 3) grid points of the right triangles ``sel``."""
        nodes = self.nodes[sel]
        counts = nodes[:, 0] * nodes[:, 1]
        owner = np.repeat(np.arange(len(sel)), counts)
        local = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        nt = nodes[owner, 1]
        i, j = local // nt, local % nt
        s_ = i / np.maximum(nodes[owner, 0] - 1, 1)
        t_ = np.minimum(j / np.maximum(nt - 1, 1), s_)
        g = sel[owner]
        return self.origin[g] + s_[:, None] * self.e1[g] + t_[:, None] * self.e2[g]


@dataclass(frozen=True, eq=False)
class SamplingPlan:
    """Where and how densely to sample a model, known before any point exists.

    Attributes
    ----------
    spacing : float
        delta: every surface point lies within this distance of a sample.
    patches : tuple of PatchSet
    triangles : TriangleSet or None
    cloud : (n, 3) float64 or None
        A point cloud as given, sorted by z.
    """

    spacing: float
    patches: tuple
    triangles: TriangleSet | None = None
    cloud: np.ndarray | None = None

    @property
    def n_points(self) -> int:
        """Grid nodes (before trimming) plus trim-edge samples, triangle lattices and cloud points."""
        n = sum(ps.counts.sum() + len(ps.edge_points) for ps in self.patches)
        if self.triangles is not None:
            n += self.triangles.counts.sum()
        if self.cloud is not None:
            n += len(self.cloud)
        return int(n)

    def points_in_z(self, edges):
        """Estimated points reaching each z interval (for chunking and memory checks).

        Parameters
        ----------
        edges : (k + 1,) float64
            Interval edges, increasing.

        Returns
        -------
        (k,) float64
        """
        edges = np.asarray(edges, float)
        out = np.zeros(len(edges) - 1)
        for ps in self.patches:
            out += _spread(edges, ps.counts, ps.zrange)
        if self.triangles is not None:
            out += _spread(edges, self.triangles.counts, self.triangles.zrange)
        if self.cloud is not None:
            z = self.cloud[:, 2]
            out += np.histogram(z, bins=edges)[0]
        return out


@dataclass(frozen=True, eq=False)
class SamplingEstimate:
    """Point counts per knot span, from bounds alone (nothing is sampled or subdivided).

    Attributes
    ----------
    counts : (s,) float64
    zrange : (s, 2) float64
    """

    counts: np.ndarray
    zrange: np.ndarray

    @property
    def n_points(self) -> float:
        return float(self.counts.sum())

    def points_in_z(self, edges):
        """Estimated points reaching each z interval (as :meth:`SamplingPlan.points_in_z`)."""
        return _spread(np.asarray(edges, float), self.counts, self.zrange)


def plan_sampling(model: Model, spacing: float, estimate_only=False):
    """Sub-patches and grid sizes that sample ``model`` with every point within ``spacing``.

    With ``estimate_only``, return a :class:`SamplingEstimate` (cheap: one bound per span),
    so that a model too large to sample can be refused before any memory is spent.
    """
    sets = []
    est_counts, est_z = [], []
    budget = NET_BUDGET
    for k, surf in enumerate(model.surfaces):
        su, sv = surf.spans()
        ii, jj = np.meshgrid(np.arange(len(su)), np.arange(len(sv)), indexing="ij")
        spans = np.column_stack([su[ii.ravel()], sv[jj.ravel()]])
        # A first bound on a fixed 4 x 4 split is far tighter than one on the whole span
        # (weights and the net even out), so the final split is not driven by a loose bound.
        pre = PRESPLIT
        ms, mt = derivative_bounds(bezier_control(surf, _split(spans, [pre] * len(spans), [pre] * len(spans))))
        ms = ms.reshape(len(spans), pre * pre).max(axis=1) * pre
        mt = mt.reshape(len(spans), pre * pre).max(axis=1) * pre
        if estimate_only:
            ctrl = bezier_control(surf, spans)
            zc = ctrl[..., 2] / ctrl[..., 3]
            est_counts.append(_nodes(ms, spacing).astype(float) * _nodes(mt, spacing))
            est_z.append(np.column_stack([zc.min(axis=(1, 2)), zc.max(axis=(1, 2))]))
            continue
        split_u = np.clip(np.ceil(_nodes(ms, spacing) / NODES_PER_SUBPATCH), 1, MAX_SPLIT)
        split_v = np.clip(np.ceil(_nodes(mt, spacing) / NODES_PER_SUBPATCH), 1, MAX_SPLIT)
        rects = _split(spans, split_u.astype(int), split_v.astype(int))
        size = len(rects) * (surf.degree[0] + 1) * (surf.degree[1] + 1) * 32
        keep = size <= budget
        budget -= size if keep else 0
        ctrl, ms, mt, zrange = net_bounds(surf, rects, keep)
        sets.append(
            PatchSet(
                surface=k,
                rects=rects,
                control=ctrl,
                nodes=np.column_stack([_nodes(ms, spacing), _nodes(mt, spacing)]),
                zrange=zrange,
                source=surf,
                edge_points=trim_edge_points(surf, spacing) if surf.trims else np.empty((0, 3)),
                **(_classify_rects(surf, rects) if surf.trims else {}),
            )
        )
    tri = TriangleSet.plan(model.triangles, spacing) if model.triangles is not None else None
    cloud = None
    if model.points is not None:
        cloud = model.points[np.argsort(model.points[:, 2], kind="stable")]
    if estimate_only:
        if tri is not None:
            est_counts.append(tri.counts.astype(float))
            est_z.append(tri.zrange)
        if cloud is not None:
            est_counts.append(np.ones(len(cloud)))
            est_z.append(np.column_stack([cloud[:, 2], cloud[:, 2]]))
        return SamplingEstimate(np.concatenate(est_counts), np.concatenate(est_z))
    return SamplingPlan(spacing=float(spacing), patches=tuple(sets), triangles=tri, cloud=cloud)


def bernstein_cached(cache, n, degree):
    """Bernstein basis (:func:`bernstein`) at ``n`` even steps over [0, 1], kept in ``cache``."""
    key = (degree, int(n))
    if key not in cache:
        cache[key] = bernstein(np.linspace(0, 1, n), degree)
    return cache[key]


def sample(model: Model, plan: SamplingPlan, zlo=-np.inf, zhi=np.inf, sort=True, clip=True, with_ids=False):
    """Sample the sub-patches that reach [zlo, zhi] and keep the points inside it.

    Parameters
    ----------
    model : Model
    plan : SamplingPlan
    zlo, zhi : float
    sort : bool
        Sort the points by z (otherwise they come patch by patch).
    clip : bool
        Keep only the points within [zlo, zhi]; False returns every point of the sub-patches
        that reach it, unsorted (for a caller that bins them itself).
    with_ids : bool
        Also return which surface each point lies on.

    Returns
    -------
    (n, 3) float64
        And, with ``with_ids``, (n,) int32: the surface's index in ``model.surfaces``, or
        ``len(model.surfaces)`` for mesh triangles and point clouds.
    """
    chunks = []
    owners = []  # (count, surface) per chunk
    cache = {}
    for ps in plan.patches:
        surf = model.surfaces[ps.surface]
        p, q = surf.degree
        reach = (ps.zrange[:, 1] >= zlo) & (ps.zrange[:, 0] <= zhi)
        if ps.trim_state is not None:
            reach &= ps.trim_state != TrimState.OUTSIDE
        sel = np.nonzero(reach)[0]
        if ps.edge_points is not None and len(ps.edge_points):
            ez = ps.edge_points[:, 2]
            chunks.append(ps.edge_points[(ez >= zlo) & (ez <= zhi)])
            owners.append((len(chunks[-1]), ps.surface))
        if not len(sel):
            continue
        # sub-patches with the same grid size are evaluated together: two batched matmuls,
        # (a, p+1) @ (p+1, (q+1) 4) and then (4, q+1) @ (q+1, b), per group
        nodes = ps.nodes[sel]
        sizes, group = np.unique(nodes, axis=0, return_inverse=True)
        for gi, (a, b) in enumerate(sizes):
            rs = sel[group.ravel() == gi]
            # with ``clip``, the points outside [zlo, zhi] are dropped as they are computed (a
            # sub-patch across a chunk's edge has many)
            chunks.append(_evaluate(ps, rs, bernstein_cached(cache, a, p), bernstein_cached(cache, b, q),
                                    (zlo, zhi) if clip else None))
            owners.append((len(chunks[-1]), ps.surface))
    ts = plan.triangles
    if ts is not None:
        sel = np.nonzero((ts.zrange[:, 1] >= zlo) & (ts.zrange[:, 0] <= zhi))[0]
        for part in np.array_split(sel, max(1, int(ts.counts[sel].sum() // 2_000_000) + 1)):
            tri = ts.sample(part)
            chunks.append(tri[(tri[:, 2] >= zlo) & (tri[:, 2] <= zhi)] if clip else tri)
            owners.append((len(chunks[-1]), len(model.surfaces)))
    if plan.cloud is not None:
        a, b = np.searchsorted(plan.cloud[:, 2], [zlo, zhi], side="left")
        chunks.append(plan.cloud[a:b])
        owners.append((len(chunks[-1]), len(model.surfaces)))
    pts = np.concatenate(chunks) if chunks else np.empty((0, 3))
    ids = None
    if with_ids:
        counts, surf = (np.array(v, np.int64) for v in zip(*owners)) if owners else (np.zeros(0, np.int64),) * 2
        ids = np.repeat(surf.astype(np.int32), counts)
    # with ``clip``, each chunk holds only points within [zlo, zhi] already (the edge points'
    # and the cloud's by their own tests)
    if clip and sort:
        order = np.argsort(pts[:, 2], kind="stable")
        pts, ids = pts[order], (ids[order] if with_ids else None)
    return (pts, ids) if with_ids else pts


def _evaluate(ps, rs, bs, bt, zclip=None):
    """(k, 3) grid points of the sub-patches ``rs`` of ``ps``, sub-patch after sub-patch, each
    row-major: where a trim loop crosses one, those inside; with ``zclip`` (zlo, zhi), those
    with zlo <= z <= zhi."""
    a, b = len(bs), len(bt)
    p1, q1 = bs.shape[1], bt.shape[1]
    h = np.matmul(bs, ps.nets(rs).reshape(len(rs), p1, -1))  # (g, a, (q+1) 4)
    h = np.matmul(h.reshape(len(rs), a, q1, 4).transpose(0, 1, 3, 2), bt.T)  # (g, a, 4, b)
    mask = np.ones((0, 0), np.bool_)
    if ps.trim_state is not None:
        cut = ps.trim_state[rs] == TrimState.CROSSED
        if cut.any():
            mask = np.ones((len(rs), a * b), np.bool_)
            for j in np.nonzero(cut)[0]:
                mask[j] = inside_region(ps.region, ps.rects[rs[j]], a, b)
    zlo, zhi = zclip if zclip is not None else (0.0, 0.0)
    return _dehomogenise(h, mask, zclip is not None, float(zlo), float(zhi))


@njit(cache=True)
def _dehomogenise(h, mask, clip, zlo, zhi):
    """(k, 3): h[..., :3, :] / h[..., 3:, :] of (g, a, 4, b) homogeneous points, node (i, j)
    of sub-patch s at row (s a + i) b + j before any is left out: those ``mask`` (g, a b) clears
    (when it has rows) and, with ``clip``, those outside zlo <= z <= zhi (the division,
    transpose, reshape and masks of the whole-array form in one pass)."""
    g, a, _, b = h.shape
    masked = mask.shape[0] > 0
    out = np.empty((g * a * b, 3))
    n = 0
    for k in range(g):
        for i in range(a):
            for j in range(b):
                if masked and not mask[k, i * b + j]:
                    continue
                w = h[k, i, 3, j]
                z = h[k, i, 2, j] / w
                if clip and not (z >= zlo and z <= zhi):
                    continue
                out[n, 0] = h[k, i, 0, j] / w
                out[n, 1] = h[k, i, 1, j] / w
                out[n, 2] = z
                n += 1
    return out[:n]


def _classify_rects(surf: Surface, rects):
    """Which sub-patch rectangles lie inside, outside or across the trim loops."""
    region = trim_region(surf)
    boxes = shapely.box(rects[:, 0], rects[:, 2], rects[:, 1], rects[:, 3])
    state = np.where(shapely.contains(region, boxes), TrimState.INSIDE,
                     np.where(shapely.intersects(region, boxes), TrimState.CROSSED, TrimState.OUTSIDE))
    return {"trim_state": state.astype(np.int8), "region": region}


def inside_region(region, rect, a, b):
    """Mask of the (a x b) grid nodes of ``rect`` inside the trimmed region (row-major)."""
    u = np.linspace(rect[0], rect[1], a)
    v = np.linspace(rect[2], rect[3], b)
    return shapely.contains_xy(region, np.repeat(u, b), np.tile(v, a))


def warm_up():
    """Compile (or load from numba's cache) this module's kernel on a tiny input."""
    _dehomogenise(np.ones((1, 1, 4, 1)), np.ones((0, 0), np.bool_), True, 0.0, 2.0)
