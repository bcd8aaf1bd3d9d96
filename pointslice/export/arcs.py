"""Circular arcs (G2/G3) and lines fitted to a dense path within a tolerance.

The walls of a layer are offsets of its exact B-spline contours, sampled densely (points on
the offset curve every 0.05 mm or closer). :func:`fit_arcs` covers such a path greedily by
the longest pieces that stay within ``tol`` of every sample they span:

- a line where every sample lies within ``tol`` of the chord (straight stretches);
- else the circle through the piece's ends and its middle sample, where every sample lies
  within ``tol`` of it (| |p - c| - r | <= tol), so does every chord between two samples
  (its point nearest the centre: sparse samples on a straight stretch fit any circle
  through three of them), and the samples run around the centre in one direction, less
  than 1.9 pi in all (so that the arc is not ambiguous and is the way the samples go);
- else the piece is cut shorter (found by doubling, then bisection on its end).

A piece of two samples is always a line, so every path is covered. Compiled with numba: a
teapot layer's walls (tens of thousands of samples) take a few milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

#: A circle larger than this (mm) is taken as a line.
MAX_RADIUS = 1.0e4
#: Most an arc may turn, radians (a full turn would make G2/G3 ambiguous).
MAX_SWEEP = 1.9 * math.pi


@dataclass(frozen=True, eq=False)
class PathPieces:
    """A path as lines and arcs.

    Attributes
    ----------
    end : (m,) int64
        Index of each piece's last sample (the first piece starts at sample 0, each other
        at the end of the one before).
    arc : (m,) bool
        True for an arc, False for a line.
    centre : (m, 2) float64
        The arc's centre (NaN for a line).
    ccw : (m,) bool
        True: the arc turns counter-clockwise (G3); False: clockwise (G2).
    """

    end: np.ndarray
    arc: np.ndarray
    centre: np.ndarray
    ccw: np.ndarray


@njit(cache=True)
def _line_ok(p, i, j, tol):
    ax, ay = p[i, 0], p[i, 1]
    dx, dy = p[j, 0] - ax, p[j, 1] - ay
    ll = dx * dx + dy * dy
    for k in range(i + 1, j):
        qx, qy = p[k, 0] - ax, p[k, 1] - ay
        if ll > 0:
            t = min(max((qx * dx + qy * dy) / ll, 0.0), 1.0)
        else:
            t = 0.0
        ex, ey = qx - t * dx, qy - t * dy
        if ex * ex + ey * ey > tol * tol:
            return False
    return True


@njit(cache=True)
def _arc_ok(p, i, j, tol, out):
    """Does the circle through p[i], p[(i+j)//2], p[j] hold every sample within tol, in one
    turning direction? Writes (cx, cy, ccw) into ``out``."""
    m = (i + j) // 2
    ax, ay = p[i, 0], p[i, 1]
    bx, by = p[m, 0] - ax, p[m, 1] - ay
    cx, cy = p[j, 0] - ax, p[j, 1] - ay
    d = 2.0 * (bx * cy - by * cx)
    if d == 0.0:
        return False
    b2, c2 = bx * bx + by * by, cx * cx + cy * cy
    ux = (cy * b2 - by * c2) / d
    uy = (bx * c2 - cx * b2) / d
    r = math.sqrt(ux * ux + uy * uy)
    if r > MAX_RADIUS:
        return False
    ox, oy = ax + ux, ay + uy
    s = 1.0 if d > 0 else -1.0  # +1: counter-clockwise
    sweep = 0.0
    px, py = p[i, 0] - ox, p[i, 1] - oy
    for k in range(i + 1, j + 1):
        qx, qy = p[k, 0] - ox, p[k, 1] - oy
        if abs(math.sqrt(qx * qx + qy * qy) - r) > tol:
            return False
        cr = px * qy - py * qx
        if cr * s <= 0.0:
            return False
        # the path between two samples is their chord: its point nearest the centre lies
        # furthest inside the circle (the ends are checked already)
        ex, ey = qx - px, qy - py
        ee = ex * ex + ey * ey
        if ee > 0.0:
            t = min(max(-(px * ex + py * ey) / ee, 0.0), 1.0)
            fx, fy = px + t * ex, py + t * ey
            if r - math.sqrt(fx * fx + fy * fy) > tol:
                return False
        sweep += math.atan2(abs(cr), px * qx + py * qy)
        px, py = qx, qy
    if sweep > MAX_SWEEP:
        return False
    out[0], out[1], out[2] = ox, oy, s
    return True


#: what :func:`_piece` found the samples i..j to be
MISS, LINE, ARC = 0, 1, 2


@njit(cache=True)
def _piece(p, i, j, tol, buf):
    """Whether samples i..j fit one line (preferred) or one arc (its centre and sense in
    ``buf``) within ``tol``: MISS, LINE or ARC."""
    if _line_ok(p, i, j, tol):
        return LINE
    if _arc_ok(p, i, j, tol, buf):
        return ARC
    return MISS


@njit(cache=True, nogil=True)  # the layers are planned on other threads meanwhile
def _fit(p, tol):
    n = len(p)
    ends = np.empty(n, np.int64)
    arcs = np.zeros(n, np.bool_)
    cen = np.full((n, 2), np.nan)
    ccw = np.zeros(n, np.bool_)
    buf = np.zeros(3)
    best = np.zeros(3)
    m = 0
    i = 0
    while i < n - 1:
        good, good_arc = i + 1, False
        step = 2
        bad = -1
        # doubling: the longest piece that fits, then bisection between it and the first miss
        while True:
            j = min(i + step, n - 1)
            kind = _piece(p, i, j, tol, buf)
            if kind == MISS:
                bad = j
                break
            good, good_arc = j, kind == ARC
            if good_arc:
                best[:] = buf
            if j == n - 1:
                break
            step *= 2
        if bad > 0:
            lo, hi = good, bad
            while hi - lo > 1:
                j = (lo + hi) // 2
                kind = _piece(p, i, j, tol, buf)
                if kind == MISS:
                    hi = j
                    continue
                lo, good_arc = j, kind == ARC
                if good_arc:
                    best[:] = buf
            good = lo
        # the arc found last may belong to a shorter end: refit at the chosen one
        if good_arc and not _arc_ok(p, i, good, tol, best):
            good_arc = False
            good = i + 1
        if not good_arc and good > i + 1 and not _line_ok(p, i, good, tol):
            good = i + 1
        ends[m] = good
        arcs[m] = good_arc
        if good_arc:
            cen[m, 0], cen[m, 1] = best[0], best[1]
            ccw[m] = best[2] > 0
        m += 1
        i = good
    return ends[:m], arcs[:m], cen[:m], ccw[:m]


def fit_arcs(points, tol):
    """Lines and arcs along ``points`` within ``tol`` of every point.

    Parameters
    ----------
    points : (k, 2) float64
        The path's samples in order (a closed loop repeats its first point at the end).
    tol : float
        Most a sample may lie from the piece that spans it, mm.

    Returns
    -------
    PathPieces
    """
    p = np.ascontiguousarray(points, np.float64)
    if len(p) < 2:
        return PathPieces(np.zeros(0, np.int64), np.zeros(0, bool), np.zeros((0, 2)), np.zeros(0, bool))
    return PathPieces(*_fit(p, float(tol)))


@njit(cache=True, nogil=True)
def _fit_many(p, offsets, tol):
    """:func:`_fit` of each path ``p[offsets[k]:offsets[k + 1]]``, one after the other: the
    pieces' ends index ``p``; how many pieces each path has."""
    n = len(offsets) - 1
    ends = np.empty(len(p), np.int64)
    arcs = np.zeros(len(p), np.bool_)
    cen = np.full((len(p), 2), np.nan)
    ccw = np.zeros(len(p), np.bool_)
    counts = np.zeros(n, np.int64)
    m = 0
    for k in range(n):
        if offsets[k + 1] - offsets[k] < 2:
            continue
        e, a, c, w = _fit(np.ascontiguousarray(p[offsets[k]:offsets[k + 1]]), tol)
        counts[k] = len(e)
        ends[m:m + len(e)] = e + offsets[k]
        arcs[m:m + len(e)], cen[m:m + len(e)], ccw[m:m + len(e)] = a, c, w
        m += len(e)
    return ends[:m], arcs[:m], cen[:m], ccw[:m], counts


def fit_arcs_many(points, offsets, tol):
    """:func:`fit_arcs` of several paths in one call (the walls of a layer).

    Parameters
    ----------
    points : (N, 2) float64
        The paths' samples one after the other.
    offsets : (n + 1,) int
        Path ``k`` is ``points[offsets[k]:offsets[k + 1]]``.
    tol : float

    Returns
    -------
    pieces : PathPieces
        Every path's pieces one after the other, ``end`` indexing ``points``.
    counts : (n,) int64
        How many pieces each path has (none for a path of fewer than 2 samples).
    """
    p = np.ascontiguousarray(points, np.float64)
    ends, arcs, cen, ccw, counts = _fit_many(p, np.asarray(offsets, np.int64), float(tol))
    return PathPieces(ends, arcs, cen, ccw), counts


def arc_sweep(start, end, centre, ccw):
    """Signed turn (radians) from ``start`` to ``end`` about ``centre`` in the G2/G3 sense:
    in (0, 2 pi) counter-clockwise, in (-2 pi, 0) clockwise; arrays of (m, 2) or (2,)."""
    a0 = np.arctan2(start[..., 1] - centre[..., 1], start[..., 0] - centre[..., 0])
    a1 = np.arctan2(end[..., 1] - centre[..., 1], end[..., 0] - centre[..., 0])
    d = np.mod(a1 - a0, 2 * np.pi)
    return np.where(ccw, d, d - 2 * np.pi)
