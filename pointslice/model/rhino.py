"""Rhino .3dm files through rhino3dm (the ``rhino`` extra): Breps, NURBS surfaces, extrusions.

rhino3dm gives each Brep face's NURBS surface and its loops (``BrepFace.Loops``, each trim's
3-D edge, ``EdgeIndex`` and ``IsReversed``), but not the 2-D trim curves. Each loop is rebuilt
in the NURBS surface's (u, v): the trims' 3-D edges are sampled in loop order (reversed where
the trim runs against its edge) and projected onto the surface (closest points,
:func:`project_points`, restarted off a pole or from the neighbouring samples' feet where a
grid start went wrong). A projection alone is ambiguous in two places, and both are resolved
from the loop's own order:

- on a seam of a closed surface u0 and u1 are the same points: a run of samples along the seam
  takes the side that keeps the face on the loop's left (openNURBS's convention: outer loops
  counter-clockwise, inner loops clockwise), a single sample the side of its neighbours;
- at a pole (a collapsed side: a sphere's, a cone's apex) every u is the same point: a sample
  there takes the u of its neighbour along the loop, so that a singular trim (no 3-D edge)
  becomes the straight (u, v) segment along the pole between the trims either side.

Each rebuilt loop is checked: closed in (u, v) where its trims meet, simple, oriented (outer
counter-clockwise, inner clockwise), and, where the file stores a render mesh of the face
(``BrepFace.GetMesh``), the region agrees with the mesh (the same area; the mesh's area lies
inside it). A loop failing a check is reported in the model's notes with its face, never
dropped silently; the face is still sampled (an outer loop running round the whole domain is
the untrimmed face, a loop written the wrong way round is rebuilt with its seams on the other
side and reversed, a self-crossing one is taken by even-odd in sampling, a face whose outer
loop cannot be rebuilt at all is sampled untrimmed). The file's unit system is kept on the
model and converted to millimetres on loading.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from ..errors import ModelError, require
from ..planar import cyclic_runs, shoelace_area
from .model import Model
from .surface import Surface, project_points

_UNIT_NAMES = {
    "Millimeters": "mm", "Centimeters": "cm", "Meters": "m", "Inches": "in", "Feet": "ft",
    "Microns": "um", "None": "mm",
}
#: Samples along each trim's 3-D edge, at least (more for edges of many spans).
EDGE_SAMPLES = 200
SAMPLES_PER_SPAN = 24
MAX_EDGE_SAMPLES = 4000
#: A side of the domain is a pole where its 3-D length is below this many tolerances.
POLE_FACTOR = 1.0
#: The render mesh's area and the rebuilt region's may differ by this share, and this share of
#: the mesh may lie outside the region (a coarse render mesh's chords cut curved faces short).
MESH_AREA_TOLERANCE = 0.05
#: Cells per direction for a trimmed region's area.
AREA_NODES = 64
#: Samples over a render mesh's triangles for its coverage (at most, about).
MESH_SAMPLES = 20000
#: Passes restarting a projection from its neighbours along the loop, at most.
NEIGHBOUR_PASSES = 16


class LoopProblem(enum.Enum):
    """What a rebuilt loop's checks found."""

    OFF_SURFACE = "edge off its surface"
    GAP = "not closed in (u, v)"
    SEAM_JUMP = "jumps across a seam"
    CROSSING = "crosses itself"
    ORIENTATION = "wrongly oriented"
    DEGENERATE = "fewer than 3 distinct points"
    MESH = "disagrees with the render mesh"


def nurbs_to_surface(ns, name="") -> Surface:
    """A rhino3dm NurbsSurface as a :class:`Surface` (openNURBS knots lack the two end knots)."""
    pts = ns.Points
    nu, nv = pts.CountU, pts.CountV
    ctrl = np.empty((nu, nv, 3))
    w = np.empty((nu, nv))
    for i in range(nu):
        for j in range(nv):
            p = pts.GetPoint(i, j)
            ctrl[i, j] = (p.X, p.Y, p.Z)
            w[i, j] = pts[i, j].W
    ku = np.array(list(ns.KnotsU))
    kv = np.array(list(ns.KnotsV))
    ku = np.r_[ku[0], ku, ku[-1]]
    kv = np.r_[kv[0], kv, kv[-1]]
    return Surface((ns.OrderU - 1, ns.OrderV - 1), ku, kv, ctrl, w, name=name)


