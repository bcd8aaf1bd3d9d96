"""B-splines as Bezier segments, exactly, by knot insertion.

Every interior knot of the (clamped) curve is raised to multiplicity ``degree``; the control
points then fall into groups of ``degree + 1`` sharing their ends, each the Bezier form of one
knot span. No approximation: the segments are the same polynomial pieces.
"""

from __future__ import annotations

import numpy as np

from .dxf import clamped


def bezier_segments(contour):
    """(m, degree + 1, 2) float64: the Bezier control points of each knot span of the base
    interval, in order (a closed contour's from its seam)."""
    from scipy.interpolate import BSpline, insert

    t, c, p = clamped(contour)
    spl = BSpline(t, c, p)
    inner = np.unique(t[p + 1: len(t) - p - 1])
    for x in inner:
        have = int(np.sum(spl.t == x))
        if have < p:
            spl = insert(x, spl, m=p - have)
    ctrl = np.asarray(spl.c)[: len(spl.t) - p - 1]
    m = (len(ctrl) - 1) // p
    return ctrl[np.arange(m)[:, None] * p + np.arange(p + 1)]


#: SVG path command for a Bezier segment of each degree.
SVG_COMMAND = {1: "L", 2: "Q", 3: "C"}


def svg_path(segments, closed, transform, digits=7):
    """An SVG path ``d`` for Bezier segments of degree 1 to 3 (absolute commands).

    Parameters
    ----------
    segments : (m, p + 1, 2)
    transform : callable
        (k, 2) -> (k, 2), applied to the control points (affine maps keep Beziers exact).
    """
    p = segments.shape[1] - 1
    cmd = SVG_COMMAND[p]
    pts = transform(segments.reshape(-1, 2)).reshape(segments.shape).tolist()
    f = f"{{:.{digits}f}}"

    def xy(q):
        return f"{f.format(q[0])} {f.format(q[1])}"

    out = [f"M {xy(pts[0][0])}"]
    out += [f"{cmd} " + " ".join(xy(q) for q in seg[1:]) for seg in pts]
    if closed:
        out.append("Z")
    return " ".join(out)
