"""Repairs of a chain's boundary samples before the fit: zero-width spikes cut off, and short
runs of samples the plane fits refused dropped (bridged at a crease by its corner)."""

from __future__ import annotations

import numpy as np

from ..planar import cyclic_runs, line_crossing, line_through, shoelace_area
from ..tol import tol
from .cells import BLACK, LayerCells
from .corners import splice

MAX_DROPPED_RUN = tol.layer.max_dropped_run
FOLD_RADIUS = tol.layer.fold_radius
SPIKE_WIDTH = tol.layer.spike_width
SPIKE_APART = tol.layer.spike_apart


def short_runs(mask, closed, longest):
    """Elements of ``mask`` in runs of at most ``longest`` consecutive True values."""
    n = len(mask)
    if not mask.any() or mask.all():
        return np.zeros(n, bool)
    # rotate a closed chain to start on a False so that no run wraps around
    shift = int(np.argmin(mask)) if closed else 0
    m = np.roll(mask, -shift)
    edges = np.diff(np.r_[0, m.astype(np.int8), 0])
    starts = np.nonzero(edges == 1)[0]
    ends = np.nonzero(edges == -1)[0]
    out = np.zeros(n, bool)
    for a, b in zip(starts, ends):
        if b - a <= longest:
            out[a:b] = True
    return np.roll(out, shift)


def spikes(xy, closed, min_sep=6):
    """Mask of samples on zero-width spikes of a chain: a dangling sheet (a fin outside the
    solid) traced out along one side and back along the other, the two passes refined onto
    the same surface. Cutting the spike leaves the solid's own contour.

    A stretch between two samples within FOLD_RADIUS of each other (more than ``min_sep``
    samples apart along the chain) is a spike when it encloses next to no area: where two
    bodies touch the chain also passes a point twice, but with a body on each side.
    """
    from scipy.spatial import cKDTree

    n = len(xy)
    pairs = cKDTree(xy).query_pairs(FOLD_RADIUS, output_type="ndarray")
    drop = np.zeros(n, bool)
    if not len(pairs):
        return drop
    i, j = pairs.min(axis=1), pairs.max(axis=1)
    sep = j - i
    if closed:
        # the shorter way round is the spike's side
        wrap = sep > n - sep
        i = np.where(wrap, j, i)
        sep = np.where(wrap, n - sep, sep)
    ok = sep > min_sep
    # widest folds first: one stretch per spike, from its base
    for a, m in sorted(zip(i[ok], sep[ok]), key=lambda t: -t[1]):
        idx = np.arange(a, a + m + 1) % n
        if drop[idx].all():
            continue
        if abs(shoelace_area(xy[idx])) <= SPIKE_WIDTH * m:
            drop[idx] = True  # the base pair too: both lie on the sheet, off the solid
    return drop


def is_black(cells: LayerCells, x, margin=0.1):
    """Whether a BLACK cell holds the point ``x`` (grid units), or lies within ``margin`` of it."""
    corners = np.floor(x + np.array([[-margin, -margin], [margin, -margin], [-margin, margin], [margin, margin]]))
    found = cells.rows(corners)
    return bool(np.any((found >= 0) & (cells.colour[np.maximum(found, 0)] == BLACK)))


#: samples either side of a dropped run fitted as parabolas, where that many are refined
CURVED_SIDE = 6
#: cells: a crossing this close to a BLACK cell is a crease's (an acute tip's last cell holds
#: too few points above the plane to be BLACK: screw.step's top layer)
TIP_MARGIN = 0.6


def curves_cross(before, after, x, iterations=8):
    """Where the parabolas through the samples ``before`` and ``after`` a run cross, found by
    Newton steps from the crossing ``x`` of their lines; ``x`` where the steps fail."""
    fits = [_side_parabola(pts) for pts in (before, after)]
    s = np.array([(x - c) @ d for c, d, _, _ in fits])
    for _ in range(iterations):
        (a0, j0), (a1, j1) = (_on_parabola(fit, si) for fit, si in zip(fits, s.tolist()))
        mat = np.array([[j0[0], -j1[0]], [j0[1], -j1[1]]])
        if abs(np.linalg.det(mat)) < 0.2:
            return x
        step = np.linalg.solve(mat, np.array([a1[0] - a0[0], a1[1] - a0[1]]))
        s = s + step
        if np.abs(step).max() < 1e-9:
            break
    point = fits[0][0] + s[0] * fits[0][1] + np.polyval(fits[0][3], s[0]) * fits[0][2]
    return point if np.linalg.norm(point - x) < 1.0 else x


