"""DXF with real SPLINE entities, one DXF layer per slice, in millimetres ($INSUNITS 4).

A closed contour is a periodic B-spline; DXF readers differ on periodic splines (ezdxf's
drawing add-on and LibreCAD draw a loop at the seam of one written with unclamped knots), so
each closed curve is written clamped at its seam: the same curve, its base interval's end
knots raised to full multiplicity by knot insertion (scipy), so every reader evaluates it as
an ordinary open spline that starts and ends at the seam point.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
from numba import njit

from ..errors import require
from .atomic import atomic_write

#: $INSUNITS code for millimetres.
DXF_MILLIMETRES = 4


def clamped(contour):
    """(knots, control points, degree) of a contour as a clamped B-spline over its base
    interval: the same curve, unchanged for an open (already clamped) contour."""
    p = int(contour.degree)
    t = np.asarray(contour.knots, np.float64)
    ctrl = np.asarray(contour.control_points, np.float64)
    a, b = t[p], t[-p - 1]
    if np.all(t[: p + 1] == a) and np.all(t[-p - 1:] == b):
        return t, ctrl, p
    for x in (a, b):
        t, ctrl = _insert(t, np.ascontiguousarray(ctrl), p, x, p + 1 - int(np.sum(t == x)))
    i0 = int(np.flatnonzero(t == a)[0])
    i1 = int(np.flatnonzero(t == b)[-1])
    knots = t[i0: i1 + 1]
    return knots, ctrl[i0: i0 + len(knots) - p - 1], p


@njit(cache=True)
def _insert(t, c, p, x, times):
    """(knots, control points) with the knot ``x`` (one of ``t``, in the interior of the
    knot vector) inserted ``times`` times (Boehm's algorithm): compiled, as scipy's
    ``insert`` built a BSpline a call (0.3 s for the teapot's 1114 contours)."""
    for _ in range(max(times, 0)):
        k = np.searchsorted(t, x, side="right") - 1  # t[k] <= x < t[k + 1]
        s = 0
        for j in range(len(t)):
            s += t[j] == x
        out = np.empty((c.shape[0] + 1, c.shape[1]))
        out[: k - p + 1] = c[: k - p + 1]
        for i in range(k - p + 1, k - s + 1):
            alpha = (x - t[i]) / (t[i + p] - t[i])
            out[i] = (1.0 - alpha) * c[i - 1] + alpha * c[i]
        out[k - s + 1:] = c[k - s:]
        t = np.concatenate((t[: k + 1], np.array([x]), t[k + 1:]))
        c = out
    return t, c


def write_dxf(result, outdir, options):
    ezdxf = require("ezdxf", "export")

    doc = ezdxf.new("R2010", setup=False, units=DXF_MILLIMETRES)
    msp = doc.modelspace()
    for k, layer in enumerate(result.layers):
        name = f"SLICE_{k:05d}"
        doc.layers.add(name)
        for c in layer.contours:
            knots, ctrl, p = clamped(c)
            ctrl = np.column_stack([ctrl, np.full(len(ctrl), layer.z)])
            # degree as a keyword: add_spline's own default (3) would override dxfattribs
            spline = msp.add_spline(degree=p, dxfattribs={"layer": name})
            # the knots as they are (a construction tool would renormalise them to [0, 1])
            spline.control_points = ctrl
            spline.knots = knots.tolist()
    path = Path(outdir) / "layers.dxf"
    buf = io.StringIO()
    doc.write(buf)
    with atomic_write(path) as fh:
        fh.write(buf.getvalue())
    return [path]