# -- the surface's seams and poles --------------------------------------------------------------
@dataclass(frozen=True)
class Topology:
    """Seams and poles of a surface's domain.

    Attributes
    ----------
    domain : (2, 2) float64
        ((u0, u1), (v0, v1)).
    closed : (2,) bool
        The u = u0 and u = u1 sides coincide (closed in u), and likewise in v.
    poles : tuple of (axis, end, (3,) float64)
        Collapsed sides: ``axis`` the coordinate that is free there (0, u, on a side v = const;
        1, v, on a side u = const); ``end`` 0 where the other coordinate is at its low end, 1 at
        its high end; the pole's point.
    tol : float
        3-D tolerance: points this close are the same point.
    """

    domain: np.ndarray
    closed: np.ndarray
    poles: tuple
    tol: float

    @property
    def period(self):
        """(2,) float64: the domain's extent in u and v."""
        return self.domain[:, 1] - self.domain[:, 0]


def surface_topology(surf: Surface, tol: float, n=33) -> Topology:
    """Find which sides of a surface's domain are seams and which are poles."""
    dom = np.array(surf.domain, dtype=float)
    t = np.linspace(0, 1, n)

    def side(axis, end):
        """(n, 3) points along the side where coordinate ``axis`` is at its ``end``."""
        fixed = np.full(n, dom[axis, end])
        free = dom[1 - axis, 0] + t * (dom[1 - axis, 1] - dom[1 - axis, 0])
        return surf.evaluate(fixed, free) if axis == 0 else surf.evaluate(free, fixed)

    sides = {(a, e): side(a, e) for a in (0, 1) for e in (0, 1)}
    closed = np.array([np.linalg.norm(sides[(a, 0)] - sides[(a, 1)], axis=1).max() < tol for a in (0, 1)])
    poles = []
    for (a, e), p in sides.items():
        if np.ptp(p, axis=0).max() < POLE_FACTOR * tol:
            # a side u = const collapsed leaves v free there, and a side v = const leaves u free
            poles.append((1 - a, e, p.mean(axis=0)))
    return Topology(dom, closed, tuple(poles), float(tol))


# -- sampling the trims -------------------------------------------------------------------------
@dataclass(frozen=True)
class TrimSamples:
    """Points along one trim, in the loop's direction.

    Attributes
    ----------
    points : (n, 3) float64
        Both ends included; empty for a singular trim (a pole, no 3-D edge).
    edge : int
        The trim's edge index (-1 for a singular trim).
    """

    points: np.ndarray
    edge: int


def _edge_samples(edge):
    try:
        spans = int(edge.SpanCount)
    except Exception:  # a proxy without spans: the default count
        spans = 1
    return int(np.clip(SAMPLES_PER_SPAN * spans, EDGE_SAMPLES, MAX_EDGE_SAMPLES))


def sample_trims(brep, loop) -> list:
    """The :class:`TrimSamples` of a Brep loop, in loop order."""
    out = []
    for t in loop.Trims:
        if t.EdgeIndex < 0:
            out.append(TrimSamples(np.empty((0, 3)), -1))
            continue
        edge = brep.Edges[t.EdgeIndex]
        dom = edge.Domain
        ts = np.linspace(dom.T0, dom.T1, _edge_samples(edge))
        if t.IsReversed:
            ts = ts[::-1]
        pts = np.array([(p.X, p.Y, p.Z) for p in (edge.PointAt(float(x)) for x in ts)])
        out.append(TrimSamples(pts, int(t.EdgeIndex)))
    return out


