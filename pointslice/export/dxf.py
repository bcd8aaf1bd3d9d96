"""DXF with real SPLINE entities, one DXF layer per slice."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import require
from .atomic import atomic_write


def write_dxf(result, outdir, options):
    ezdxf = require("ezdxf", "export")

    doc = ezdxf.new("R2010", setup=False)
    msp = doc.modelspace()
    for k, layer in enumerate(result.layers):
        name = f"SLICE_{k:05d}"
        doc.layers.add(name)
        for c in layer.contours:
            ctrl = np.column_stack([c.control_points, np.full(len(c.control_points), layer.z)])
            spline = msp.add_spline(dxfattribs={"layer": name, "degree": int(c.degree)})
            # the knots as they are (a construction tool would renormalise them to [0, 1])
            spline.control_points = ctrl
            spline.knots = [float(t) for t in c.knots]
            spline.closed = bool(c.closed)
    path = Path(outdir) / "layers.dxf"
    buf = io.StringIO()
    doc.write(buf)
    with atomic_write(path) as fh:
        fh.write(buf.getvalue())
    return [path]