def _side_parabola(pts):
    """(centre, direction, normal, coefficients): the parabola through ``pts`` in the frame
    of their line (:func:`.planar.line_through`)."""
    c, d, _ = line_through(pts)
    nrm = np.array([-d[1], d[0]])
    return c, d, nrm, np.polyfit((pts - c) @ d, (pts - c) @ nrm, 2)


def _horner(coef, t):
    """``np.polyval(coef, t)`` for a float ``t``, operation for operation (from 0, y * t + c)."""
    y = 0.0
    for c in coef:
        y = y * t + c
    return y


def _on_parabola(fit, t):
    """The point of the side parabola ``fit`` (:func:`_side_parabola`) at ``t`` and its
    derivative there, as (x, y) float pairs: the arithmetic of the whole-vector form (c + t d
    + p(t) n, d + p'(t) n) on Python floats, without a dozen 2-vector temporaries a step."""
    (cx, cy), (dx, dy), (nx, ny), coef = (v.tolist() for v in fit)
    p, dp = _horner(coef, t), _horner([coef[0] * 2.0, coef[1] * 1.0], t)
    return (cx + t * dx + p * nx, cy + t * dy + p * ny), (dx + dp * nx, dy + dp * ny)


#: cells: the rms off its line of a side shorter than four samples
SHORT_SIDE_RMS = 0.02


def _straight_side(pts):
    """:func:`line_through` of the longest run of ``pts`` from the first (the sample next to
    the dropped run) that lies on a line, of 4, 3 or 2: a side shorter than four samples (a
    notch's end face 4.6 cells long, soapbox.stp z 7.25, two samples on it before the corner
    it makes with the floor) is still a side.

    Not where the samples past the first lie on a line: then the first is the odd one, a
    sample whose box mixes the two faces at the corner (occ_bottle.brep z 51.45, where the
    thread's flank meets the neck: the three past it 0.0001 cells off their line, the notch's
    0.23), and the side is no shorter."""
    fit = line_through(pts)
    if fit[2] <= 0.1 or line_through(pts[1:])[2] <= SHORT_SIDE_RMS:
        return fit
    for k in range(len(pts) - 1, 1, -1):
        # a shorter side straight as a face is (a turn within it shows as 0.07 cells on 3)
        short = line_through(pts[:k])
        if short[2] <= SHORT_SIDE_RMS:
            return short
    return fit


def bridge(xy, chain, drop, closed, cells: LayerCells, side=4):
    """Remove the short runs ``drop`` of unrefined samples; where the refined samples on either
    side lie on two lines that cross within the run's cells (a crease, or two surfaces passing
    through each other), put that crossing in the run's place instead of nothing.

    A crease's crossing lies in a BLACK cell (both faces pass through it); where the lines
    cross outside one, the run is a smooth turn the plane fits missed (a surface nearly
    parallel to the plane), and a crossing there would make a false corner.

    xy is in grid units (cells), so the tests below are in cells.
    """
    n = len(xy)
    if closed and drop[0] and drop[-1] and not drop.all():
        # a run wrapping around the chain's start (screw.step's top layer, a cap's tip):
        # start the loop on a kept sample instead, so that every run gets its crossing
        shift = int(np.argmin(drop))
        xy, chain, drop = np.roll(xy, -shift, 0), np.roll(chain, -shift, 0), np.roll(drop, -shift)
    keep = ~drop
    extra = {}  # index of the first sample of a run -> the crease point replacing the run
    edges = np.diff(np.r_[0, drop.astype(np.int8), 0])
    starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
    for a, b in zip(starts, ends):
        idx_before = np.arange(a - side, a)
        idx_after = np.arange(b, b + side)
        if not closed and (idx_before.min() < 0 or idx_after.max() >= n):
            continue
        idx_before, idx_after = idx_before % n, idx_after % n
        if drop[idx_before].any() or drop[idx_after].any():
            continue
        (p1, d1, r1), (p2, d2, r2) = _straight_side(xy[idx_before][::-1]), _straight_side(xy[idx_after])
        hit = line_crossing(p1, d1, p2, d2, 0.2)
        if hit is None or max(r1, r2) > 0.1:
            continue
        x = hit[0]
        # a curved side (a cap's arc meeting a slot's wall at an acute tip) bends away from its
        # line: the two sides' parabolas cross where the tip is
        # (not the sample next to the run: its box holds the other side's points too)
        far_before, far_after = np.arange(a - 1 - CURVED_SIDE, a - 1), np.arange(b + 1, b + 1 + CURVED_SIDE)
        whole = line_through(xy[idx_before])[2] <= 0.1 and line_through(xy[idx_after])[2] <= 0.1
        if whole and (closed or (far_before.min() >= 0 and far_after.max() < n)):
            far_before, far_after = far_before % n, far_after % n
            if not drop[far_before].any() and not drop[far_after].any():
                x = curves_cross(xy[far_before], xy[far_after], x)
        run = chain[np.arange(a, b) % n] + 0.5
        if np.all(x >= run.min(axis=0) - 1.0 - TIP_MARGIN) and np.all(x <= run.max(axis=0) + 1.0 + TIP_MARGIN) \
                and is_black(cells, x, TIP_MARGIN):
            extra[a] = x
    if not extra:
        return xy[keep], chain[keep]
    runs = [(a, [], [x], [0]) for a, x in extra.items()] + [(0, np.nonzero(drop)[0], [], [])]
    out_xy, out_chain, _ = splice(xy, chain, np.zeros(n, np.int8), runs)
    return out_xy, out_chain