# -- rebuilding a loop in (u, v) ---------------------------------------------------------------
def _newton(surf: Surface, topo: Topology, pts, u, v, iterations=20):
    """Closest points by damped Gauss-Newton from the given starts (wrapping closed directions).

    The damping keeps a step finite where the Jacobian is singular (next to a pole); a sample
    stops iterating once its step moves the foot by less than a millionth of the tolerance.

    Returns
    -------
    u, v, distance : (m,) float64
    """
    lo, hi = topo.domain[:, 0], topo.domain[:, 1]
    uv = np.column_stack([u, v]).astype(float)
    active = np.arange(len(uv))
    for _ in range(iterations):
        if not len(active):
            break
        s, su, sv = surf.derivatives(uv[active, 0], uv[active, 1])
        r = s - pts[active]
        a11, a12, a22 = (np.einsum("ij,ij->i", a, b) for a, b in ((su, su), (su, sv), (sv, sv)))
        b1, b2 = -np.einsum("ij,ij->i", su, r), -np.einsum("ij,ij->i", sv, r)
        damp = 1e-12 * (a11 + a22) + 1e-300
        a11, a22 = a11 + damp, a22 + damp
        det = a11 * a22 - a12 * a12
        step = np.column_stack([(a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det])
        x = uv[active] + step
        wrap = topo.closed
        x[:, wrap] = lo[wrap] + np.mod(x[:, wrap] - lo[wrap], hi[wrap] - lo[wrap])
        x[:, ~wrap] = np.clip(x[:, ~wrap], lo[~wrap], hi[~wrap])
        uv[active] = x
        active = active[np.sqrt(a11 * step[:, 0] ** 2 + a22 * step[:, 1] ** 2) >= 1e-6 * topo.tol]
    return uv[:, 0], uv[:, 1], np.linalg.norm(surf.evaluate(uv[:, 0], uv[:, 1]) - pts, axis=1)


def _pole_starts(surf: Surface, topo: Topology, pts, count=128):
    """Starts for samples near a pole, where a grid start gives no u: a search along the free
    coordinate at the offset from the pole that the sample's distance from it suggests.

    Returns
    -------
    u, v : (m,) float64
        Starts for each sample (from its nearest pole).
    """
    best = np.full(len(pts), np.inf)
    start = np.zeros((len(pts), 2))
    for axis, end, point in topo.poles:
        fixed = 1 - axis
        lo, hi = topo.domain[fixed]
        flo, fhi = topo.domain[axis]
        # the surface's speed away from the pole, from a point a hundredth of the range off it
        off = lo + 1e-2 * (hi - lo) if end == 0 else hi - 1e-2 * (hi - lo)
        probe = np.zeros((8, 2))
        probe[:, axis] = np.linspace(flo, fhi, 8)
        probe[:, fixed] = off
        speed = np.linalg.norm(surf.evaluate(probe[:, 0], probe[:, 1]) - point, axis=1).mean() / abs(off - (hi if end else lo))
        gap = np.linalg.norm(pts - point, axis=1)
        depth = np.clip(gap / max(speed, 1e-300), 1e-6 * (hi - lo), 0.25 * (hi - lo))
        at = (hi - depth) if end else (lo + depth)
        free = np.linspace(flo, fhi, count)
        cand = np.zeros((len(pts), count, 2))
        cand[..., axis] = free[None, :]
        cand[..., fixed] = at[:, None]
        flat = cand.reshape(-1, 2)
        dist = np.linalg.norm(surf.evaluate(flat[:, 0], flat[:, 1]).reshape(len(pts), count, 3) - pts[:, None], axis=2)
        k = dist.argmin(axis=1)
        d = dist[np.arange(len(pts)), k]
        better = d < best
        best[better] = d[better]
        start[better] = cand[np.arange(len(pts)), k][better]
    return start[:, 0], start[:, 1]


def project_loop(surf: Surface, topo: Topology, xyz):
    """(u, v) of a loop's samples on a surface, and their distances from it.

    A grid start can land on the wrong point next to a pole (every node there is the same 3-D
    point, with any u, and Gauss-Newton gets no gradient in u there) or fold: samples left
    further off than a tenth of the tolerance start again from a search along the pole's free
    coordinate (:func:`_pole_starts`), then from their neighbours' feet along the loop (which
    lie close by), a step along the loop per pass.

    Parameters
    ----------
    xyz : (n, 3) float64
        The samples in loop order (cyclic).

    Returns
    -------
    uv : (n, 2) float64
    distance : (n,) float64
    """
    u, v, d = project_points(surf, xyz)
    n = len(xyz)

    def retry(sel, su, sv):
        nu, nv, nd = _newton(surf, topo, xyz[sel], su, sv)
        # only a real gain counts: an edge lying off its face within the file's tolerance must
        # not keep the passes going on rounding noise
        better = nd < d[sel] - 0.05 * topo.tol
        u[sel[better]], v[sel[better]], d[sel[better]] = nu[better], nv[better], nd[better]
        return better.any()

    bad = np.nonzero(d > 0.1 * topo.tol)[0]
    if len(bad) and topo.poles:
        # a start on a pole has no gradient in the free coordinate: search along it, off the pole
        retry(bad, *_pole_starts(surf, topo, xyz[bad]))
    # then from the neighbours' feet, a step along the loop per pass, while that helps
    for _ in range(NEIGHBOUR_PASSES):
        bad = np.nonzero(d > 0.1 * topo.tol)[0]
        if not len(bad):
            break
        if not any([retry(bad, u[(bad + s) % n], v[(bad + s) % n]) for s in (-1, 1)]):
            break
    return np.column_stack([u, v]), d


def _wrapped(d, period):
    """Differences taken the short way round a period."""
    return (d + period / 2) % period - period / 2


def _resolve_seams(uv, axis, topo: Topology, on_seam, fixed, face_left=True):
    """Put samples lying on a seam of coordinate ``axis`` on the right side of the domain.

    Parameters
    ----------
    uv : (n, 2) float64
        Projected parameters (closed directions wrapped into [lo, hi)); changed in place.
    axis : {0, 1}
    on_seam : (n,) bool
        Samples whose ``axis`` coordinate is ambiguous (lo or hi).
    fixed : (n,) bool
        Samples whose ``axis`` coordinate is known (neither on the seam nor free at a pole).
    face_left : bool
        The face lies left of the loop (openNURBS); False for a loop written the other way.
    """
    n = len(uv)
    lo, hi = topo.domain[axis]
    period = hi - lo
    other = 1 - axis
    low_side = np.where(uv[:, axis] - lo < period / 2, uv[:, axis], uv[:, axis] - period)
    for start, length in cyclic_runs(on_seam):
        idx = (start + np.arange(length)) % n
        along = _wrapped(np.diff(uv[idx, other]), topo.period[other]) if topo.closed[other] else np.diff(uv[idx, other])
        travel = along.sum()
        if length >= 2 and abs(travel) > 1e-9 * topo.period[other]:
            # the face lies left of the loop: going up the seam in v (axis u) it is on the
            # u1 side; going along a v seam in +u, it is on the v0 side
            high = (travel > 0 if axis == 0 else travel < 0) == face_left
        else:
            # a sample touching the seam: the side of its nearest known neighbour
            ref = None
            for k in range(1, n):
                for j in ((start - k) % n, (start + length - 1 + k) % n):
                    if fixed[j]:
                        ref = uv[j, axis]
                        break
                if ref is not None:
                    break
            high = ref is not None and ref - lo > period / 2
        uv[idx, axis] = low_side[idx] + (period if high else 0.0)


def _fill_free(uv, axis, free, known):
    """Give samples at a pole (``free`` in ``axis``) the coordinate of their neighbours.

    The first half of each run takes the value before it and the second half the value after
    it, so the loop runs along the pole from one to the other in a straight (u, v) segment.
    """
    n = len(uv)
    for start, length in cyclic_runs(free):
        idx = (start + np.arange(length)) % n
        before = [(start - k) % n for k in range(1, n) if known[(start - k) % n]]
        after = [(start + length - 1 + k) % n for k in range(1, n) if known[(start + length - 1 + k) % n]]
        if not before:
            continue  # the whole loop is at a pole: nothing to copy from
        half = (length + 1) // 2
        uv[idx[:half], axis] = uv[before[0], axis]
        uv[idx[half:], axis] = uv[after[0], axis]


@dataclass(frozen=True)
class RebuiltLoop:
    """A loop in (u, v) and what its checks found.

    Attributes
    ----------
    uv : (k, 2) float64
        Distinct consecutive points; the loop closes from the last to the first.
    problems : tuple of (LoopProblem, str)
        Each failed check with a detail (a distance, the trim).
    """

    uv: np.ndarray
    problems: tuple = ()

    @property
    def ok(self):
        return not self.problems


def rebuild_loop(surf: Surface, topo: Topology, trims, outer: bool, face_left=True) -> RebuiltLoop:
    """Rebuild a loop's (u, v) polygon from its trims' 3-D samples and check it.

    Parameters
    ----------
    surf : Surface
    topo : Topology
        ``surf``'s seams and poles.
    trims : sequence of TrimSamples
        In loop order.
    outer : bool
        An outer loop (counter-clockwise) or an inner one (clockwise).
    face_left : bool
        Put samples along a seam on the side that keeps the face left of the loop (openNURBS's
        convention); False for the other side, to rebuild a loop written the wrong way round.
    """
    pts = [t.points for t in trims if len(t.points)]
    if not pts:
        return RebuiltLoop(np.empty((0, 2)), ((LoopProblem.DEGENERATE, "no 3-D edges"),))
    owner = np.concatenate([np.full(len(t.points), k) for k, t in enumerate(trims) if len(t.points)])
    xyz = np.concatenate(pts)
    uv, dist = project_loop(surf, topo, xyz)
    problems = []
    far = dist.max()
    if far > 10 * topo.tol:
        problems.append((LoopProblem.OFF_SURFACE, f"by up to {far:.3g}"))
    free, on_seam = _ambiguous(surf, topo, xyz, uv)
    for axis in (0, 1):
        if topo.closed[axis]:
            _resolve_seams(uv, axis, topo, on_seam[:, axis], ~on_seam[:, axis] & ~free[:, axis], face_left)
    for axis in (0, 1):
        if free[:, axis].any():
            _fill_free(uv, axis, free[:, axis], ~free[:, axis])
    uv = np.clip(uv, topo.domain[:, 0], topo.domain[:, 1])
    problems += _join_problems(uv, owner, free, topo)
    # consecutive duplicates (trim ends, samples at a pole) say nothing about the shape
    keep = np.linalg.norm(uv - np.roll(uv, 1, axis=0), axis=1) > 1e-12 * topo.period.max()
    uv = uv[keep] if keep.any() else uv[:1]
    problems += check_loop(uv, outer, topo)
    return RebuiltLoop(uv, tuple(problems))


def _ambiguous(surf: Surface, topo: Topology, xyz, uv):
    """Which samples' coordinates a projection cannot tell: at a pole, or on a seam.

    Sets the fixed coordinate of the samples at a pole (the pole's side) in ``uv``.

    Returns
    -------
    free : (n, 2) bool
        The coordinate is free: the sample is at a pole.
    on_seam : (n, 2) bool
        The coordinate is lo or hi of a closed direction: the sample is on its seam.
    """
    free = np.zeros((len(uv), 2), bool)
    for axis, end, point in topo.poles:
        at = np.linalg.norm(xyz - point, axis=1) < topo.tol
        free[at, axis] = True
        uv[at, 1 - axis] = topo.domain[1 - axis, end]
    on_seam = np.zeros((len(uv), 2), bool)
    for axis in np.nonzero(topo.closed)[0]:
        # on the seam where the seam's point (same other coordinate) is the sample's own point
        probe = uv.copy()
        probe[:, axis] = topo.domain[axis, 0]
        seam_pt = surf.evaluate(probe[:, 0], probe[:, 1])
        on_seam[:, axis] = (np.linalg.norm(seam_pt - xyz, axis=1) < topo.tol) & ~free[:, axis]
    return free, on_seam


def _join_problems(uv, owner, free, topo):
    """Gaps in (u, v) where one trim ends and the next begins, and jumps across a seam."""
    out = []
    n = len(uv)
    step = uv[(np.arange(n) + 1) % n] - uv
    # a seam or pole put wrong is a jump of a good share of the domain; edges meeting within
    # the file's tolerance leave far less
    tol_uv = 1e-3 * topo.period
    nxt = (np.arange(n) + 1) % n
    # where trims meet (and where the loop closes), the end of one is the start of the next
    # (along a pole, if singular)
    join = (owner[nxt] != owner) | (np.arange(n) == n - 1)
    # within a trim, a step of half a period is a sample put on the wrong side of a seam
    jump = ~join & np.any((np.abs(step) > topo.period / 2) & ~(free & free[nxt]), axis=1)
    if jump.any():
        out.append((LoopProblem.SEAM_JUMP, f"in trim {int(owner[np.argmax(jump)])}"))
    for j in np.nonzero(join)[0] if n > 1 else ():
        k = (j + 1) % n
        along_pole = free[j] & free[k]
        gap = np.abs(step[j]) * ~along_pole
        if np.any(gap > tol_uv):
            out.append((LoopProblem.GAP, f"between trims {int(owner[j])} and {int(owner[k])} "
                                         f"(du, dv = {step[j, 0]:.3g}, {step[j, 1]:.3g})"))
    return out


def _shape_failed(res: RebuiltLoop):
    """Whether a rebuilt loop is open, crosses itself or jumps a seam (not merely its orientation)."""
    shape = (LoopProblem.GAP, LoopProblem.SEAM_JUMP, LoopProblem.CROSSING, LoopProblem.DEGENERATE)
    return any(p in shape for p, _ in res.problems)




def check_loop(uv, outer: bool, topo: Topology | None = None):
    """Failed checks of a closed (u, v) polygon: degenerate, self-crossing, wrongly oriented."""
    if len(uv) < 3:
        return [(LoopProblem.DEGENERATE, f"{len(uv)} point(s)")]
    out = []
    if not shapely.LinearRing(uv).is_simple:
        out.append((LoopProblem.CROSSING, ""))
    area = shoelace_area(uv)
    scale = 1.0 if topo is None else float(np.prod(topo.period))
    if abs(area) <= 1e-12 * scale:
        out.append((LoopProblem.DEGENERATE, "zero area"))
    elif (area > 0) != outer:
        out.append((LoopProblem.ORIENTATION, "clockwise" if outer else "counter-clockwise"))
    return out


def covers_domain(uv, topo: Topology):
    """Whether a polygon is the whole domain (its area, and every side reached)."""
    if len(uv) < 3:
        return False
    area = abs(shoelace_area(uv))
    full = float(np.prod(topo.period))
    tol = 1e-6 * topo.period
    reach = (uv.min(axis=0) <= topo.domain[:, 0] + tol) & (uv.max(axis=0) >= topo.domain[:, 1] - tol)
    return bool(reach.all() and abs(area - full) < 1e-6 * full)


# -- the render mesh as an independent check ---------------------------------------------------
def mesh_triangles(mesh):
    """(t, 3, 3) float64 triangles of a rhino3dm mesh (quads split in two); None without faces."""
    nv, nf = len(mesh.Vertices), mesh.Faces.Count
    if not nv or not nf:
        return None
    v = np.array([(p.X, p.Y, p.Z) for p in (mesh.Vertices[i] for i in range(nv))], dtype=float)
    f = np.array([tuple(mesh.Faces[i]) for i in range(nf)], dtype=np.int64)
    tris = np.concatenate([f[:, [0, 1, 2]], f[f[:, 2] != f[:, 3]][:, [0, 2, 3]]])
    return v[tris]


def _triangle_samples(tris, budget=MESH_SAMPLES):
    """Points spread evenly over triangles (the centroids of each one's k x k sub-triangles),
    with the area each stands for.

    Every sample lies inside its triangle, off its edges and corners, so its foot on the
    surface has one (u, v) even beside a seam, and lies inside the face's trims where the
    triangle does.

    Returns
    -------
    points : (m, 3) float64
    weight : (m,) float64
    """
    k = int(np.clip(np.sqrt(budget / max(len(tris), 1)), 1, 4))
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    up = (i + j <= k - 1).ravel()
    down = (i + j <= k - 2).ravel()
    a = np.r_[(i.ravel()[up] + 1 / 3), (i.ravel()[down] + 2 / 3)] / k
    b = np.r_[(j.ravel()[up] + 1 / 3), (j.ravel()[down] + 2 / 3)] / k
    e1, e2 = tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    pts = tris[:, None, 0] + a[None, :, None] * e1[:, None] + b[None, :, None] * e2[:, None]
    area = 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)
    return pts.reshape(-1, 3), np.repeat(area / len(a), len(a))


