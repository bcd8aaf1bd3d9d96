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

from ..errors import require
from .atomic import atomic_write

#: $INSUNITS code for millimetres.
DXF_MILLIMETRES = 4


def clamped(contour):
    """(knots, control points, degree) of a contour as a clamped B-spline over its base
    interval: the same curve, unchanged for an open (already clamped) contour."""
    from scipy.interpolate import insert

    p = int(contour.degree)
    t = np.asarray(contour.knots, float)
    ctrl = np.asarray(contour.control_points, float)
    a, b = t[p], t[-p - 1]
    ends = np.r_[t[: p + 1], t[-p - 1:]]
    if np.all(ends[: p + 1] == a) and np.all(ends[p + 1:] == b):
        return t, ctrl, p
    spl = contour.spline()
    for x in (a, b):
        have = int(np.sum(spl.t == x))
        if have < p + 1:
            spl = insert(x, spl, m=p + 1 - have)
    tt = spl.t
    i0 = int(np.flatnonzero(tt == a)[0])
    i1 = int(np.flatnonzero(tt == b)[-1])
    knots = tt[i0: i1 + 1]
    cc = np.asarray(spl.c)[i0: i0 + len(knots) - p - 1]
    return knots, cc, p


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
