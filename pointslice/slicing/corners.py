"""Corners from the faces: what the surfaces say where the cells are too coarse.

A corner of the chain is a crease where two faces meet, and the fit makes it sharp: the
intersection of the lines through the samples on either side. Three kinds of corner are
smaller than a cell, or gentler than the fit's corner angle, and each is settled by the
points of the faces themselves (their surface ids), never by the grid:

- **Fillets** (:func:`round_fillets`). A third face rounds the crease off with a radius that
  is often under a cell (a 0.05 mm fillet at eps 0.05 mm), so no sample lies on it, or one
  does whose neighbourhood mixes it with the sides; the sharp corner then stands off the
  fillet by r (1 / sin(phi) - 1), 0.4 r at a right angle. At a corner whose 3 x 3
  neighbourhood holds a surface that crosses the plane there and in none of the cells on
  either side, that surface's points near the plane, moved onto it within their cell's plane
  of them, give its trace; a circle tangent to both sides through them replaces the
  corner's samples, its ends kept as corners.
- **Steps** (:func:`square_steps`). Two parallel sides a fraction of a cell apart (a shoulder
  on a wall) come out of the fit as an S; the samples between are replaced by the step's two
  feet, kept as corners. This one needs the faces only where no sample lies on the riser.
- **Obtuse creases** (:func:`mark_creases`). A turn of 20 to 40 degrees where the faces on
  either side differ is a crease, kept as a corner.

Where the surfaces are not told apart (a mesh or a point cloud: all its points share one
id), under ``--refine none``, where nothing is found, or where the construction does not fit,
the chain is left as it was. Positions are in grid units (cells).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..fitting.codes import Mark
from ..planar import line_crossing, line_through, lines_through
from ..tol import tol
from .cells import LayerCells
from .refine import ABOVE, COUNT, MIN_POINTS, MIN_SLOPE

SIDE = tol.corners.side
MAX_RADIUS = tol.corners.max_radius
MIN_RADIUS = tol.corners.min_radius
MAX_RESIDUAL = tol.corners.max_residual
NEAR = tol.corners.near
ARC_STEP = tol.corners.arc_step


def _crossing_surfaces(rows, start, surface, acc):
    """Surfaces with points above and below the plane in the cells ``rows`` (-1: no cell)."""
    out = set()
    for i in rows:
        if i < 0:
            continue
        for p in range(start[i], start[i + 1]):
            if 0 < acc[p, ABOVE] < acc[p, COUNT]:
                out.add(int(surface[p]))
    return out


def _plane_normal(p):
    centre = p.mean(axis=0)
    _, vec = np.linalg.eigh(np.cov((p - centre).T))
    return vec[:, 0]


def _onto_plane(p, normal):
    """Points within NEAR of the slicing plane, moved onto it within the plane of ``normal``."""
    slope2 = normal[0] ** 2 + normal[1] ** 2
    if slope2 < MIN_SLOPE**2:
        return np.zeros((0, 2))
    near = np.abs(p[:, 2]) <= NEAR
    return p[near, :2] + (normal[2] * p[near, 2] / slope2)[:, None] * normal[:2]


def _trace_points(rows, third, cell_points):
    """The points of the surfaces ``third`` in the cells ``rows`` that lie within NEAR of the
    slicing plane, each moved onto it within its cell's plane of them (on the trace wherever
    the surface is flat over a cell, however steep); in a cell with too few for a plane, the
    plane of all of them in ``rows``.

    Returns
    -------
    (k, 2) float64
    """
    rows = rows[rows >= 0]
    g, h, sid = cell_points(rows)
    mine = np.isin(sid, list(third))
    if mine.sum() < 3:
        return np.zeros((0, 2))
    whole = _plane_normal(np.c_[g[mine], h[mine]])
    out = []
    for i in rows:
        g, h, sid = cell_points(np.array([i]))
        m = np.isin(sid, list(third))
        if not m.any():
            continue
        p = np.c_[g[m], h[m]]
        out.append(_onto_plane(p, _plane_normal(p) if len(p) >= MIN_POINTS else whole))
    return np.vstack(out)




def _third_points(c, before, after, cell_xy, lookup, pairs, cell_points):
    """Trace points (:func:`_trace_points`) of the surfaces that cross the plane in the 3 x 3
    cells around sample ``c`` but in none of the cells of the samples ``before`` and
    ``after``, over its 5 x 5 cells; None where there are none."""
    start, surface, acc = pairs
    a = _crossing_surfaces(lookup(cell_xy[before]), start, surface, acc)
    b = _crossing_surfaces(lookup(cell_xy[after]), start, surface, acc)
    if not a or not b:
        return None
    box = cell_xy[c] + np.array([(dx, dy) for dy in range(-2, 3) for dx in range(-2, 3)])
    rows = lookup(box)
    inner = (np.abs(box - cell_xy[c]) <= 1).all(axis=1)
    third = _crossing_surfaces(rows[inner], start, surface, acc) - a - b
    if not third:
        return None
    pts = _trace_points(rows, third, cell_points)
    return pts if len(pts) else None


def _fillet(xy, c, cell_xy, lookup, pairs, cell_points, closed):
    """The arc replacing corner ``c``: (first, last, arc points), or None."""
    n = len(xy)
    lo, hi = SIDE
    before = np.arange(c - hi, c - lo + 1)
    after = np.arange(c + lo, c + hi + 1)
    if closed:
        before, after = before % n, after % n
    elif before[0] < 0 or after[-1] >= n:
        return None
    pts = _third_points(c, before, after, cell_xy, lookup, pairs, cell_points)
    if pts is None or len(pts) < MIN_POINTS:
        return None
    (p1, d1, r1), (p2, d2, r2) = lines_through(xy[np.stack((before, after))])
    if max(r1, r2) > 0.1:
        return None
    hit = line_crossing(p1, d1, p2, d2, 0.2)
    if hit is None:
        return None
    x = hit[0]
    u1 = d1 if np.dot(xy[before].mean(axis=0) - x, d1) > 0 else -d1
    u2 = d2 if np.dot(xy[after].mean(axis=0) - x, d2) > 0 else -d2
    half = 0.5 * np.arccos(np.clip(np.dot(u1, u2), -1, 1))
    bis = (u1 + u2) / np.linalg.norm(u1 + u2)
    # the circle tangent to both sides: centre on the bisector, r / sin(half) from the apex
    r = np.linspace(MIN_RADIUS, MAX_RADIUS, tol.corners.fillet_radii)
    centres = x + (r / np.sin(half))[:, None] * bis
    off = np.linalg.norm(pts[None, :, :] - centres[:, None, :], axis=2) - r[:, None]
    cost = (off**2).mean(axis=1)
    k = int(np.argmin(cost))
    if k == 0 or np.sqrt(cost[k]) > MAX_RESIDUAL:
        return None
    r, centre = r[k], centres[k]
    reach = r / np.tan(half)  # apex to the tangent points
    # the samples in the corner, short of both tangent points, make way for the arc
    def inside(j):
        return np.dot(xy[j] - x, u1) < reach + 0.25 and np.dot(xy[j] - x, u2) < reach + 0.25

    first = last = c
    while first > c - lo and inside((first - 1) % n):
        first -= 1
    while last < c + lo and inside((last + 1) % n):
        last += 1
    t1, t2 = x + reach * u1, x + reach * u2
    a1, a2 = np.arctan2(*(t1 - centre)[::-1]), np.arctan2(*(t2 - centre)[::-1])
    sweep = (a2 - a1 + np.pi) % (2 * np.pi) - np.pi
    count = max(int(np.ceil(abs(sweep) * r / ARC_STEP)), 2)
    ang = a1 + sweep * np.linspace(0, 1, count + 1)
    arc = centre + r * np.column_stack([np.cos(ang), np.sin(ang)])
    return first, last, arc


def round_fillets(xy, chain, closed, corners, cells: LayerCells, pairs, cell_points):
    """Replace the samples at corners that a fillet rounds off by the fillet's arc.

    Parameters
    ----------
    xy : (n, 2) float64
        Refined samples, cells.
    chain : (n, 2) int64
        Their cells.
    closed : bool
    corners : (c,) int64
        Indices of the chain's corners.
    cells : LayerCells
    pairs : tuple
        :func:`pointslice.slicing.refine.surface_moments` of the layer.
    cell_points : callable
        ``cell_points(rows)``: the points of those cells (indices into ``cells.keys``) as
        ((k, 2) float64 grid positions, (k,) float64 heights over the plane in cells,
        (k,) int64 surfaces).

    Returns
    -------
    xy : (n', 2) float64
    chain : (n', 2) int64
    marks : (n',) int8
        :class:`~pointslice.fitting.codes.Mark`: ARC on an arc, FIXED at its ends (the
        tangent points), NONE elsewhere.
    """
    n = len(xy)
    lookup = cells.rows
    found = []
    for c in corners:
        hit = _fillet(xy, int(c), chain, lookup, pairs, cell_points, closed)
        if hit is not None:
            found.append(hit)
    if not found:
        return xy, chain, np.zeros(n, np.int8)
    taken = np.zeros(n, bool)
    for first, last, _ in found:
        taken[np.arange(first, last + 1) % n] = True
    if taken.all():
        return xy, chain, np.zeros(n, np.int8)
    runs = [(first % n, np.arange(first, last + 1) % n, arc, np.r_[Mark.FIXED, np.full(len(arc) - 2, Mark.ARC), Mark.FIXED])
            for first, last, arc in found]
    # a closed chain is walked from a sample outside every replaced run
    return splice(xy, chain, np.zeros(n, np.int8), runs, int(np.argmin(taken)) if closed else 0)


def splice(xy, chain, marks, runs, start=0):
    """The chain with runs of samples replaced.

    ``runs``: (where, replaced, points, their marks): the points go in before sample
    ``where`` (in its cell), and the samples ``replaced`` (which may include ``where``, or
    be empty) go. A closed chain is walked from sample ``start``.
    """
    n = len(xy)
    if n == 0:
        return _splice_loop(xy, chain, marks, runs, start)
    xy, chain, marks = np.asarray(xy), np.asarray(chain), np.asarray(marks)
    # each output row's place: 2 * (walk position of its sample) + 1 for the sample itself, and
    # the same position times 2 for the points put in before it, in the order of ``runs``
    pos = (np.arange(n) - start) % n
    keep = np.ones(n, bool)
    ins_at, ins_xy, ins_marks = [], [], []
    for w, rep, pts, m in runs:
        rep = np.asarray(rep, np.int64).ravel()
        keep[rep[(rep >= 0) & (rep < n)]] = False
        w = int(w)
        pts = np.asarray(pts)
        if 0 <= w < n and len(pts):
            ins_at.append(np.full(len(pts), w, np.int64))
            ins_xy.append(pts.reshape(len(pts), -1))
            ins_marks.append(np.asarray(m).ravel())
    kept = np.nonzero(keep)[0]
    at = np.concatenate([kept] + ins_at)
    place = np.concatenate([2 * pos[kept] + 1] + [2 * pos[a] for a in ins_at])
    if not len(at):
        return np.array([]), np.array([]), np.array([], np.int8)
    order = np.argsort(place, kind="stable")
    out_xy = np.concatenate([xy[kept]] + ins_xy)[order]
    out_marks = np.concatenate([marks[kept]] + ins_marks)[order].astype(np.int8)
    return out_xy, chain[at[order]], out_marks


def _splice_loop(xy, chain, marks, runs, start=0):
    """:func:`splice` written as a loop (for the empty chain, and as the tests' reference)."""
    n = len(xy)
    at = {}
    for w, _, pts, m in runs:
        got = at.setdefault(int(w), ([], []))
        got[0].extend(pts)
        got[1].extend(m)
    skip = {int(j) for _, rep, _, _ in runs for j in rep}
    out_xy, out_chain, out_marks = [], [], []
    for k in range(n):
        i = (start + k) % n
        if i in at:
            pts, m = at[i]
            out_xy.extend(pts)
            out_chain.extend([chain[i]] * len(pts))
            out_marks.extend(m)
        if i not in skip:
            out_xy.append(xy[i])
            out_chain.append(chain[i])
            out_marks.append(marks[i])
    return np.array(out_xy), np.array(out_chain), np.array(out_marks, np.int8)


STEP_OFFSET = tol.corners.step_offset
STEP_TURN = tol.corners.step_turn


def square_steps(xy, chain, closed, marks=None, cells: LayerCells | None = None, pairs=None, cell_points=None):
    """Square off steps narrower than a cell.

    Where two faces meet a third at right angles a fraction of a cell apart (a shoulder on a
    wall), the chain runs along one side, crosses on one or two samples and runs on along a
    parallel side; the fit rounds that into an S. Where the samples before and after lie on
    two parallel lines 0.2 to 1.5 cells apart and the ones between on neither, these are
    replaced by the two feet of the step (across the sides, through their mean), kept as
    corners; where none lies between, the step's face (a surface crossing there and in
    neither side's cells) gives the point the feet go through.

    Parameters
    ----------
    xy : (n, 2) float64
        Refined samples, cells.
    chain : (n, 2) int64
    closed : bool
    marks : (n,) int8, optional
        From :func:`round_fillets`: samples already placed are left alone.
    cells, pairs, cell_points : optional
        As for :func:`round_fillets`, but ``pairs`` a callable returning them (wanted only
        where no sample lies on a step: there the trace points of the step's own face place
        it; without them such a step is left alone).

    Returns
    -------
    xy, chain, marks
        As for :func:`round_fillets`; the feet are marked 2.
    """
    n = len(xy)
    marks = np.zeros(n, np.int8) if marks is None else marks
    lo, hi = SIDE
    if n < 4 * hi:
        return xy, chain, marks
    candidates = _step_candidates(np.ascontiguousarray(xy, np.float64), np.ascontiguousarray(marks, np.int8),
                                  bool(closed), hi, np.cos(np.radians(STEP_TURN)))
    locate = riser = None
    if pairs is not None:

        def riser(c, before, after):
            return _third_points(c, before, after, chain, cells.rows, pairs(), cell_points)

        def locate(c, before, after):
            pts = riser(c, before, after)
            return None if pts is None else pts.mean(axis=0)

    found = {}
    last = -(10 * n)
    for c in candidates:
        if c - last <= hi:
            continue
        hit = _step(xy, int(c), n, locate)
        if hit is None and riser is not None:
            hit = _notch(xy, int(c), n, riser)
        if hit is not None:
            found[hit[0]] = hit
            last = c
    if not found:
        return xy, chain, marks
    return splice(xy, chain, marks, [(w, rep % n, feet, [Mark.FIXED, Mark.FIXED]) for w, rep, feet in found.values()])


@njit(cache=True)
def _step_candidates(xy, marks, closed, hi, cos_turn):
    """The samples where the chain turns by more than STEP_TURN (cosine under ``cos_turn``
    between the chords in and out; not within ``hi + 1`` of an open end) with no mark within
    ``hi`` either side (cyclically): one pass for what took a dozen whole-chain arrays."""
    n = len(xy)
    out = np.empty(n, np.int64)
    found = 0
    for i in range(n):
        if not closed and (i < hi + 1 or i >= n - hi - 1):
            continue
        p, q = (i - 1) % n, (i + 1) % n
        ax, ay = xy[i, 0] - xy[p, 0], xy[i, 1] - xy[p, 1]
        bx, by = xy[q, 0] - xy[i, 0], xy[q, 1] - xy[i, 1]
        cos = (ax * bx + ay * by) / max(np.sqrt(ax * ax + ay * ay) * np.sqrt(bx * bx + by * by), 1e-300)
        if not cos < cos_turn:
            continue
        busy = False
        for j in range(i - hi, i + hi + 1):
            if marks[j % n] != 0:
                busy = True
                break
        if not busy:
            out[found] = i
            found += 1
    return out[:found]


def _step(xy, c, n, locate=None):
    """(index where the feet go, indices of the samples they replace, the two feet), or None."""
    lo, hi = SIDE
    before, after = np.arange(c - hi, c - lo + 1) % n, np.arange(c + lo, c + hi + 1) % n
    (p1, d1, r1), (p2, d2, r2) = lines_through(xy[np.stack((before, after))])
    if max(r1, r2) > 0.1 or abs(d1[0] * d2[1] - d1[1] * d2[0]) > 0.1:
        return None
    # a step runs on the way it came; a chain turning back (the tip of a wedge thinner than a
    # cell, whose sides are parallel too) is no step
    if np.dot(xy[before[-1]] - xy[before[0]], xy[after[-1]] - xy[after[0]]) < 0:
        return None
    if np.dot(d1, xy[after].mean(axis=0) - xy[before].mean(axis=0)) < 0:
        d1 = -d1
    normal = np.array([-d1[1], d1[0]])
    offset = abs(np.dot(p2 - p1, normal))
    if not STEP_OFFSET[0] <= offset <= STEP_OFFSET[1]:
        return None
    near = np.arange(c - lo + 1, c + lo) % n
    off_a = np.abs((xy[near] - p1) @ normal)
    off_b = np.abs((xy[near] - p2) @ normal)
    on_a, on_b = off_a < 0.2 * offset, off_b < 0.2 * offset
    between = near[~on_a & ~on_b]
    # the samples near the step: on side A, then on the step, then on side B, in that order
    order = np.where(on_a, 0, np.where(on_b, 2, 1))
    if np.any(np.diff(order) < 0) or (on_a & on_b).any():
        return None
    if len(between):
        m = xy[between].mean(axis=0)
        where = int(between[0])
    else:
        m = None if locate is None else locate(c, before, after)
        if m is None:
            return None
        where = int(near[np.argmax(order == 2)])
    feet = [m - np.dot(m - p1, normal) * normal, m - np.dot(m - p2, normal) * normal]
    t = (xy[near] - feet[0]) @ d1
    if np.any(t[order == 0] > 0.25) or np.any(t[order == 2] < -0.25):
        return None
    return where, between, feet


def _notch(xy, c, n, riser):
    """A step whose two sides are not parallel (a notch in a wall: soapbox.stp z 7.15, a riser
    of 1.4 cells across the end of a face 13 degrees off the wall's line), from its riser:
    the line through the trace of the face crossing there and on neither side
    (:func:`_third_points`), straight and across both sides; the feet where it meets them.
    (index where the feet go, indices of the samples they replace, the two feet), or None."""
    lo, hi = SIDE
    before, after = np.arange(c - hi, c - lo + 1) % n, np.arange(c + lo, c + hi + 1) % n
    (p1, d1, r1), (p2, d2, r2) = lines_through(xy[np.stack((before, after))])
    if max(r1, r2) > NOTCH_SIDE_RMS:
        return None
    pts = riser(c, before, after)
    if pts is None or len(pts) < 3:
        return None
    pr, dr, rr = line_through(pts)
    if rr > 0.1 or np.ptp((pts - pr) @ dr) < 0.5:
        return None
    a, b = line_crossing(p1, d1, pr, dr, 0.5), line_crossing(pr, dr, p2, d2, 0.5)
    if a is None or b is None:
        return None
    feet = [a[0], b[0]]
    rise = np.linalg.norm(feet[1] - feet[0])
    if not STEP_OFFSET[0] <= rise <= NOTCH_RISE or max(np.linalg.norm(f - xy[c]) for f in feet) > NOTCH_REACH:
        return None
    near = np.arange(c - lo + 1, c + lo) % n
    # the feet in the chain's order: the first on the side before, each past its side's samples
    if np.dot(xy[before[-1]] - xy[before[0]], feet[0] - xy[before[-1]]) < 0:
        return None
    if np.dot(xy[after[-1]] - xy[after[0]], xy[after[0]] - feet[1]) < 0:
        return None
    return int(near[0]), near, feet


#: cells: a notch's sides may lie this far off their lines (rms), its riser be this long, and
#: its feet lie this far from the sample where the chain turns
NOTCH_SIDE_RMS, NOTCH_RISE, NOTCH_REACH = 0.15, 3.0, 2.5

CREASE_ANGLE = tol.corners.crease_angle
#: a turn whose sides meet at less than this (degrees) is a tangent junction, no crease
TANGENT_ANGLE = 0.5 * tol.corners.crease_angle


def _meeting_angle(line_side, curve_side):
    """Degrees between the line through ``line_side`` and the parabola through ``curve_side``
    (in the line's frame) where the parabola reaches the line (None where it does not)."""
    p, d, _ = line_through(line_side)
    rel = curve_side - p
    t, s = rel @ d, rel @ np.array([-d[1], d[0]])
    if np.ptp(t) <= 0:
        return None
    c2, c1, c0 = np.polyfit(t, s, 2)
    roots = np.roots([c2, c1, c0]) if abs(c2) > 0 else np.array([-c0 / c1]) if c1 else np.array([])
    roots = roots[np.isreal(roots)].real
    if not len(roots):
        # a parabola that only touches the line (a tangent arc: a double root, lost to
        # rounding, or just missed) meets it at its vertex, at no angle, if that is near the line
        spacing = np.median(np.linalg.norm(np.diff(curve_side, axis=0), axis=1))
        vertex = -c1 / (2 * c2) if c2 else 0.0
        return 0.0 if c2 and abs(np.polyval([c2, c1, c0], vertex)) <= 0.1 * spacing else None
    t0 = roots[np.argmin(np.abs(roots - t.mean()))]
    return float(np.degrees(np.arctan(abs(2 * c2 * t0 + c1))))


def _tangent(before, after):
    """Whether the two sides of a turn meet tangentially: a line running into a tight arc
    (a face's trace that bends right where it starts, bearing.iges z 10.45) turns over the
    window as a crease does, but the arc leaves the line's direction where they meet."""
    angles = [a for a in (_meeting_angle(before, after), _meeting_angle(after, before)) if a is not None]
    return bool(angles) and min(angles) < TANGENT_ANGLE


CREASE_BEND = tol.corners.crease_bend


def mark_creases(xy, chain, closed, marks, cells: LayerCells, pairs, corner_angle):
    """Mark (CREASE) the turns sharper than CREASE_ANGLE, but not ``corner_angle``, where the
    samples on either side lie on different faces: a crease at an obtuse angle, which the fit
    would otherwise round off. Where faces meet tangentially the chain does not turn.
    ``pairs`` is a callable, as for :func:`square_steps`.

    Returns
    -------
    (n,) int8
    """
    from ..fitting.bspline import find_corners

    n = len(xy)
    # a crease of 20 to 40 degrees is only 0.06 to 0.13 of the spacing off a circle
    hits, turn = find_corners(xy, closed, CREASE_ANGLE, bend_residual=CREASE_BEND, turns=True)
    hits = hits[turn < corner_angle]  # sharper ones are the fit's own corners
    if not len(hits):
        return marks
    marks = np.zeros(n, np.int8) if marks is None else marks.copy()
    start, surface, acc = pairs()
    lo, hi = SIDE
    for c in hits:
        near = np.arange(c - hi, c + hi + 1) % n
        if np.any(marks[near] != Mark.NONE):
            continue
        before, after = np.arange(c - hi, c - lo + 1), np.arange(c + lo, c + hi + 1)
        if closed:
            before, after = before % n, after % n
        elif before[0] < 0 or after[-1] >= n:
            continue
        sides = [_crossing_surfaces(cells.rows(chain[idx]), start, surface, acc) for idx in (before, after)]
        if sides[0] and sides[1] and not sides[0] & sides[1] and not _tangent(xy[before], xy[after]):
            marks[c] = Mark.CREASE
    return marks


def warm_up():
    """Compile (or load from numba's cache) this module's kernel, as :func:`square_steps` calls it."""
    _step_candidates(np.zeros((4 * SIDE[1], 2)), np.zeros(4 * SIDE[1], np.int8), True, SIDE[1], 0.5)