def region_area(surf: Surface, region, n=AREA_NODES):
    """3-D area of a surface over a (u, v) region.

    The domain is cut into n x n cells, each clipped to the region (shapely); each piece's
    area times the area element at its centroid.
    """
    (u0, u1), (v0, v1) = surf.domain
    eu, ev = np.linspace(u0, u1, n + 1), np.linspace(v0, v1, n + 1)
    iu, iv = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    iu, iv = iu.ravel(), iv.ravel()
    pieces = shapely.intersection(shapely.box(eu[iu], ev[iv], eu[iu + 1], ev[iv + 1]), region)
    area = shapely.area(pieces)
    keep = area > 0
    if not keep.any():
        return 0.0
    c = shapely.get_coordinates(shapely.centroid(pieces[keep]))
    _, su, sv = surf.derivatives(c[:, 0], c[:, 1])
    return float((np.linalg.norm(np.cross(su, sv), axis=1) * area[keep]).sum())


def mesh_problem(face, surf: Surface, loops):
    """Where the face's render mesh and the rebuilt region disagree: (LoopProblem.MESH, detail)
    or None (also where the file stores no mesh).

    Two independent checks: the areas (the mesh's triangles against the region's integral) and
    the coverage (the share of the mesh's area whose feet on the surface lie outside the region).
    """
    import rhino3dm as r

    from .trims import trim_region

    try:
        mesh = face.GetMesh(r.MeshType.Any)
    except Exception:  # some faces raise instead of returning None
        mesh = None
    tris = None if mesh is None else mesh_triangles(mesh)
    if tris is None:
        return None
    ref = 0.5 * float(np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1).sum())
    if ref <= 0:
        return None
    (u0, u1), (v0, v1) = surf.domain
    whole = shapely.box(u0, v0, u1, v1)
    region = trim_region(Surface(surf.degree, surf.knots_u, surf.knots_v, surf.control, surf.weights,
                                 tuple(loops))) if loops else whole
    got = region_area(surf, region)
    if abs(got - ref) > MESH_AREA_TOLERANCE * ref:
        return LoopProblem.MESH, f"area {got:.4g} against the mesh's {ref:.4g}"
    pts, weight = _triangle_samples(tris)
    u, v, _ = project_points(surf, pts)
    out = float(weight[~shapely.contains_xy(region, u, v)].sum() / weight.sum())
    if out > MESH_AREA_TOLERANCE:
        return LoopProblem.MESH, f"{100 * out:.0f}% of the mesh lies outside the rebuilt region"
    return None


