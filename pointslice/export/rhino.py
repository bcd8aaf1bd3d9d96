"""Rhino .3dm: the fitted B-splines as NURBS curves, one Rhino layer per slice."""

from __future__ import annotations

from pathlib import Path

from ..errors import PointsliceError, require
from .atomic import atomic_path


def write_3dm(result, outdir, options):
    r = require("rhino3dm", "rhino")
    f = r.File3dm()
    f.Settings.ModelUnitSystem = r.UnitSystem.Millimeters
    for k, layer in enumerate(result.layers):
        lay = r.Layer()
        lay.Name = f"slice {k:05d} z={layer.z:.4f}"
        index = f.Layers.Add(lay)
        for c in layer.contours:
            n = len(c.control_points)
            curve = r.NurbsCurve(3, False, c.degree + 1, n)
            for i, (x, y) in enumerate(c.control_points):
                curve.Points[i] = r.Point4d(float(x), float(y), float(layer.z), 1.0)
            for i, t in enumerate(c.knots[1:-1]):  # openNURBS drops the two end knots
                curve.Knots[i] = float(t)
            attr = r.ObjectAttributes()
            attr.LayerIndex = index
            f.Objects.AddCurve(curve, attr)
    path = Path(outdir) / "layers.3dm"
    with atomic_path(path) as tmp:
        if not f.Write(str(tmp), 7):
            raise PointsliceError(f"{path}: rhino3dm could not write the file")
    return [path]