def spike_sites(xy, spike):
    """(x, y, length, width) of each run of ``spike`` (cyclic) along a closed chain ``xy``, in its units:
    the sample farthest from the run's base (the kept samples either side), that distance,
    and the area the run encloses with its base over the length."""
    n = len(xy)
    out = []
    for start, count in cyclic_runs(spike):
        before, after = xy[(start - 1) % n], xy[(start + count) % n]
        base = 0.5 * (before + after)
        run = xy[(start + np.arange(count)) % n]
        d = np.linalg.norm(run - base, axis=1)
        k = int(np.argmax(d))
        length = float(d[k])
        ring = np.vstack([before, run, after])
        area = abs(shoelace_area(ring))
        out.append((float(run[k, 0]), float(run[k, 1]), length, area / length if length > 0 else 0.0))
    return out


def wedges(spike, sided):
    """The samples of the spikes (runs of ``spike`` along a closed chain) that most of
    ``sided`` lies on: the fold of a band one cell wide along two faces side by side
    (:func:`.slivers.place_sides`), material thinner than a cell rather than a sheet."""
    keep = np.zeros(len(spike), bool)
    for start, count in cyclic_runs(spike):
        idx = (start + np.arange(count)) % len(spike)
        if 2 * sided[idx].sum() > count:
            keep[idx] = True
    return keep


def apart(xy, spike):
    """The samples of the spikes (runs of ``spike`` along a closed chain) whose two passes lie
    apart: out along one face and back along another, however close, rather than twice along
    one sheet (whose passes the fits put on the same points). Soapbox.stp z 16.05: a slot's
    end tapering to its tip against a wall over six cells, 0.3 cells wide where it starts, was
    cut as a spike, 0.3 mm short. The median over a pass of the distance to the other."""
    import shapely

    keep = np.zeros(len(spike), bool)
    for start, count in cyclic_runs(spike):
        if count < 5:
            continue
        idx = (start + np.arange(count)) % len(spike)
        half = count // 2
        out, back = xy[idx[:half]], xy[idx[count - half:]]
        gap = shapely.distance(shapely.points(out), shapely.LineString(back))
        if np.median(gap) > SPIKE_APART:
            keep[idx] = True
    return keep


def repair_chain(xy, chain, ok, closed, cells: LayerCells, sided=None):
    """Step 4b of a layer: a chain's placed samples (grid units) repaired.

    A zero-width spike is cut off (:func:`spikes`), unless most of its samples lie on one of
    two faces side by side (``sided``, :func:`wedges`) or its two passes lie apart
    (:func:`apart`); short runs of samples the plane fits
    refused (``~ok``) are dropped, bridged at a crease by its corner (:func:`bridge`).
    Returns xy, chain and the sites of the spikes cut (:func:`spike_sites`, grid units).
    """
    cut = []
    # a spike turns back on itself at its tip: samples 3 either side within a cell
    # (about 5 cells apart on any other curve, 4 at a right-angled corner)
    if closed and len(xy) > 16 and (np.linalg.norm(np.roll(xy, -3, 0) - np.roll(xy, 3, 0), axis=1) < 1.0).any():
        spike = spikes(xy, closed)
        if spike.any() and sided is not None:
            spike &= ~wedges(spike, sided)
        if spike.any():
            spike &= ~apart(xy, spike)
        if spike.any() and (~spike).sum() >= 8:
            cut = spike_sites(xy, spike)
            xy, chain, ok = xy[~spike], chain[~spike], ok[~spike]
    # where the plane fit failed at a crease the cell centre is half a cell off: drop
    # it when it is one of a few between refined neighbours (a long run of failures,
    # as on a nearly flat surface, keeps its centres: dropping it would leave a gap)
    drop = short_runs(~ok, closed, MAX_DROPPED_RUN)
    if drop.any() and (~drop).sum() >= 8:
        xy, chain = bridge(xy, chain, drop, closed, cells)
    return xy, chain, cut