# -- faces ------------------------------------------------------------------------------------
def face_loops(brep, face, surf: Surface, tol: float):
    """The trim loops of a Brep face in ``surf``'s (u, v), and notes on the loops that failed.

    Returns
    -------
    loops : list of (k, 2) float64
        Outer first (none where it is the whole domain), then holes.
    notes : list of str
    """
    import rhino3dm as r

    topo = surface_topology(surf, tol)
    if face.OuterLoop is None:
        return [], ["no outer loop; sampled untrimmed"]
    inner = [lp for lp in face.Loops if lp.LoopType == r.BrepLoopType.Inner]
    outer_uv, holes, notes = None, [], []
    for k, lp in enumerate([face.OuterLoop] + inner):
        is_outer = k == 0
        trims = sample_trims(brep, lp)
        res = rebuild_loop(surf, topo, trims, is_outer)
        if _shape_failed(res):
            # a loop written the wrong way round puts its seam trims on the wrong sides: rebuilt
            # the other way, it closes (and is reported as wrongly oriented)
            other = rebuild_loop(surf, topo, trims, is_outer, face_left=False)
            if not _shape_failed(other):
                res = other
        uv = res.uv
        if not res.ok:
            what = "outer loop" if is_outer else f"inner loop {k}"
            notes.append(f"{what} " + "; ".join(f"{p.value}{' ' + d if d else ''}" for p, d in res.problems))
        if len(uv) < 3:
            if is_outer:
                notes[-1] += "; sampled untrimmed"
            continue  # nothing to bound: the note says so
        if any(p is LoopProblem.ORIENTATION for p, _ in res.problems):
            uv = uv[::-1]  # a loop the wrong way round bounds the same region
        if not is_outer:
            holes.append(uv)
        elif not covers_domain(uv, topo):
            outer_uv = uv
    if outer_uv is None and holes:
        # holes in an untrimmed face (or one whose outer loop could not be rebuilt: the whole
        # face then, more material than the truth rather than a hole in the solid)
        (u0, u1), (v0, v1) = topo.domain
        outer_uv = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]])
    loops = [outer_uv] + holes if outer_uv is not None else []
    mesh = mesh_problem(face, surf, loops)
    if mesh is not None:
        notes.append(f"trimmed region {mesh[0].value}: {mesh[1]}")
    return loops, notes


