"""B-spline approximation of ordered chains within a tolerance (the paper's Section 7).

1. Parameters by chord length (closed chains include the closing chord).
2. Knots from the chain's complexity: equal shares of a measure that adds arc length and
   turning angle (of the chain smoothed over a few cells, so the grid's staircase does not
   count), so curvy stretches get more knots than straight ones.
3. One sparse least-squares solve (normal equations, banded, cyclic when closed).
4. The true maximum error |Q_i - C(u_i)| (an upper bound of the distance from Q_i to the
   curve) is checked; every knot span holding a point over tolerance is halved, and the fit
   repeats. A chain that cannot be fitted that way falls back to the polyline through its
   points (degree 1, exact), so the tolerance always holds.

Closed chains get periodic curves; a closed chain with sharp corners (creases where faces
meet at an angle) gets a clamped curve that starts and ends at one corner and has knots of
full multiplicity at the others, so corners stay sharp. Knots and control points are laid out for
``scipy.interpolate.BSpline(knots, control_points, degree)`` over its base interval
``[knots[degree], knots[-degree - 1]]``; a periodic curve repeats its first ``degree``
control points at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import shapely
from numba import njit
from scipy.linalg.lapack import dpotrf, dpotrs
from scipy.sparse.linalg import spsolve

from ..basis import _raise_degree, basis_rows
from ..planar import line_crossing, line_through, shoelace_area
from ..tol import tol
from .codes import FitMode, Mark

MAX_ROUNDS = 30
DENSE_MAX = 300  # control points up to which the normal equations are solved dense
SMOOTH = tol.fit.smooth
TURN_PER_SPAN = tol.fit.turn_per_span
MAX_SAMPLES_PER_SPAN = tol.fit.max_samples_per_span
CORNER_WINDOW = tol.fit.corner_window
LONG_WINDOW = tol.fit.long_window
WEDGE_WIDTH = tol.fit.wedge_width


@dataclass(frozen=True, eq=False)
class Contour:
    """One fitted curve of a layer, in millimetres.

    Attributes
    ----------
    closed : bool
    degree : int
    knots : (n + degree + 1,) float64
    control_points : (n, 2) float64
    max_error : float
        max |Q_i - C(u_i)| over the fitted samples, mm.
    n_samples : int
        Boundary samples (cells) the curve was fitted to.
    """

    closed: bool
    degree: int
    knots: np.ndarray
    control_points: np.ndarray
    max_error: float
    n_samples: int

    @property
    def n_control(self) -> int:
        """Distinct control points (a closed curve's repeated ones counted once)."""
        n = len(self.control_points)
        if not self.closed:
            return n
        k = self.degree
        periodic = len(self.knots) > 2 * k and self.knots[0] != self.knots[k]
        return n - k if periodic else n - 1

    def spline(self):
        """The curve as a ``scipy.interpolate.BSpline`` (valid over its base interval)."""
        from scipy.interpolate import BSpline

        return BSpline(self.knots, self.control_points, self.degree)

    def parameters(self, count=None, spacing=None):
        """(k,) float64 evenly spaced parameters over the base interval: ``count`` of them, or
        about one per ``spacing`` mm of the control polygon (which is at least the arc length)."""
        t0, t1 = self.knots[self.degree], self.knots[-self.degree - 1]
        if count is None:
            length = np.linalg.norm(np.diff(self.control_points, axis=0), axis=1).sum()
            count = int(np.clip(length / (spacing or 0.01), 16, 200000))
        return np.linspace(t0, t1, count)

    def sample(self, count=None, spacing=None):
        """(k, 2) float64 points along the curve (the last equals the first when closed)."""
        t0, t1 = self.knots[self.degree], self.knots[-self.degree - 1]
        if not t1 > t0:  # a curve of one point
            return np.repeat(np.asarray(self.control_points, np.float64)[:1], 2, axis=0)
        u = self.parameters(count, spacing)
        vals, first = basis_rows(u, np.asarray(self.knots, np.float64), self.degree)
        return _apply(vals, first[:, None] + np.arange(self.degree + 1),
                      np.ascontiguousarray(self.control_points, np.float64))


def _spread_knots(base, fixed, min_span):
    """Base knots without those closer than ``min_span`` to a kept one (the ``fixed`` ones,
    corners and ends, are always kept)."""
    fixed = np.unique(fixed)
    keep = []
    for b in base:
        near_fixed = np.abs(fixed - b).min() < min_span
        if b in fixed or not (near_fixed or (keep and b - keep[-1] < min_span)):
            keep.append(b)
    return np.unique(np.r_[keep, fixed[(fixed >= base[0]) & (fixed <= base[-1])]])


def _clear_corners(base, corner_u, u):
    """Base knots without those whose span to a neighbouring corner's knot holds no sample.

    Such a span (a complexity knot a fraction of a sample from a corner) is measured nowhere,
    and its control point swings the curve out past the corner and back (screw.step z 41.75:
    a knot 0.08 samples after the slot's corner, a 0.03 mm swing).
    """
    fixed = np.unique(corner_u)
    keep = np.ones(len(base), bool)
    for cu in fixed:
        i = int(np.searchsorted(base, cu))
        for j in (i - 1, i + 1):
            if 0 < j < len(base) - 1 and not np.isin(base[j], fixed):
                lo, hi = min(base[j], cu), max(base[j], cu)
                keep[j] &= bool(np.any((u > lo) & (u < hi)))
    return base[keep]


def _chord_params(q, closed):
    """(u, total): chord-length parameters of the samples and the length (the closing chord
    included when ``closed``)."""
    u = _chord_kernel(np.ascontiguousarray(q, np.float64), closed)
    return (u[:-1], u[-1]) if closed else (u, u[-1])


@njit(cache=True)
def _chord_kernel(q, closed):
    """0 and the cumulative chord lengths, as ``np.cumsum(np.linalg.norm(np.diff(q), axis=1))``
    sums them (2-D), without the four temporaries."""
    m = q.shape[0]
    chords = m if closed else m - 1
    u = np.empty(chords + 1)
    u[0] = acc = 0.0
    for i in range(chords):
        j = i + 1 if i + 1 < m else 0
        dx, dy = q[j, 0] - q[i, 0], q[j, 1] - q[i, 1]
        acc += np.sqrt(dx * dx + dy * dy)
        u[i + 1] = acc
    return u


def _complexity_knots(q, u, total, closed, spans):
    """Base knots (spans + 1, from 0 to total) at equal shares of length plus turning.

    Turning is measured between tangents a few samples apart, at a stride that keeps the
    noise of cell-sized steps from adding up.
    """
    m = len(q)
    k = max(SMOOTH, m // 256)
    idx = np.arange(0, m, k)
    if closed:
        tang = q[(idx + k) % m] - q[(idx - k) % m]
        uu = np.concatenate((u[idx], [total]))
        tang = np.vstack([tang, tang[:1]])
    else:
        tang = q[np.minimum(idx + k, m - 1)] - q[np.maximum(idx - k, 0)]
        uu = u[idx]
    ang = np.unwrap(np.arctan2(tang[:, 1], tang[:, 0]))
    turn = np.concatenate(([0.0], np.cumsum(np.abs(np.diff(ang)))))
    if spans is None:
        # a span per TURN_PER_SPAN of turning, and at least one per MAX_SAMPLES_PER_SPAN samples
        spans = max(4 if closed else 1, int(np.ceil(turn[-1] / TURN_PER_SPAN)), int(np.ceil(m / MAX_SAMPLES_PER_SPAN)))
    g = uu / total + turn / max(turn[-1], 1e-12)
    if not closed:
        g, uu = np.concatenate((g, g[-1:])), np.concatenate((uu, [total]))
    b = np.interp(np.linspace(0, g[-1], spans + 1), g, uu)
    b[0], b[-1] = 0.0, total
    return np.unique(b)


@njit(cache=True)
def _turn_cos(q, window, closed):
    """-cos of the turn at each sample between the chords ``window`` samples back and on
    (ordered as the angles are, without an arccos; -2 within ``window`` of an open end), and
    the side it turns to (+1 left, -1 right, 0 straight or at an open end)."""
    m = q.shape[0]
    out = np.empty(m)
    side = np.zeros(m, np.int8)
    for i in range(m):
        if not closed and (i < window or i >= m - window):
            out[i] = -2.0
            continue
        j, k = (i - window) % m, (i + window) % m
        ax, ay = q[i, 0] - q[j, 0], q[i, 1] - q[j, 1]
        bx, by = q[k, 0] - q[i, 0], q[k, 1] - q[i, 1]
        out[i] = -(ax * bx + ay * by) / max(np.sqrt((ax * ax + ay * ay) * (bx * bx + by * by)), 1e-300)
        cross = ax * by - ay * bx
        side[i] = 1 if cross > 0 else (-1 if cross < 0 else 0)
    return out, side


@njit(cache=True)
def _peaks(turn, side, least, window, closed):
    """Indices where ``turn`` is at least ``least``, the largest within ``window`` either side
    of the samples turning the same way (``side``; wrapping round when closed, the end values
    repeated when open, as scipy's maximum_filter1d) and above the value before it
    (cyclically). A corner turning the other way is another crease, not this one's shoulder:
    a thread's flank a few samples long has a convex corner at one end and a reflex one at
    the other, and the larger turn must not hide the smaller."""
    m = turn.shape[0]
    out = np.empty(m, np.int64)
    found = 0
    for i in range(m):
        v = turn[i]
        if not (v >= least and v > turn[(i - 1) % m]):
            continue
        peak = v
        for j in range(i - window, i + window + 1):
            jj = j % m if closed else min(max(j, 0), m - 1)
            if side[jj] == side[i]:
                peak = max(peak, turn[jj])
        if v == peak:
            out[found] = i
            found += 1
    return out[:found]


def find_corners(q, closed, angle_deg, window=CORNER_WINDOW, bends=False, bend_residual=None, turns=False):
    """Indices of sharp corners of a chain: where the direction turns by more than ``angle_deg``
    between the ``window`` samples before and after, at a local maximum of that turn.

    A smooth curve of radius R turns by about window * spacing / R there, so with
    cell-sized samples this finds creases, not curvature, down to R of a few cells; a tighter
    bend (the tip of a nearly horizontal face's section) turns as much, but its samples lie on
    one circle, which a crease's do not (:func:`_on_circle`, within ``bend_residual`` of the
    spacing, BEND_RESIDUAL by default); ``bends=True`` keeps those too. ``turns=True`` also
    returns each corner's turn, degrees.
    """
    m = len(q)
    if angle_deg is None or angle_deg <= 0 or m < 4 * window:
        return (np.zeros(0, np.int64), np.zeros(0)) if turns else np.zeros(0, dtype=np.int64)
    turn, side = _turn_cos(np.ascontiguousarray(q, np.float64), window, closed)
    hits = _peaks(turn, side, -np.cos(np.radians(angle_deg)), window, closed)
    if len(hits) and not bends:
        hits = hits[~_on_circle(q, hits, closed, window, bend_residual or BEND_RESIDUAL)]
    if turns:
        return hits, np.degrees(np.arccos(np.clip(-turn[hits], -1, 1)))
    return hits


BEND_RESIDUAL = tol.fit.bend_residual


def _on_circle(q, idx, closed, window, residual):
    """Whether the samples ``window`` either side of each of ``idx`` lie on one circle
    (algebraic fit) within ``residual`` times the spacing."""
    m = len(q)
    win = idx[:, None] + np.arange(-window, window + 1)
    win = win % m if closed else np.clip(win, 0, m - 1)
    p = q[win]  # (h, 2w + 1, 2)
    p = p - p.mean(axis=1, keepdims=True)
    spacing = np.median(np.linalg.norm(np.diff(p, axis=1), axis=2), axis=1)
    a = np.concatenate([p, np.ones(p.shape[:2] + (1,))], axis=2)
    b = -(p**2).sum(axis=2)
    out = np.zeros(len(idx), bool)
    for i in range(len(idx)):
        (d, e, f), *_ = np.linalg.lstsq(a[i], b[i], rcond=None)
        centre = -0.5 * np.array([d, e])
        r2 = centre @ centre - f
        if r2 <= 0:
            continue
        off = np.linalg.norm(p[i] - centre, axis=1) - np.sqrt(r2)
        out[i] = np.sqrt(np.mean(off**2)) < residual * spacing[i]
    return out


def _sides(q, c, closed, skip, window):
    """The samples ``skip + 1`` to ``window`` before and after sample ``c``."""
    m = len(q)
    if closed:
        return q[np.arange(c - window, c - skip) % m], q[np.arange(c + 1 + skip, c + 1 + window) % m]
    return q[max(c - window, 0) : max(c - skip, 0)], q[c + 1 + skip : c + 1 + window]


def _between_corners(q, c, corners, closed, window):
    """:func:`_sides` of corner ``c``, each cut short of the next corner within ``window``
    (where two samples or more are left): a face between two corners fewer than ``window``
    samples apart (soapbox.stp z 7.25, a notch's end face 4.6 cells long, three samples) is
    still a straight side of each."""
    before, after = _sides(q, c, closed, 0, window)
    m = len(q)
    gap = (np.asarray(corners) - c) % m if closed else np.asarray(corners) - c
    ahead = gap[(gap > 0) & (gap <= window)]
    behind = (m - gap if closed else -gap)
    behind = behind[(behind > 0) & (behind <= window)]
    if len(behind) and behind.min() - 1 >= 2:
        before = before[len(before) - (behind.min() - 1):]
    if len(ahead) and ahead.min() - 1 >= 2:
        after = after[: ahead.min() - 1]
    return before, after


def _crossing(before, after, spacing):
    """Where the lines through two runs of samples cross: (point, |sin| of their angle,
    both runs straight), or None when the lines are nearly parallel (no crease to find)."""
    (p1, d1, r1), (p2, d2, r2) = line_through(before), line_through(after)
    # the side's samples off its line: small on the flat faces of a crease
    straight = r1 < 0.05 * spacing and r2 < 0.05 * spacing
    hit = line_crossing(p1, d1, p2, d2, 0.1)
    if hit is None:
        return None
    return hit[0], hit[1], bool(straight)


def _sharpen(q, corners, closed, window=CORNER_WINDOW):
    """Move each corner sample to the intersection of the lines through the samples on either
    side (the crease itself), where that is near; samples only approach a corner to within a
    cell, the intersection of the two faces' traces does better."""
    q = q.copy()
    # closed chains come counter-clockwise (or clockwise): a reflex corner turns the other way
    orient = np.sign(shoelace_area(q)) if closed else 0.0
    for c in corners:
        before, after = _between_corners(q, c, corners, closed, window)
        if len(before) < 2 or len(after) < 2:
            continue
        spacing = np.median(np.linalg.norm(np.diff(before, axis=0), axis=1))
        hit = _crossing(before, after, spacing)
        if hit is None:
            continue
        x, sin, straight = hit
        # a crease between straight sides may lie a few samples out (a narrow notch where two
        # bodies meet at a small angle: the cells cannot enter it); a rounded tip may not. The
        # sharper the angle, the more a small error in either line moves their intersection
        # (as 1 / sin): the reach shrinks with it, so that a wedge's tip is not overshot
        reach = (5.0 * sin if straight else 0.75) * spacing
        if straight and sin < 0.5:
            # an acute wedge: the samples next to its tip mix both walls; lines through longer
            # runs of samples farther back (3 to LONG_WINDOW) place the tip better. The samples
            # stop where the wedge is about WEDGE_WIDTH wide, farther from a sharper tip
            before, after = _sides(q, c, closed, 2, LONG_WINDOW)
            if len(before) >= LONG_WINDOW - 3 and len(after) >= LONG_WINDOW - 3:
                far = _crossing(before, after, spacing)
                if far is not None and far[2]:
                    x, reach = far[0], max(5.0, WEDGE_WIDTH / far[1]) * spacing
        elif not straight and orient != 0:
            # the near crossing out of reach: perhaps one mixed sample either side bent the sides
            refused = np.linalg.norm(x - q[c]) > reach
            skipped = _skip_mixed(q, c, closed, orient, window, spacing) if refused else None
            if skipped is not None:
                x, reach = skipped, np.inf
            else:
                x, reach = _notch(q, c, closed, orient, spacing, x, reach)
        if np.linalg.norm(x - q[c]) <= reach:
            q[c] = x
    return q


#: |sin| of the sides' angle below which a reflex corner is a narrow notch, whose samples mix
#: its walls for more than one sample back (:func:`_notch` places its tip), not a crease whose
#: one mixed sample :func:`_skip_mixed` skips (a flank meeting a neck at about 90 degrees)
SKIP_MIN_SIN = 0.7


def _skip_mixed(q, c, closed, orient, window, spacing):
    """The crease at reflex corner ``c`` from the sides' samples 2 to ``window + 1`` back,
    where the one next to the corner on either side mixes both faces (so the near sides are
    not straight, and the near crossing is refused) but the runs beyond are straight: the
    reflex corner of a short side (a thread's flank meeting the neck, a few samples from the
    flank's convex corner at the crest). The two mixed samples go onto their sides' lines.
    Returns the crease or None (``q`` then unchanged): a convex corner (where a bend of the
    samples is a fillet, or the tip of a wedge), a narrow notch (:data:`SKIP_MIN_SIN`), sides
    not both straight, or the crease farther than the straight reach."""
    before, after = _sides(q, c, closed, 1, window + 1)
    if len(before) < window or len(after) < window:
        return None
    d_in, d_out = q[c] - before.mean(axis=0), after.mean(axis=0) - q[c]
    if orient * (d_in[0] * d_out[1] - d_in[1] * d_out[0]) >= 0:
        return None
    hit = _crossing(before, after, spacing)
    if hit is None or not hit[2] or hit[1] < SKIP_MIN_SIN or np.linalg.norm(hit[0] - q[c]) > 5.0 * hit[1] * spacing:
        return None
    m = len(q)
    for side, j in ((before, c - 1), (after, c + 1)):
        if closed or 0 <= j < m:
            p, d, _ = line_through(side)
            q[j % m] = p + ((q[j % m] - p) @ d) * d
    return hit[0]


def _notch(q, c, closed, orient, spacing, x, reach):
    """(corner, reach) at a reflex corner whose samples bridge a notch.

    Where two bodies meet at an angle the cells cannot enter (a notch narrower than a cell
    towards its tip), the samples there mix the two walls and cut across the notch a cell or
    so short of its tip; the sides next to it are then not straight, although the walls are
    smooth. At a reflex corner (the chain turns against its orientation) the walls through
    the samples 3 to LONG_WINDOW back on either side (parabolas: the walls may be curved,
    and a line through a stretch of arc misses its tip by the sagitta over 1 / sin) meet at
    the tip; the two samples between on either side go onto their wall. A convex corner
    keeps the near crossing: there a bend of the samples is a fillet.
    """
    before, after = _sides(q, c, closed, 2, LONG_WINDOW)
    if len(before) < LONG_WINDOW - 3 or len(after) < LONG_WINDOW - 3:
        return x, reach
    d_in, d_out = q[c] - before.mean(axis=0), after.mean(axis=0) - q[c]
    if orient * (d_in[0] * d_out[1] - d_in[1] * d_out[0]) >= 0:
        return x, reach
    walls = [_wall(side, spacing) for side in (before, after)]
    if walls[0] is None or walls[1] is None:
        return x, reach
    tip = _walls_meet(*walls)
    if tip is None or np.linalg.norm(tip - q[c]) > 5.0 * spacing:
        return x, reach
    m = len(q)
    for wall, step in ((walls[0], -1), (walls[1], 1)):
        for k in (1, 2):
            j = (c + step * k) % m if closed else c + step * k
            if 0 <= j < m:
                q[j] = _on_wall(wall, q[j])
    return tip, np.inf


def _wall(p, spacing):
    """A side's samples as a parabola over their line: (centre, direction, normal, coefficients
    of the offset in t), or None where they are not that smooth (rms 0.05 spacing)."""
    centre = p.mean(axis=0)
    direction = np.linalg.svd(p - centre)[2][0]
    normal = np.array([-direction[1], direction[0]])
    t, off = (p - centre) @ direction, (p - centre) @ normal
    coef = np.polyfit(t, off, 2)
    if np.sqrt(np.mean((np.polyval(coef, t) - off) ** 2)) > 0.05 * spacing:
        return None
    return centre, direction, normal, coef


def _wall_point(wall, t):
    centre, direction, normal, coef = wall
    return centre + t * direction + np.polyval(coef, t) * normal


def _on_wall(wall, x):
    """The point of a wall nearest ``x`` (a few Newton steps from its projection on the line)."""
    centre, direction, normal, coef = wall
    t = float((x - centre) @ direction)
    deriv = np.polyder(coef)
    for _ in range(4):
        p = _wall_point(wall, t)
        tangent = direction + np.polyval(deriv, t) * normal
        t -= float((p - x) @ tangent) / float(tangent @ tangent)
    return _wall_point(wall, t)


def _walls_meet(w1, w2, iterations=8):
    """Where two walls cross (Newton on both parameters from the crossing of their lines), or
    None where the lines are nearly parallel."""
    mat = np.column_stack([w1[1], -w2[1]])
    if abs(np.linalg.det(mat)) < 0.1:
        return None
    t = np.linalg.solve(mat, w2[0] - w1[0])
    d1, d2 = np.polyder(w1[3]), np.polyder(w2[3])
    for _ in range(iterations):
        r = _wall_point(w1, t[0]) - _wall_point(w2, t[1])
        jac = np.column_stack([w1[1] + np.polyval(d1, t[0]) * w1[2], -(w2[1] + np.polyval(d2, t[1]) * w2[2])])
        if abs(np.linalg.det(jac)) < 1e-9:
            return None
        t = t - np.linalg.solve(jac, r)
    return _wall_point(w1, t[0])


def _densify_at_corners(q, corners, loop):
    """Points every half spacing on the chords either side of each corner, as data.

    The sides of a crease are straight next to it, and a span there holds few samples: with
    its knots refined it can swing out past the corner and back between two of them, out of
    reach of more knots. Data along the chords pins it to the sides.

    Returns
    -------
    q : (m', 2) float64
    corners : (c,) int64
        The corners' indices in the new ``q``.
    """
    m = len(q)
    ends = list(corners) + ([0, m - 1] if loop else [])
    chords = np.unique(np.clip(np.r_[np.asarray(ends, np.int64) - 1, np.asarray(ends, np.int64)], 0, m - 2))
    seg = np.linalg.norm(np.diff(q, axis=0), axis=1)
    spacing = max(float(np.median(seg)), 1e-300)
    count = np.zeros(m - 1, np.int64)
    # a chord from corner to corner (a step's riser) is a span of its own, free to loop
    # between its ends unless held all along
    end = np.zeros(m, bool)
    end[np.asarray(ends, np.int64)] = True
    step = np.where(end[:-1] & end[1:], 0.125, 0.5) * spacing
    count[chords] = np.ceil(seg[chords] / step[chords]).astype(np.int64) - 1
    count = np.clip(count, 0, 64)
    if not count.any():
        return q, np.asarray(corners, np.int64)
    chord = np.repeat(np.arange(m - 1), count)
    pos = (np.arange(len(chord)) - np.repeat(np.cumsum(count) - count, count) + 1) / (count[chord] + 1.0)
    extra = q[chord] + pos[:, None] * (q[chord + 1] - q[chord])
    # each original sample moves up by the points inserted before it
    where = np.r_[0, np.cumsum(count)] + np.arange(m)
    out = np.empty((m + len(extra), 2))
    out[where] = q
    mask = np.ones(len(out), bool)
    mask[where] = False
    out[mask] = extra
    return out, where[np.asarray(corners, np.int64)]


def _fit_error(vals, cols, c, q, u, total, t, degree, mode, corners):
    """(m,) float64 per-sample error: |C(u_i) - Q_i|, or the curve's distance from the chord
    that starts at the sample where that is more (:func:`_error_kernel`)."""
    return _error_kernel(vals, cols, np.ascontiguousarray(c), np.ascontiguousarray(q), u, total, t, degree,
                         _MODE_CODE[mode], np.ascontiguousarray(corners, np.int64))


@njit(cache=True)
def _near_corners(corners, chords, loop):
    """Mask of the chords either side of each corner (a loop's ends are a corner too)."""
    near = np.zeros(chords, np.bool_)
    for c in corners:
        for d in range(-2, 2):
            near[min(max(c + d, 0), chords - 1)] = True
    if loop:
        for j in (0, 1, chords - 2, chords - 1):
            near[min(max(j, 0), chords - 1)] = True
    return near


@njit(cache=True)
def _error_kernel(vals, cols, c, q, u, total, t, k, mode, corners):
    """|A @ c - q| per sample (sum for sum as ``np.linalg.norm``), and, where more, the
    curve's distance from the chord to the next sample (the last to the first when
    periodic), measured half way along it, and also a quarter and three quarters of the way
    next to a corner (a knot of full multiplicity), where the curve can swing out past the
    corner and back between two samples with the middle near the chord.

    Between samples, the curve is evaluated as :func:`basis_rows` would at the parameters
    ``u[j] + f * (u[j + 1] - u[j])`` (the knot span stepped to from the last one), on the
    control points as the curve repeats them (index modulo their count)."""
    m, n = q.shape[0], c.shape[0]
    out = np.empty(m)
    for r in range(m):
        px = 0.0
        py = 0.0
        for i in range(k + 1):
            px += vals[r, i] * c[cols[r, i], 0]
            py += vals[r, i] * c[cols[r, i], 1]
        dx, dy = px - q[r, 0], py - q[r, 1]
        out[r] = np.sqrt(dx * dx + dy * dy)
    chords = m if mode == 0 else m - 1
    near = _near_corners(corners, chords, mode == 2)
    row, left, right = np.empty(k + 1), np.empty(k + 1), np.empty(k + 1)
    s = k
    for j in range(chords):
        wrap = j + 1 == m  # the periodic closing chord
        u0, u1 = u[j], (total if wrap else u[j + 1])
        ax, ay = q[j, 0], q[j, 1]
        bx, by = q[0 if wrap else j + 1, 0] - ax, q[0 if wrap else j + 1, 1] - ay
        worst = 0.0
        for f4 in range(1, 4) if near[j] else range(2, 3):
            x = u0 + (0.25 * f4) * (u1 - u0)  # f4 / 4 exactly
            s = _step_span(t, k, x, s)
            if k == 3:
                row[0], row[1], row[2], row[3] = _cubic(x, t, s)
            else:
                row[0] = 1.0
                _raise_degree(x, t, s, 1, k, row, left, right)
            px = 0.0
            py = 0.0
            for i in range(k + 1):
                ci = s - k + i
                while ci >= n:  # the curve's repeated control points: no integer division
                    ci -= n
                px += row[i] * c[ci, 0]
                py += row[i] * c[ci, 1]
            h = ((px - ax) * bx + (py - ay) * by) / max(bx * bx + by * by, 1e-300)
            h = min(max(h, 0.0), 1.0)
            d = np.hypot(px - ax - h * bx, py - ay - h * by)
            if d > worst:
                worst = d
        if worst > out[j]:
            out[j] = worst
    return out


def _design(u, base, degree, mode, corner_u=(), q=None):
    """Design matrix rows and full knot vector for base knots ``base``.

    ``mode``: a :class:`FitMode`: PERIODIC (closed, smooth), OPEN (clamped), or LOOP (clamped,
    starting and ending at a corner, first and last control points shared so that it closes). Interior
    corners get knots of multiplicity ``degree``: the curve keeps them sharp (C0).

    Returns
    -------
    vals, cols : (m, degree + 1) float64, int64
        Each sample's nonzero basis values and their control point indices.
    n : int
        Control points solved for.
    t : float64 array
        Knots.
    normal : tuple of (n, n) and (n, d) float64, or None
        A^T A and A^T q, assembled with the rows, where ``q`` is given and n <= DENSE_MAX.
    """
    if mode == FitMode.PERIODIC:
        n = len(base) - 1
        total = base[-1]
        t = np.concatenate((base[n - degree : n] - total, base, base[1 : degree + 1] + total))
        lo, hi = -np.inf, np.inf
    else:
        t = np.sort(np.concatenate(([base[0]] * degree, base, [base[-1]] * degree, np.repeat(corner_u, degree - 1))))
        n = len(t) - degree - 1 - (mode == FitMode.LOOP)
        lo, hi = base[0], base[-1]
    dense = q is not None and n <= DENSE_MAX
    qq = np.ascontiguousarray(q if dense else np.zeros((0, 2)), np.float64)
    vals, cols, ata, atq = _rows_kernel(np.ascontiguousarray(u, np.float64), t, degree, n, _MODE_CODE[mode], lo, hi, qq,
                                        dense)
    return vals, cols, n, t, ((ata, atq) if dense else None)


@njit(cache=True)
def _cubic(x, t, s):
    """The four nonzero cubic basis values at ``x`` on span ``s``, as :func:`basis_rows`
    computes them, operation for operation (its triangle written out: no loops over the
    degree and nothing through memory, half the time; the fit evaluates some 16 M of them
    on the teapot)."""
    l1, r1 = x - t[s], t[s + 1] - x
    temp = 1.0 / (r1 + l1)
    b0 = 0.0 + r1 * temp
    b1 = l1 * temp
    l2, r2 = x - t[s - 1], t[s + 2] - x
    temp = b0 / (r1 + l2)
    b0 = 0.0 + r1 * temp
    saved = l2 * temp
    temp = b1 / (r2 + l1)
    b1 = saved + r2 * temp
    b2 = l1 * temp
    l3, r3 = x - t[s - 2], t[s + 3] - x
    temp = b0 / (r1 + l3)
    c0 = 0.0 + r1 * temp
    saved = l3 * temp
    temp = b1 / (r2 + l2)
    c1 = saved + r2 * temp
    saved = l2 * temp
    temp = b2 / (r3 + l1)
    return c0, c1, saved + r3 * temp, l1 * temp


@njit(cache=True)
def _step_span(t, k, x, s):
    """The knot span of ``x`` as :func:`basis_rows` finds it (``searchsorted(t, x, 'right') - 1``
    kept within ``[k, len(t) - k - 2]``), stepped to from span ``s``: for parameters in
    order, a step or two instead of a bisection."""
    while s < len(t) - k - 2 and t[s + 1] <= x:
        s += 1
    while s > k and t[s] > x:
        s -= 1
    return s


_MODE_CODE = {FitMode.PERIODIC: 0, FitMode.OPEN: 1, FitMode.LOOP: 2}  # for the kernels


@njit(cache=True)
def _rows_kernel(u, t, k, n, mode, lo, hi, q, dense):
    """The design rows (as :func:`basis_rows`, with the columns wrapped for ``mode``) and,
    where ``dense``, A^T A and A^T q (summed as :func:`_normal_kernel` sums them): one kernel
    instead of the basis array, the columns' temporaries and their Python passes.

    PERIODIC (0) wraps the columns modulo ``n``; the clamped modes clip ``u`` to
    ``[lo, hi]``, and LOOP (2) folds the last column onto the first."""
    m = len(u)
    vals = np.empty((m, k + 1))
    cols = np.empty((m, k + 1), np.int64)
    left = np.empty(k + 1)
    right = np.empty(k + 1)
    s = k
    for r in range(m):
        x = min(max(u[r], lo), hi)
        s = _step_span(t, k, x, s)
        if k == 3:
            vals[r, 0], vals[r, 1], vals[r, 2], vals[r, 3] = _cubic(x, t, s)
        else:
            vals[r, 0] = 1.0
            _raise_degree(x, t, s, 1, k, vals[r], left, right)
        for i in range(k + 1):
            c = s - k + i
            while mode == 0 and c >= n:  # a subtraction or so: no integer division
                c -= n
            cols[r, i] = 0 if mode == 2 and c == n else c
    if not dense:
        return vals, cols, np.zeros((0, 0)), np.zeros((0, q.shape[1]))
    if k == 3 and n >= 4 and q.shape[1] == 2:  # a row's four columns distinct
        ata, atq = _normal_runs(vals, cols, q, n)
    else:
        ata, atq = _normal_kernel(vals, cols, q, n)
    return vals, cols, ata, atq


@njit(cache=True)
def _normal_runs(vals, cols, q, n):
    """:func:`_normal_kernel` for cubic rows whose four columns are distinct, sum for sum
    (each entry still gets its rows' terms in row order), but a run of rows on one knot
    span at a time, with the sums of a column of its block in registers: six independent
    additions a row instead of a chain of scattered ones through memory."""
    ata = np.zeros((n, n))
    atq = np.zeros((n, 2))
    m = vals.shape[0]
    r0 = 0
    while r0 < m:
        r1 = r0 + 1
        while r1 < m and cols[r1, 0] == cols[r0, 0] and cols[r1, 3] == cols[r0, 3]:
            r1 += 1
        c0, c1, c2, c3 = cols[r0, 0], cols[r0, 1], cols[r0, 2], cols[r0, 3]
        for i in range(4):
            ci = cols[r0, i]
            a0, a1, a2, a3 = ata[ci, c0], ata[ci, c1], ata[ci, c2], ata[ci, c3]
            qx, qy = atq[ci, 0], atq[ci, 1]
            for r in range(r0, r1):
                vi = vals[r, i]
                qx += vi * q[r, 0]
                qy += vi * q[r, 1]
                a0 += vi * vals[r, 0]
                a1 += vi * vals[r, 1]
                a2 += vi * vals[r, 2]
                a3 += vi * vals[r, 3]
            ata[ci, c0], ata[ci, c1], ata[ci, c2], ata[ci, c3] = a0, a1, a2, a3
            atq[ci, 0], atq[ci, 1] = qx, qy
        r0 = r1
    return ata, atq


@njit(cache=True)
def _normal_kernel(vals, cols, q, n):
    """Dense A^T A (n, n) and A^T q from the design rows: a scatter-add, one pass."""
    ata = np.zeros((n, n))
    atq = np.zeros((n, q.shape[1]))
    for r in range(vals.shape[0]):
        for i in range(vals.shape[1]):
            ci, vi = cols[r, i], vals[r, i]
            for d in range(q.shape[1]):
                atq[ci, d] += vi * q[r, d]
            for j in range(vals.shape[1]):
                ata[ci, cols[r, j]] += vi * vals[r, j]
    return ata, atq


@njit(cache=True)
def _apply(vals, cols, c):
    """(m, d) float64: the curve at the samples, A @ c from the design rows."""
    out = np.zeros((vals.shape[0], c.shape[1]))
    for r in range(vals.shape[0]):
        for i in range(vals.shape[1]):
            for d in range(c.shape[1]):
                out[r, d] += vals[r, i] * c[cols[r, i], d]
    return out


@njit(cache=True)
def _add_penalty(ata, closed, scale, ridge):
    """ata += scale D^T D + ridge I, D the control polygon's second differences."""
    n = ata.shape[0]
    w = (1.0, -2.0, 1.0)
    for i in range(n if closed else n - 2):
        for a in range(3):
            for b in range(3):
                ata[(i + a) % n, (i + b) % n] += scale * w[a] * w[b]
    for i in range(n):
        ata[i, i] += ridge


def _penalty(n, closed):
    """(n, n) second-difference penalty D^T D on the control polygon."""
    i = np.arange(n if closed else n - 2)
    idx = np.stack([i, i + 1, i + 2], axis=1) % n
    w = np.array([1.0, -2.0, 1.0])
    rows = np.repeat(idx, 3, axis=1).ravel()
    cols = np.tile(idx, (1, 3)).ravel()
    return sp.csr_array((np.tile(np.outer(w, w).ravel(), len(i)), (rows, cols)), shape=(n, n))


def _solve(vals, cols, n, q, closed, normal=None):
    """Least squares with a faint second-difference penalty on the control polygon.

    The penalty (1e-6 of the data term's scale) changes nothing where a span holds data, but
    keeps a span with too few samples from swinging out between them. Most curves have tens
    of control points: their normal equations are assembled by a compiled scatter-add and
    solved dense (Cholesky), where scipy.sparse's per-call overhead was most of the fit's time;
    above DENSE_MAX unknowns, sparse LU.
    """
    if n <= DENSE_MAX:
        ata, atq = normal if normal is not None else _normal_kernel(vals, cols, q, n)
        diag = np.diagonal(ata)
        _add_penalty(ata, closed, 1e-6 * diag.mean() if n >= 3 else 0.0, 1e-12 * max(diag.max(), 1e-300))
        # LAPACK's potrf / potrs as cho_factor / cho_solve call them, without their
        # per-call checks and wrappers (a third of the solve on curves of tens of unknowns)
        factor, info = dpotrf(ata, lower=0, clean=0)
        if info == 0:
            return dpotrs(factor, atq, lower=0)[0]
        return np.linalg.lstsq(ata, atq, rcond=None)[0]
    m, k1 = vals.shape
    a = sp.csr_array((vals.ravel(), cols.ravel(), np.arange(0, m * k1 + 1, k1)), shape=(m, n))
    ata = (a.T @ a).tocsc()
    ata = ata + (_penalty(n, closed).tocsc() * (1e-6 * ata.diagonal().mean()))
    ata = ata + sp.identity(n, format="csc") * (1e-12 * max(ata.diagonal().max(), 1e-300))
    return np.asarray(spsolve(ata, a.T @ q)).reshape(-1, q.shape[1])


def _polyline(q, closed, n):
    """Degree-1 B-spline through the points: exact, the fallback of last resort."""
    if len(q) == 1:
        return Contour(closed, 1, np.array([0.0, 0.0, 1.0, 1.0]), np.vstack([q, q]), 0.0, n)
    u, total = _chord_params(q, closed)
    if closed:
        knots = np.r_[u[-1] - total, u, total, total + u[1]]
        return Contour(True, 1, knots, np.vstack([q, q[:1]]), 0.0, n)
    return Contour(False, 1, np.r_[u[0], u, u[-1]], q.copy(), 0.0, n)


def fit_chain(points, closed, tolerance, degree=3, hard_tolerance=None, corner_angle=None, marks=None):
    """Approximate an ordered chain by a B-spline within ``tolerance``, as a simple curve.

    Parameters and result as for :func:`fit_chain_unchecked`. Where that fit crosses itself
    (a knot span halved again and again at a corner holds no sample, and its control point
    swings the curve back in a small loop; or the samples themselves cross where a sharp tip
    was traced), the chain is fitted again with knot spans no shorter than half the sample
    spacing, then with the samples' own small loops cut (:func:`cut_loops`, loops of less
    than LOOP_AREA hard_tolerance^2), and last as the polyline through those samples. A fit
    that is simple the first time is returned as it is if within ``tolerance``; over it, the
    second fit where that one is simple, a cubic and nearer.
    """
    first = fit_chain_unchecked(points, closed, tolerance, degree, hard_tolerance, corner_angle, marks)
    check = CHECK_SPACING * (hard_tolerance or 5 * tolerance)
    simple = is_simple(first, check)
    if simple and first.max_error <= tolerance:
        return first
    q = np.asarray(points, np.float64)
    spacing = float(np.median(np.linalg.norm(np.diff(q, axis=0), axis=1))) if len(q) > 1 else 0.0
    args = (closed, tolerance, degree, hard_tolerance, corner_angle)
    second = fit_chain_unchecked(q, *args, marks, min_span=0.5 * spacing)
    # a simple first fit over its tolerance (within the hard one) gives way to a nearer one
    # (soapbox.stp z 10.45: 0.036 mm where the spans no shorter than half the spacing reach
    # 0.009 mm)
    if simple and not (second.degree > 1 and second.max_error < first.max_error and is_simple(second, check)):
        return first
    if is_simple(second, check):
        return second
    area = LOOP_AREA * (hard_tolerance or 5 * tolerance) ** 2
    cut, keep = cut_loops(q, closed, area)
    cut_marks = None if marks is None else np.asarray(marks, np.int8)[keep]
    third = fit_chain_unchecked(cut, *args, cut_marks, min_span=0.5 * spacing)
    if is_simple(third, check):
        return third
    plain = _polyline(_distinct(cut, closed), closed, len(q))
    return plain if is_simple(plain, check) else first


LOOP_AREA = tol.fit.loop_area
CHECK_SPACING = tol.fit.check_spacing
CHECK_PER_SPAN = tol.fit.check_per_span


def check_points(contour, spacing):
    """(k, 2) points of a contour for a crossing test: every ``spacing`` (parameters are chord
    lengths, mm) and CHECK_PER_SPAN in each knot span, where a short span's loop would slip
    between evenly spaced points; a closed curve's closing point left out."""

    k = contour.degree
    t = np.asarray(contour.knots, np.float64)
    t0, t1 = t[k], t[-k - 1]
    if not t1 > t0:  # a curve of one point
        return np.asarray(contour.control_points, np.float64)[:1]
    count = int(np.clip((t1 - t0) / max(spacing, 1e-12), 16, 400000))
    ok, per_span, even = _check_params(t, k, CHECK_PER_SPAN, count)
    if not ok:  # knots out of order: numpy's own way
        inner = np.unique(t[(t >= t0) & (t <= t1)])
        frac = np.linspace(0.0, 1.0, CHECK_PER_SPAN, endpoint=False)
        per_span = (inner[:-1, None] + frac * np.diff(inner)[:, None]).ravel()
        even = np.linspace(t0, t1, count)  # ends at t1 exactly
    ctrl = np.ascontiguousarray(contour.control_points, np.float64)
    ok, pts = _check_merged(per_span, even, t, k, ctrl, SAME_POINT)
    if not ok:  # not both sorted (rounding in a knot span of a few ulps): sort them
        pts = _check_kernel(np.unique(np.concatenate((per_span, even))), t, k, ctrl, SAME_POINT)
    # the closing repeat as _distinct tests it
    if contour.closed and len(pts) > 1 and np.linalg.norm(pts[0] - pts[-1]) <= SAME_POINT:
        pts = pts[:-1]
    return pts


@njit(cache=True)
def _check_kernel(u, t, k, ctrl, same):
    """The curve at ``u`` (as :func:`_apply` of :func:`basis_rows`, sum for sum), less the
    points within ``same`` of the one before (as :func:`_distinct`): one pass instead of
    five whole-array temporaries."""
    vals, first = basis_rows(u, t, k)
    out = np.empty((len(u), ctrl.shape[1]))
    n = 0
    lx = ly = 0.0
    for r in range(len(u)):
        px = 0.0
        py = 0.0
        for i in range(k + 1):
            px += vals[r, i] * ctrl[first[r] + i, 0]
            py += vals[r, i] * ctrl[first[r] + i, 1]
        if r > 0:
            dx, dy = px - lx, py - ly
            keep = np.sqrt(dx * dx + dy * dy) > same
        else:
            keep = True
        lx, ly = px, py
        if keep:
            out[n, 0], out[n, 1] = px, py
            n += 1
    return out[:n]


@njit(cache=True)
def _check_params(t, k, per, count):
    """(ok, per_span, even): the parameters :func:`check_points` tests, as numpy makes them
    (``per`` a knot span, ``np.linspace(0, 1, per, endpoint=False)`` of it from each distinct
    knot of the base interval; and ``np.linspace(t0, t1, count)``), value for value, in one
    call instead of eight numpy passes. Not ok (nothing made) where the knots are out of
    order."""
    nt = len(t)
    for i in range(1, nt):
        if t[i] < t[i - 1]:
            return False, np.empty(0), np.empty(0)
    t0, t1 = t[k], t[nt - k - 1]
    inner = np.empty(nt)
    ni = 0
    for x in t:
        if t0 <= x <= t1 and (ni == 0 or x != inner[ni - 1]):
            inner[ni] = x
            ni += 1
    step = 1.0 / per
    per_span = np.empty((ni - 1) * per)
    for i in range(ni - 1):
        d = inner[i + 1] - inner[i]
        for j in range(per):
            per_span[i * per + j] = inner[i] + (j * step + 0.0) * d
    step = (t1 - t0) / (count - 1)
    if step == 0:
        return False, np.empty(0), np.empty(0)
    even = np.empty(count)
    for i in range(count - 1):
        even[i] = i * step + t0
    even[count - 1] = t1
    return True, per_span, even


@njit(cache=True)
def _check_merged(a, b, t, k, ctrl, same):
    """:func:`_check_kernel` at ``np.unique(np.concatenate((a, b)))`` for sorted ``a`` and
    ``b``, merged as it goes: no sort of the millions of parameters, no basis array, and the
    knot span found by stepping on from the last one. Returns (False, empty) where ``a`` or
    ``b`` is not sorted."""
    for arr in (a, b):
        for i in range(1, len(arr)):
            if arr[i] < arr[i - 1]:
                return False, np.empty((0, ctrl.shape[1]))
    out = np.empty((len(a) + len(b), ctrl.shape[1]))
    row, left, right = np.empty(k + 1), np.empty(k + 1), np.empty(k + 1)
    n, s, i, j, last_s = 0, k, 0, 0, len(t) - k - 2
    lx = ly = prev = 0.0
    started = False
    while i < len(a) or j < len(b):
        if j >= len(b) or (i < len(a) and a[i] <= b[j]):
            x = a[i]
            i += 1
        else:
            x = b[j]
            j += 1
        if started and x == prev:  # a repeat, as np.unique drops it
            continue
        while s < last_s and t[s + 1] <= x:
            s += 1
        if k == 3:
            row[0], row[1], row[2], row[3] = _cubic(x, t, s)
        else:
            row[0] = 1.0
            _raise_degree(x, t, s, 1, k, row, left, right)
        px = 0.0
        py = 0.0
        for m in range(k + 1):
            px += row[m] * ctrl[s - k + m, 0]
            py += row[m] * ctrl[s - k + m, 1]
        dx, dy = px - lx, py - ly
        if not started or np.sqrt(dx * dx + dy * dy) > same:
            out[n, 0], out[n, 1] = px, py
            n += 1
        lx, ly, prev, started = px, py, x, True
    return True, out[:n]


SAME_POINT = tol.fit.same_point


def _distinct(pts, closed):
    """Points without consecutive repeats (nor a closing repeat of the first when closed)."""
    keep = np.r_[True, np.linalg.norm(np.diff(pts, axis=0), axis=1) > SAME_POINT]
    pts = pts[keep]
    if closed and len(pts) > 1 and np.linalg.norm(pts[0] - pts[-1]) <= SAME_POINT:
        pts = pts[:-1]
    return pts


def is_simple(contour, spacing):
    """Whether a contour does not cross or touch itself, tested on :func:`check_points`."""
    pts = check_points(contour, spacing)
    if contour.closed:
        # the ring's coordinates as LinearRing(pts) closes them; given closed, shapely copies
        # them as a block (5 ns a point against 30 where it closes them itself)
        return len(pts) >= 3 and bool(shapely.is_simple(shapely.linearrings(np.vstack([pts, pts[:1]]))))
    return len(pts) < 2 or bool(shapely.LineString(pts).is_simple)


def cut_loops(q, closed, max_area, rounds=64):
    """The chain with its small self-crossing loops cut out.

    Where two chords of the chain cross, the samples between them on the side enclosing less
    than ``max_area`` (a tip traced past itself, a junction's zigzag) are replaced by the
    crossing point. Larger loops (two lobes of a figure eight) are left.

    Returns
    -------
    q : (m', 2) float64
    keep : (m',) int64
        For each output sample, the input sample it stands for (the one before a crossing).
    """
    q = np.asarray(q, np.float64)
    keep = np.arange(len(q))
    for _ in range(rounds):
        n = len(q)
        if n < 4:
            break
        ends = np.arange(n) if closed else np.arange(n - 1)
        segs = shapely.linestrings(np.stack([q[ends], q[(ends + 1) % n]], axis=1))
        a, b = shapely.STRtree(segs).query(segs, predicate="intersects")
        # chords next to each other share an end (the last and the first too, when closed)
        pairs = (a < b) & (b - a > 1) & ((b - a < n - 1) | (not closed))
        if not pairs.any():
            break
        cut = None
        for i, j in zip(a[pairs], b[pairs]):
            x = shapely.get_coordinates(shapely.intersection(segs[i], segs[j]))
            if not len(x):
                continue
            inner = np.arange(i + 1, j + 1)  # the samples between the two chords
            outer = np.arange(j + 1, i + n + 1) % n
            for side in (inner, outer) if closed else (inner,):
                loop = np.vstack([x[:1], q[side]])
                if len(side) < n - 2 and abs(shoelace_area(loop)) < max_area:
                    if cut is None or len(side) < len(cut[0]):
                        cut = (side, x[0])
        if cut is None:
            break
        side, x = cut
        mask = np.ones(n, bool)
        mask[side] = False
        at = int(side[0])
        q = np.insert(q, at, x, axis=0)
        keep = np.insert(keep, at, keep[(at - 1) % n])
        mask = np.insert(mask, at, True)
        q, keep = q[mask], keep[mask]
    return q, keep




def fit_chain_unchecked(points, closed, tolerance, degree=3, hard_tolerance=None, corner_angle=None, marks=None,
                        min_span=0.0):
    """Approximate an ordered chain by a B-spline within ``tolerance``.

    Parameters
    ----------
    points : (m, 2) float64
        Ordered samples, mm.
    closed : bool
        The chain wraps around: a periodic curve, or, where it has corners, a clamped curve
        that starts and ends at a corner.
    tolerance : float
        Bound on max |Q_i - C(u_i)|, mm.
    degree : int
    hard_tolerance : float, optional
        Where noise in the samples keeps ``tolerance`` out of reach with a reasonable count of
        knots, the best fit is still accepted if it is within this bound; otherwise (and by
        default) the chain falls back to its polyline.
    corner_angle : float, optional
        Degrees; turns sharper than this are kept as corners (knots of full multiplicity)
        instead of being rounded off. None: no corner detection.
    marks : (m,) int8, optional
        :class:`Mark` per sample, what the slicing knows of the faces (see
        :mod:`pointslice.slicing.corners`): ARC on a fillet's arc, where no corner is made;
        FIXED at its ends (the tangent points) and at the feet of a step, corners left where
        they are; CREASE where two faces meet at an angle too small for ``corner_angle``, a
        corner all the same.
    min_span : float, optional
        Knot spans are not halved below this length (mm): a span holding no sample only
        lets the curve swing.

    Returns
    -------
    Contour
    """
    if marks is not None and np.any(np.asarray(marks) == Mark.CREASE):
        # a crease's corner can leave a neighbouring corner's spans unable to settle (they
        # swing out further as knots are added): then the fit without the creases' corners
        first = _fit_chain(points, closed, tolerance, degree, hard_tolerance, corner_angle, marks, min_span)
        if first.degree > 1 and first.max_error <= tolerance:
            return first
        plain = np.where(np.asarray(marks) == Mark.CREASE, Mark.NONE, marks).astype(np.int8)
        second = _fit_chain(points, closed, tolerance, degree, hard_tolerance, corner_angle, plain, min_span)
        if first.degree > 1 and (second.degree == 1 or first.max_error <= second.max_error):
            return first
        return second
    return _fit_chain(points, closed, tolerance, degree, hard_tolerance, corner_angle, marks, min_span)


def _fit_chain(points, closed, tolerance, degree, hard_tolerance, corner_angle, marks, min_span=0.0):
    q = np.asarray(points, dtype=np.float64)
    n_in = len(q)
    # drop repeated consecutive samples: they carry no shape and break chord parameters
    keep = np.concatenate(([True], np.any(np.diff(q, axis=0) != 0, axis=1)))
    q = q[keep]
    if closed and len(q) > 1 and np.all(q[0] == q[-1]):
        q = q[:-1]
    marks = None if marks is None else np.asarray(marks, np.int8)[keep][: len(q)]
    if len(q) < 2 * degree + 2:
        return _polyline(q, closed, n_in)
    corners = find_corners(q, closed, corner_angle) if degree > 1 else np.zeros(0, np.int64)
    if marks is not None and marks.any():
        m = len(q)
        placed = (marks == Mark.ARC) | (marks == Mark.FIXED)
        corners = corners[~(placed[corners] | placed[(corners - 1) % m] | placed[(corners + 1) % m])]
        crease = np.nonzero(marks == Mark.CREASE)[0]
        if not closed:
            crease = crease[(crease > 0) & (crease < m - 1)]
        corners = np.unique(np.r_[corners, crease if degree > 1 else []]).astype(np.int64)
    if len(corners):
        q = _sharpen(q, corners, closed)
    if marks is not None and (marks == Mark.FIXED).any():
        ends = np.nonzero(marks == Mark.FIXED)[0]
        if not closed:
            ends = ends[(ends > 0) & (ends < len(q) - 1)]
        corners = np.unique(np.r_[corners, ends]).astype(np.int64)
    mode = FitMode.PERIODIC if closed else FitMode.OPEN
    if closed and len(corners):
        # start at a corner and come back to it: the ends meet there, sharp
        q = np.vstack([np.roll(q, -corners[0], axis=0), q[corners[0] : corners[0] + 1]])
        corners = (corners - corners[0])[1:]
        mode = FitMode.LOOP
    if mode != FitMode.PERIODIC and len(corners) + (mode == FitMode.LOOP):
        q, corners = _densify_at_corners(q, corners, mode == FitMode.LOOP)
    u, total = _chord_params(q, mode == FitMode.PERIODIC)
    if total <= 0:
        return _polyline(q[:1], closed, n_in)
    corner_u = u[corners]
    base = np.unique(np.concatenate((_complexity_knots(q, u, total, mode == FitMode.PERIODIC, None), corner_u)))
    if len(corner_u):
        base = _clear_corners(base, np.r_[corner_u, [0.0, total] if mode == FitMode.LOOP else []], u)
    if min_span > 0:
        base = _spread_knots(base, np.concatenate((corner_u, [0.0, total])), min_span)
    best = None
    for _ in range(MAX_ROUNDS):
        vals, cols, n, t, normal = _design(u, base, degree, mode, corner_u, q)
        c = _solve(vals, cols, n, q, mode == FitMode.PERIODIC, normal)
        # between samples too: the curve at mid-parameters against the chord between them
        # (catches a swing out of a span that its samples alone would not show)
        err = _fit_error(vals, cols, c, q, u, total, t, degree, mode, corners)
        worst = float(err.max())
        if best is None or worst < best[0]:
            best = (worst, t, c)
        if worst <= tolerance:
            break
        bad = np.unique(np.searchsorted(base, u[err > tolerance], side="right") - 1)
        bad = bad[(bad >= 0) & (bad < len(base) - 1)]
        bad = bad[base[bad + 1] - base[bad] >= 2 * min_span]
        if not len(bad):
            break
        mids = 0.5 * (base[bad] + base[bad + 1])
        base = np.unique(np.concatenate((base, mids)))
        if len(base) - 1 > len(q) // 4:
            break
    worst, t, c = best
    if worst <= max(tolerance, hard_tolerance or 0.0):
        if mode == FitMode.PERIODIC:
            c = np.vstack([c, c[:degree]])
        elif mode == FitMode.LOOP:
            c = np.vstack([c, c[:1]])
        return Contour(closed, degree, t, c, worst, n_in)
    return _polyline(q[:-1] if mode == FitMode.LOOP else q, closed, n_in)


def warm_up():
    """Compile (or load from numba's cache) the fit's kernels by fitting a small circle."""
    t = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    curve = fit_chain(np.column_stack([np.cos(t), np.sin(t)]), True, 1e-3, 3, hard_tolerance=1e-2, corner_angle=40.0)
    curve.sample(count=16)  # the contours' own evaluation (nesting, export)
    # the fallbacks a run seldom takes (unsorted check parameters; rows with a repeated column)
    u = np.ascontiguousarray(np.linspace(curve.knots[3], curve.knots[-4], 8))
    ctrl = np.ascontiguousarray(curve.control_points, np.float64)
    _check_kernel(u, np.asarray(curve.knots, np.float64), 3, ctrl, SAME_POINT)
    vals, cols, n, _, _ = _design(u, np.linspace(0.0, 1.0, 5), 3, FitMode.PERIODIC)
    _normal_kernel(vals, cols, np.zeros((len(u), 2)), n)
