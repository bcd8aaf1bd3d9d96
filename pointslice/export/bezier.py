"""B-splines as Bezier segments, exactly, from the blossom (polar form) of each knot span.

The Bezier control points of the span [a, b] are the curve's blossom at (a, ..., a, b, ..., b)
(a taken degree - j times for the j-th point): what raising every interior knot to
multiplicity ``degree`` by knot insertion gives, computed for all spans at once by de Boor's
recursion with the blossom's arguments in place of the one parameter. No approximation: the
segments are the same polynomial pieces.
"""

from __future__ import annotations

import numpy as np


def bezier_segments(contour):
    """(m, degree + 1, 2) float64: the Bezier control points of each knot span of the base
    interval, in order (a closed contour's from its seam)."""
    p = int(contour.degree)
    t = np.asarray(contour.knots, np.float64)
    ctrl = np.asarray(contour.control_points, np.float64)
    span = np.arange(p, len(t) - p - 1)
    span = span[t[span + 1] > t[span]]  # the spans of the base interval that have length
    if len(span) == 0:
        return np.repeat(ctrl[:1], p + 1, axis=0)[None]
    j = np.arange(p + 1)
    # d[s, k, j]: the span's p + 1 control points, once for each of its Bezier points k
    d = np.repeat(ctrl[span[:, None] - p + j][:, None], p + 1, axis=1)
    a, b = t[span][:, None], t[span + 1][:, None]
    for r in range(1, p + 1):
        # level r of de Boor's recursion takes the blossom's r-th argument: a for the
        # first p - k levels of Bezier point k, b after
        u = np.where(r <= p - j[None], a, b)[:, :, None]  # (m, k, 1)
        jj = np.arange(r, p + 1)
        lo = t[span[:, None] - p + jj]  # (m, p + 1 - r)
        hi = t[span[:, None] + 1 + jj - r]
        alpha = ((u - lo[:, None]) / (hi - lo)[:, None])[..., None]
        d[:, :, r:] = (1 - alpha) * d[:, :, r - 1:-1] + alpha * d[:, :, r:]
    return d[:, :, p]


#: SVG path command for a Bezier segment of each degree.
SVG_COMMAND = {1: "L", 2: "Q", 3: "C"}


def svg_path(segments, closed, transform, digits=7):
    """An SVG path ``d`` for Bezier segments of degree 1 to 3 (absolute commands).

    The numbers are written by :func:`.text.format_rows`, a whole path at once: the text of
    Python's ``f"{v:.7f}"`` a number, 3x faster than formatting each.

    Parameters
    ----------
    segments : (m, p + 1, 2)
    transform : callable
        (k, 2) -> (k, 2), applied to the control points (affine maps keep Beziers exact).
    """
    from .text import format_rows

    m, n = segments.shape[:2]
    pts = np.asarray(transform(segments.reshape(-1, 2)), np.float64).reshape(m, n, 2)
    head = format_rows([b"M ", b" ", b""], pts[:1, 0], (digits, digits))
    # " C x1 y1 x2 y2 x3 y3" a segment: its control points after the first
    cmd = b" %s " % SVG_COMMAND[n - 1].encode()
    body = format_rows([cmd] + [b" "] * (2 * n - 3) + [b""], pts[:, 1:].reshape(m, -1), (digits,) * (2 * n - 2))
    return (head + body + (b" Z" if closed else b"")).decode("ascii")