def _faces(geometry):
    """(brep, face) pairs of a geometry object, or a bare NURBS surface."""
    import rhino3dm as r

    if isinstance(geometry, r.Extrusion):
        geometry = geometry.ToBrep(True)
    if isinstance(geometry, r.Brep):
        return [(geometry, geometry.Faces[i]) for i in range(len(geometry.Faces))]
    if isinstance(geometry, r.Surface):
        return [(None, geometry)]
    return []


def _tolerance(f):
    """The file's absolute tolerance (edges lie this close to their faces), or 1e-3 units."""
    try:
        tol = float(f.Settings.ModelAbsoluteTolerance)
    except Exception:  # older files without settings
        tol = 0.0
    return tol if np.isfinite(tol) and tol > 0 else 1e-3


def read_3dm(path: Path) -> Model:
    r = require("rhino3dm", "rhino")
    f = r.File3dm.Read(str(path))
    if f is None:
        raise ModelError(f"{path}: not a readable .3dm file")
    unit = _UNIT_NAMES.get(str(f.Settings.ModelUnitSystem).split(".")[-1])
    if unit is None:
        raise ModelError(f"{path}: unit system {f.Settings.ModelUnitSystem} is not supported; give --units")
    tol = _tolerance(f)
    surfaces, skipped, trim_notes = [], [], []
    for k, obj in enumerate(f.Objects):
        for brep, face in _faces(obj.Geometry):
            name = f"object {k} face {len(surfaces)}"
            try:
                ns = face.ToNurbsSurface()
                if ns is None:
                    raise ValueError("no NURBS form")
                surf = nurbs_to_surface(ns, name)
            except Exception as exc:  # rhino3dm raises assorted errors on bad geometry
                skipped.append(f"{name} ({exc})")
                continue
            loops = []
            if brep is not None:
                try:
                    loops, notes = face_loops(brep, face, surf, tol)
                except Exception as exc:  # rhino3dm raises assorted errors on bad geometry
                    loops, notes = [], [f"trim loops could not be rebuilt ({exc}); sampled untrimmed"]
                trim_notes += [f"{name}: {n}" for n in notes]
            surfaces.append(Surface(surf.degree, surf.knots_u, surf.knots_v, surf.control, surf.weights,
                                    trims=tuple(loops), name=name,
                                    body=k if brep is not None and brep.IsSolid else -1))
    notes = []
    if skipped:
        notes.append(f"{path}: skipped {len(skipped)} face(s): {', '.join(skipped[:10])}")
    if trim_notes:
        more = f" (and {len(trim_notes) - 10} more)" if len(trim_notes) > 10 else ""
        notes.append(f"{path}: {len(trim_notes)} trim loop problem(s): "
                     + "; ".join(trim_notes[:10]) + more)
    if not surfaces:
        raise ModelError(f"{path}: no surfaces (Breps, NURBS surfaces or extrusions) in the file")
    return Model(surfaces, source=str(path), notes=tuple(notes), units=unit)
