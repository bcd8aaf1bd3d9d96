"""Layer heights: uniform, snapped to flat faces, or adaptive to the surface's slope.

The paper's method slices each plane on its own, so any increasing sequence of planes works.
A :class:`LayerPlan` says, per layer, its plane ``z`` (where the section is taken) and the slab
``[bottom, top]`` it is printed as; ``top - bottom`` is the layer's thickness.

- Uniform (the default): layers ``[z0 + k lambda, z0 + (k + 1) lambda]``, the plane in the
  middle (:func:`pointslice.api.plane_heights`).
- Snapped flats (``snap_flats``): the same layers, but a layer holding a horizontal face gets
  its plane just below the face (``SNAP_FRACTION`` x min(eps, lambda)), so that a flange or a
  top thinner than a layer is not lost between two planes.
- Adaptive (``adaptive = c``): the stair-step (cusp) height of a layer of thickness t where the
  surface normal makes the angle theta with z is about ``t |cos theta|`` (Dolenc and Makela,
  1994); each layer is the thickest in ``[min_layer_height, max_layer_height]`` whose worst
  point (largest ``|n_z|`` over the layer's z range) keeps it within c. Horizontal faces are
  layer boundaries, and the layers either side of one have their plane just beside it.

The slope comes from the model itself: the exact derivatives of the B-spline surfaces on a
coarse sampling grid (each grid quad stands for the z range of its four corners with the
largest ``|n_z|`` of them), the facet normals of a mesh, or the principal axes of each point's
neighbours in a point cloud.

Examples
--------
A sphere of radius 20 mm: thin layers near the poles, thick ones at the equator.

>>> from pointslice.model import load_model
>>> from pointslice.slicing.adaptive import slope_profile, adaptive_plan
>>> model = load_model("sphere")
>>> prof = slope_profile(model, spacing=0.5, step=0.01)
>>> plan = adaptive_plan(prof, cusp=0.02, thinnest=0.05, thickest=0.3)
>>> bool(plan.thickness[0] == 0.05), bool(abs(plan.thickness[len(plan) // 2] - 0.3) < 1e-9)
(True, True)
>>> bool(plan.top[-1] == prof.zmax)
True
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np
from numba import njit

#: A plane beside a flat face lies this fraction of min(eps, thinnest layer) from it.
SNAP_FRACTION = 0.1
#: A quad whose every corner's normal (or a facet whose normal) lies within this angle of z
#: (degrees), with no z extent, is on a flat face: a horizontal tangent point of a curved surface
#: (a dome's top, a rim) tilts its quads' corners by the curvature times the grid spacing.
FLAT_DEGREES = 0.01
#: Cloud points: within this angle of z (degrees), a scan's normals being noisy.
CLOUD_FLAT_DEGREES = 3.0
#: ... "no z extent": within this fraction of the model's size.
FLAT_ZTOL = 1e-7
#: Bins of the slope profile per thinnest layer.
BINS_PER_LAYER = 8
#: Neighbours of a cloud point whose principal axes give its normal.
CLOUD_NEIGHBOURS = 12
#: Cloud points at one z (within a tenth of the spacing) that make a flat face.
CLOUD_FLAT_POINTS = 50
#: Surface grid nodes evaluated at once for the normals.
BLOCK_NODES = 1 << 20
#: Layers are planned this fraction under the cusp bound: a quad's normal between its corners
#: differs from theirs at second order in the spacing (on the 20 mm sphere at 0.1 mm, 1e-5).
CUSP_MARGIN = 1e-3


@dataclass(frozen=True, eq=False)
class LayerPlan:
    """Where each layer's plane lies and which slab it is printed as.

    Attributes
    ----------
    z : (n,) float64
        Plane heights, strictly increasing.
    bottom, top : (n,) float64
        Each layer's slab, ``bottom <= z < top``.
    variable : bool
        The layers differ in thickness (adaptive): a format with one layer height (SL1) cannot
        carry them.
    flats : (f,) float64
        Heights of the horizontal faces found (empty where none was looked for).
    """

    z: np.ndarray
    bottom: np.ndarray
    top: np.ndarray
    variable: bool = False
    flats: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def thickness(self):
        """(n,) float64: ``top - bottom``."""
        return self.top - self.bottom

    def __len__(self):
        return len(self.z)


@dataclass(frozen=True, eq=False)
class SlopeProfile:
    """The steepest-to-z surface normal, bin by bin over the model's height.

    Attributes
    ----------
    zmin, zmax : float
        The model's height range.
    step : float
        Bin height, mm: bin i is ``[zmin + i step, zmin + (i + 1) step)``.
    worst : (b,) float64
        Largest ``|n_z|`` of the surface reaching each bin, flat faces left out (they become
        layer boundaries); 0 where no surface reaches.
    flats : (f,) float64
        Heights of horizontal faces, increasing.
    """

    zmin: float
    zmax: float
    step: float
    worst: np.ndarray
    flats: np.ndarray

    def bins(self, z):
        """Bin index of each height (clipped to the profile)."""
        i = np.floor((np.asarray(z, float) - self.zmin) / self.step).astype(np.int64)
        return np.clip(i, 0, len(self.worst) - 1)

    def worst_between(self, lo, hi):
        """(k,) float64: largest ``|n_z|`` over each range ``[lo_k, hi_k]`` (the bins it touches)."""
        a, b = self.bins(lo), self.bins(hi)
        # a sparse table would be faster; layers are few and short, so a cumulative max per row is enough
        width = int((b - a).max(initial=0)) + 1
        idx = np.minimum(a[:, None] + np.arange(width)[None, :], len(self.worst) - 1)
        vals = np.where(idx <= b[:, None], self.worst[idx], 0.0)
        return vals.max(axis=1) if len(a) else np.zeros(0)


@njit(cache=True)
def _range_max(lo, hi, val, n):
    """out[b] = max of val over the intervals [lo, hi] (bins) holding b; each bin written once
    (intervals in decreasing value, skipping filled bins by a path-compressed pointer)."""
    out = np.zeros(n)
    nxt = np.arange(n + 1)
    order = np.argsort(-val)
    for k in order:
        b = lo[k]
        while True:
            # find the first unfilled bin at or after b
            r = b
            while nxt[r] != r:
                r = nxt[r]
            while nxt[b] != r:
                b2 = nxt[b]
                nxt[b] = r
                b = b2
            b = r
            if b > hi[k] or b >= n:
                break
            out[b] = val[k]
            nxt[b] = b + 1
            b += 1
    return out


def _bernstein_derivative(s, degree):
    """(len(s), degree + 1): d/ds of the Bernstein polynomials of ``degree``."""
    from ..sampling.density import bernstein

    low = bernstein(s, degree - 1)
    out = np.zeros((len(s), degree + 1))
    out[:, 1:] += degree * low
    out[:, :-1] -= degree * low
    return out


def surface_quads(model, spacing, block_nodes=BLOCK_NODES, bound=True):
    """The surfaces' sampling grid at ``spacing``, as quads with their normals, block by block.

    Parameters
    ----------
    model : Model
    spacing : float
        Grid spacing, mm (every surface point within this of a node).
    block_nodes : int
        Grid nodes evaluated at once (memory is set by this, not by the model).
    bound : bool
        Bound each quad's ``|n_z|`` from above (its corners' largest, leaned towards z by half
        the angle their normals span); False: the corners' largest, an estimate.

    Yields
    ------
    zlo, zhi : (m,) float64
        Each quad's z range (of its four corners).
    nz : (m,) float64
        The largest ``|n_z|`` over the quad (exact derivatives at its corners; 1 where the
        normal is undefined at a corner, a pole).
    level : (m,) float64
        The smallest ``|n_z|`` of its corners (1 on a flat face).
    """
    from ..model import Model
    from ..sampling.density import bernstein_cached, inside_region, plan_sampling

    plan = plan_sampling(Model(model.surfaces, source=model.source), spacing)
    cache = {}
    for ps in plan.patches:
        p, q = model.surfaces[ps.surface].degree
        sel = np.arange(len(ps.rects)) if ps.trim_state is None else np.flatnonzero(ps.trim_state > 0)
        if not len(sel):
            continue
        sizes, group = np.unique(ps.nodes[sel], axis=0, return_inverse=True)
        for gi, (a, b) in enumerate(sizes):
            bs, bt = bernstein_cached(cache, a, p), bernstein_cached(cache, b, q)
            ds, dt = _bernstein_derivative(np.linspace(0, 1, a), p), _bernstein_derivative(np.linspace(0, 1, b), q)
            members = sel[group.ravel() == gi]
            per = max(1, block_nodes // int(a * b))
            for start in range(0, len(members), per):
                rs = members[start : start + per]
                yield _patch_quads(ps, rs, (a, b), (p, q), (bs, bt, ds, dt), inside_region, bound)


def _patch_quads(ps, rs, nodes, degree, basis, inside_region, bound=True):
    """(zlo, zhi, |n_z|, corners' smallest |n_z|) of the grid quads of the sub-patches ``rs`` of
    one PatchSet (``bound``:
    the corners' largest |n_z| raised by half their normals' spread, else the corners' own)."""
    (a, b), (p, q), (bs, bt, ds, dt) = nodes, degree, basis
    net = ps.nets(rs).reshape(len(rs), p + 1, -1)

    def grid(mu, mv):
        h = np.matmul(mu, net).reshape(len(rs), a, q + 1, 4).transpose(0, 1, 3, 2)
        return np.matmul(h, mv.T).transpose(0, 1, 3, 2)  # (g, a, b, 4)

    h, hs, ht = grid(bs, bt), grid(ds, bt), grid(bs, dt)
    w = h[..., 3:]
    pt = h[..., :3] / w
    su = (hs[..., :3] - hs[..., 3:] * pt) / w
    sv = (ht[..., :3] - ht[..., 3:] * pt) / w
    n = np.cross(su, sv)
    norm = np.linalg.norm(n, axis=-1)
    scale = np.linalg.norm(su, axis=-1) * np.linalg.norm(sv, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        # a collapsed edge (a pole, a cap's centre) has a derivative of (nearly) zero: its normal
        # is noise; measured against the sub-patch's largest |S_u| |S_v|, not the point's own
        ok = norm > 1e-9 * scale.max(axis=(1, 2), keepdims=True)
        unit = np.where(ok[..., None], n / norm[..., None], np.nan)
    nz = np.abs(unit[..., 2])
    z = pt[..., 2]
    keep = np.ones((len(rs), a, b), bool)
    if ps.trim_state is not None:
        for j in np.flatnonzero(ps.trim_state[rs] == 2):
            keep[j] = inside_region(ps.region, ps.rects[rs[j]], a, b).reshape(a, b)

    def corners(v):
        return np.stack([v[:, :-1, :-1], v[:, 1:, :-1], v[:, :-1, 1:], v[:, 1:, 1:]], -1)

    cz, cn = corners(z), corners(nz)
    inside = corners(keep).any(-1)
    # a quad at a collapsed edge takes 1: the surface's normal there (a pole's) may be vertical
    worst = np.where(np.isnan(cn).any(-1), 1.0, cn.max(-1))
    if bound:
        # between its corners the normal can lean nearer z than any corner's (over a dome's top,
        # or where it turns fast, as on the teapot's knob): by up to half the angle the corners'
        # normals span
        cu = np.stack([corners(unit[..., i]) for i in range(3)], -1)  # (g, a-1, b-1, 4, 3)
        pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
        dots = np.stack([np.einsum("...i,...i->...", cu[..., i, :], cu[..., j, :]) for i, j in pairs], -1)
        spread = np.arccos(np.clip(np.where(np.isnan(dots), 1.0, dots), -1.0, 1.0)).max(-1)
        lean = np.arccos(np.clip(worst, 0.0, 1.0))
        worst = np.cos(np.maximum(lean - spread / 2, 0.0))
    level = np.where(np.isnan(cn), 1.0, cn).min(-1)  # the corners' smallest |n_z|
    return cz.min(-1)[inside], cz.max(-1)[inside], worst[inside], level[inside]


def triangle_quads(triangles):
    """A mesh's facets as (zlo, zhi, |n_z|, |n_z|); facets of no area are left out."""
    t = np.asarray(triangles, float)
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 0
    nz = np.abs(n[ok, 2]) / norm[ok]
    return t[ok, :, 2].min(1), t[ok, :, 2].max(1), nz, nz


def cloud_quads(points, neighbours=CLOUD_NEIGHBOURS):
    """A point cloud's normals (principal axes of each point's neighbours) as (zlo, zhi, |n_z|):
    each point stands for the z range its neighbourhood's tangent disk spans."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points, float)
    k = min(neighbours, len(pts))
    dist, idx = cKDTree(pts).query(pts, k)
    nb = pts[idx] - pts[idx].mean(axis=1, keepdims=True)
    _, vec = np.linalg.eigh(np.einsum("nki,nkj->nij", nb, nb))
    nz = np.abs(vec[:, 2, 0])  # the eigenvector of the smallest eigenvalue
    r = dist[:, -1] * np.sqrt(np.clip(1 - nz**2, 0, 1))
    return pts[:, 2] - r, pts[:, 2] + r, nz


def _flat_levels(z, tol):
    """Cluster heights (sorted) that lie within ``tol`` of the next: one level per cluster."""
    if not len(z):
        return np.zeros(0)
    z = np.sort(z)
    cuts = np.flatnonzero(np.diff(z) > tol) + 1
    return np.array([np.median(g) for g in np.split(z, cuts)])


def slope_profile(model, spacing, step, bbox=None, bound=True):
    """The slope profile of a model: worst ``|n_z|`` per z bin and the flat faces.

    Parameters
    ----------
    model : Model
        As placed (the bins start at its lowest point).
    spacing : float
        Sampling grid spacing for the surfaces' normals, mm.
    step : float
        Bin height, mm.
    bbox : (2, 3) array, optional
        The model's box (computed when not given).
    bound : bool
        Surfaces: bound each grid quad's ``|n_z|`` (see :func:`surface_quads`); False gives
        the corners' own values (for measuring on a finer grid).

    Returns
    -------
    SlopeProfile
    """
    bbox = model.bbox() if bbox is None else np.asarray(bbox, float)
    zmin, zmax = float(bbox[0, 2]), float(bbox[1, 2])
    ztol = FLAT_ZTOL * max(float(np.linalg.norm(bbox[1] - bbox[0])), 1.0)
    n = max(int(np.ceil((zmax - zmin) / step)) + 1, 1)
    prof = SlopeProfile(zmin, zmax, float(step), np.zeros(n), np.zeros(0))
    worst = np.zeros(n)
    levels = []
    cos_flat = np.cos(np.radians(FLAT_DEGREES))

    def add(lo, hi, nz, flat, at=None):
        # each block reduced at once: the bins' maxima and its flat faces' levels
        nonlocal worst
        levels.append(_flat_levels(lo[flat], 10 * ztol) if at is None else at)
        keep = ~flat
        worst = np.maximum(worst, _range_max(prof.bins(lo[keep]), prof.bins(hi[keep]), np.clip(nz[keep], 0.0, 1.0), n))

    blocks = surface_quads(model, spacing, bound=bound) if model.surfaces else iter(())
    if model.triangles is not None:
        blocks = itertools.chain(blocks, [triangle_quads(model.triangles)])
    for lo, hi, nz, level in blocks:
        add(lo, hi, nz, (hi - lo <= ztol) & (level >= cos_flat))
    if model.points is not None:
        lo, hi, nz = cloud_quads(model.points)
        add(lo, hi, nz, *_cloud_flats(model.points[:, 2], lo, hi, nz, ztol))
    flats = _flat_levels(np.concatenate(levels), 10 * ztol) if levels else np.zeros(0)
    return replace(prof, worst=worst, flats=flats)


def _cloud_flats(z, lo, hi, nz, ztol):
    """(mask, heights) of the cloud points on flat faces: nearly level normals, many at one height."""
    level = nz >= np.cos(np.radians(CLOUD_FLAT_DEGREES))
    tol = max(float(np.median(hi - lo)) if len(lo) else 0.0, ztol) / 10 + ztol
    zc = np.sort(z[level])
    cuts = np.flatnonzero(np.diff(zc) > tol) + 1
    groups = [g for g in np.split(zc, cuts) if len(g) >= CLOUD_FLAT_POINTS and g[-1] - g[0] <= 10 * tol]
    if not groups:
        return np.zeros(len(z), bool), np.zeros(0)
    at = np.array([np.median(g) for g in groups])
    near = np.abs(z[:, None] - at[None, :]).min(1) <= 10 * tol
    return near & level, at


def uniform_plan(zmin, zmax, layer_height):
    """The default layers: planes at ``zmin + (k + 1/2) lambda`` below the top, each the middle
    of its layer (:func:`pointslice.api.plane_heights`)."""
    from ..api import plane_heights

    z = plane_heights(zmin, zmax, layer_height)
    return LayerPlan(z, z - layer_height / 2, z + layer_height / 2)


def snap_uniform(plan: LayerPlan, flats, zmin, zmax, layer_height, offset):
    """Uniform layers with a plane ``offset`` below each flat face (in the layer that holds
    that height; a layer over the last plane is added where a flat top lies in it).

    Where several flats share a layer, the highest one's plane is kept.
    """
    z, bottom, top = plan.z.copy(), plan.bottom.copy(), plan.top.copy()
    want = np.asarray(flats, float) - offset
    want = want[(want > zmin) & (want < zmax)]
    if not len(want):
        return replace(plan, flats=np.asarray(flats, float))
    k = np.floor((want - zmin) / layer_height + 1e-12).astype(np.int64)
    extra = int(k.max()) + 1 - len(z)
    if extra > 0:
        start = len(z)
        idx = np.arange(start, start + extra)
        z = np.r_[z, zmin + (idx + 0.5) * layer_height]
        bottom = np.r_[bottom, zmin + idx * layer_height]
        top = np.r_[top, zmin + (idx + 1) * layer_height]
    # the highest flat of each layer wins: assign in increasing order
    order = np.argsort(want)
    z[k[order]] = np.clip(want[order], bottom[k[order]], np.nextafter(top[k[order]], -np.inf))
    if extra > 0:
        # an added layer holds only a flat's plane (its middle would lie over the model)
        keep = np.r_[np.ones(start, bool), np.isin(np.arange(start, len(z)), k)]
        z, bottom, top = z[keep], bottom[keep], top[keep]
    return LayerPlan(z, bottom, top, False, np.asarray(flats, float))


def _thickest(prof: SlopeProfile, z, cusp, thinnest, thickest):
    """The thickest layer from ``z`` in [thinnest, thickest] whose worst point keeps
    ``t |n_z|`` within ``cusp``."""
    b0 = int(prof.bins(z))
    nwin = int(np.ceil(thickest / prof.step)) + 2
    worst = prof.worst[b0 : b0 + nwin]
    if len(worst) < nwin:
        worst = np.r_[worst, np.zeros(nwin - len(worst))]
    edges = prof.zmin + (b0 + 1 + np.arange(nwin)) * prof.step - z  # right edge of each bin, from z
    m = np.maximum.accumulate(worst)
    with np.errstate(divide="ignore"):
        cap = np.where(m > 0, cusp / np.where(m > 0, m, 1.0), np.inf)
    reach = np.minimum(edges, cap)
    start = np.r_[-np.inf, edges[:-1]]  # the first bin is always entered (z may round onto its top)
    ok = reach > start
    ok &= np.cumprod(ok).astype(bool)  # bins past the first one it cannot enter do not count
    return float(np.clip(reach[ok].max(), thinnest, thickest))


def adaptive_plan(prof: SlopeProfile, cusp, thinnest, thickest, offset=None):
    """Layers whose cusp height ``t |n_z|`` (worst point of each layer) stays within ``cusp``.

    Parameters
    ----------
    prof : SlopeProfile
    cusp : float
        Largest stair-step height, mm.
    thinnest, thickest : float
        Layer thickness bounds, mm. Where even the thinnest layer exceeds ``cusp`` (the surface
        nearly horizontal), the layer is the thinnest; a layer is thinner still only right under
        a flat face or the top, where less than two thinnest layers of height are left.
    offset : float, optional
        Distance of a plane from the flat face beside it (default ``SNAP_FRACTION`` x thinnest).

    Returns
    -------
    LayerPlan
        Flat faces are layer boundaries; a layer with a flat face (or the model's flat bottom
        or top) at one end only has its plane ``offset`` from it, inside the layer; every other
        plane is in the middle of its layer.
    """
    offset = SNAP_FRACTION * thinnest if offset is None else offset
    cusp = cusp * (1 - CUSP_MARGIN)
    zmin, zmax = prof.zmin, prof.zmax
    tol = max(offset / 10, 1e-12)
    inner = prof.flats[(prof.flats > zmin + tol) & (prof.flats < zmax - tol)]
    cuts = np.r_[zmin, inner, zmax]
    flat_at = np.r_[np.any(np.abs(prof.flats - zmin) <= tol), np.ones(len(inner), bool),
                    np.any(np.abs(prof.flats - zmax) <= tol)]
    bottoms, tops, lo_flat, hi_flat = [], [], [], []
    for s in range(len(cuts) - 1):
        a, b = float(cuts[s]), float(cuts[s + 1])
        z = a
        first = len(bottoms)
        while b - z > tol:
            left = b - z
            t = _thickest(prof, z, cusp, thinnest, thickest)
            if left <= t:
                t = left
            elif left - t < thinnest:
                # the remainder would be too thin: leave exactly one thinnest layer (or two halves)
                t = left - thinnest if left >= 2 * thinnest else left / 2
            bottoms.append(z)
            z = b if b - (z + t) <= tol else z + t
            tops.append(z)
        n = len(bottoms) - first
        lo_flat += [bool(flat_at[s])] + [False] * (n - 1) if n else []
        hi_flat += [False] * (n - 1) + [bool(flat_at[s + 1])] if n else []
    bottom, top = np.array(bottoms), np.array(tops)
    lo_flat, hi_flat = np.array(lo_flat, bool), np.array(hi_flat, bool)
    z = (bottom + top) / 2
    near = np.minimum(offset, (top - bottom) / 2)
    z = np.where(hi_flat & ~lo_flat, top - near, z)
    z = np.where(lo_flat & ~hi_flat, bottom + near, z)
    return LayerPlan(z, bottom, top, True, prof.flats)


def layer_cusps(prof: SlopeProfile, plan: LayerPlan):
    """(n,) float64: each layer's cusp height, thickness x the worst ``|n_z|`` in its z range
    (flat faces, which are layer boundaries or planes' neighbours, left out)."""
    return plan.thickness * prof.worst_between(plan.bottom, plan.top)


def plan_layers(model, params, bbox=None) -> LayerPlan:
    """The layers of a slice: uniform, snapped to the flats, or adaptive (from ``params``).

    Parameters
    ----------
    model : Model
        As placed.
    params : SliceParams
    bbox : (2, 3) array, optional
    """
    bbox = model.bbox() if bbox is None else np.asarray(bbox, float)
    zmin, zmax = float(bbox[0, 2]), float(bbox[1, 2])
    lam = params.layer_height
    if params.adaptive is None and not params.snap_flats:
        return uniform_plan(zmin, zmax, lam)
    thinnest = params.min_layer_height if params.adaptive is not None else lam
    offset = SNAP_FRACTION * min(params.epsilon, thinnest)
    spacing = 2 * max(thinnest, params.epsilon)
    prof = slope_profile(model, spacing, thinnest / BINS_PER_LAYER, bbox)
    if params.adaptive is None:
        return snap_uniform(uniform_plan(zmin, zmax, lam), prof.flats, zmin, zmax, lam, offset)
    return adaptive_plan(prof, params.adaptive, params.min_layer_height, params.max_layer_height, offset)

