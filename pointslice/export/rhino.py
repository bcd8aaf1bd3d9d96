"""Rhino .3dm: the fitted B-splines as NURBS curves, one Rhino layer per slice."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import PointsliceError, require
from .atomic import atomic_path


def nurbs_curve(r, contour, z):
    """A contour as a non-rational ``rhino3dm.NurbsCurve`` at height ``z``.

    ``NurbsCurve.Create`` takes the control points as one list (converted in C++: 3x faster
    than setting each point), and its uniform knots are then replaced by the contour's."""
    z = float(z)
    pts = [r.Point3d(x, y, z) for x, y in np.asarray(contour.control_points, float).tolist()]
    curve = r.NurbsCurve.Create(False, int(contour.degree), pts)
    knots = curve.Knots
    for i, t in enumerate(np.asarray(contour.knots, float)[1:-1].tolist()):  # openNURBS drops the end knots
        knots[i] = t
    return curve


def write_3dm(result, outdir, options):
    r = require("rhino3dm", "rhino")
    f = r.File3dm()
    f.Settings.ModelUnitSystem = r.UnitSystem.Millimeters
    for k, layer in enumerate(result.layers):
        lay = r.Layer()
        lay.Name = f"slice {k:05d} z={layer.z:.4f}"
        attr = r.ObjectAttributes()  # copied by AddCurve: one for the layer's curves
        attr.LayerIndex = f.Layers.Add(lay)
        for c in layer.contours:
            f.Objects.AddCurve(nurbs_curve(r, c, layer.z), attr)
    path = Path(outdir) / "layers.3dm"
    with atomic_path(path) as tmp:
        if not f.Write(str(tmp), 7):
            raise PointsliceError(f"{path}: rhino3dm could not write the file")
    return [path]
