"""Plane geometry the stages share: the shoelace area, lines fitted through samples and
where two of them cross (the corner between two sides), and runs along a closed chain."""

from __future__ import annotations

import numpy as np


def shoelace_area(p):
    """Signed area of the closed polygon through the rows of ``p`` (k, 2): positive when
    counter-clockwise in x, y; in the points' units squared."""
    x, y = p[:, 0].astype(float), p[:, 1].astype(float)
    # np.roll(., -1) by hand: the same arrays, without roll's generic axis handling (most of
    # this function's time on a 2000-sample chain)
    return 0.5 * float(np.dot(x, np.concatenate((y[1:], y[:1]))) - np.dot(np.concatenate((x[1:], x[:1])), y))


def line_through(pts):
    """The least-squares line through points: (centre, unit direction, rms distance off it)."""
    centre = pts.mean(axis=0)
    _, sv, vt = np.linalg.svd(pts - centre)
    return centre, vt[0], sv[-1] / np.sqrt(len(pts))


def lines_through(stack):
    """:func:`line_through` of each of equally long point sets, ``stack`` (m, k, 2): one stacked
    SVD (the same LAPACK call on each, the same sums), bit for bit the one-by-one results at
    a fraction of numpy's per-call cost on a handful of points."""
    centre = stack.mean(axis=1)
    _, sv, vt = np.linalg.svd(stack - centre[:, None, :])
    rms = sv[:, -1] / np.sqrt(stack.shape[1])
    return [(centre[i], vt[i, 0], rms[i]) for i in range(len(stack))]


def line_crossing(p1, d1, p2, d2, min_sin):
    """Where the lines p1 + s d1 and p2 + t d2 (unit directions) cross: (point, |sin| of their
    angle), or None when |sin| < ``min_sin`` (nearly parallel: no corner to find)."""
    mat = np.column_stack([d1, -d2])
    sin = abs(np.linalg.det(mat))
    if sin < min_sin:
        return None
    s, _ = np.linalg.solve(mat, p2 - p1)
    return p1 + s * d1, sin


def cyclic_runs(mask):
    """Maximal runs of True in a cyclic mask (along a closed chain), as (start, length) with
    start in range(len(mask)); a run may wrap round the end."""
    n = len(mask)
    if not mask.any():
        return []
    if mask.all():
        return [(0, n)]
    first_false = int(np.argmin(mask))
    rolled = np.roll(mask, -first_false)  # starts with False: no run wraps the end
    d = np.diff(np.r_[0, rolled.astype(np.int8), 0])
    starts, ends = np.nonzero(d == 1)[0], np.nonzero(d == -1)[0]
    return [((s + first_false) % n, e - s) for s, e in zip(starts, ends)]
