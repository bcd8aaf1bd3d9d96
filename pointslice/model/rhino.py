"""Rhino .3dm files through rhino3dm (the ``rhino`` extra): Breps, NURBS surfaces, extrusions.

rhino3dm gives each Brep face's NURBS surface, but not its 2-D trim curves; the trim loops are
rebuilt by sampling each loop's 3-D edge curves and projecting them onto the surface (closest
points, :func:`project_points`). A face whose loop runs along its domain's edges (a sphere, an
untrimmed patch) is taken as untrimmed. The file's unit system is kept on the model and
converted to millimetres on loading.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ModelError, require
from .model import Model
from .surface import Surface, project_points

_UNIT_NAMES = {
    "Millimeters": "mm", "Centimeters": "cm", "Meters": "m", "Inches": "in", "Feet": "ft",
    "Microns": "um", "None": "mm",
}
EDGE_SAMPLES = 200


def nurbs_to_surface(ns, name="") -> Surface:
    """A rhino3dm NurbsSurface as a :class:`Surface` (openNURBS knots lack the two end knots)."""
    pts = ns.Points
    nu, nv = pts.CountU, pts.CountV
    ctrl = np.empty((nu, nv, 3))
    w = np.empty((nu, nv))
    for i in range(nu):
        for j in range(nv):
            p = pts.GetPoint(i, j)
            ctrl[i, j] = (p.X, p.Y, p.Z)
            w[i, j] = pts[i, j].W
    ku = np.array(list(ns.KnotsU))
    kv = np.array(list(ns.KnotsV))
    ku = np.r_[ku[0], ku, ku[-1]]
    kv = np.r_[kv[0], kv, kv[-1]]
    return Surface((ns.OrderU - 1, ns.OrderV - 1), ku, kv, ctrl, w, name=name)


def _loop_uv(brep, loop, surf: Surface):
    """(k, 2) uv polygon of a loop, or None where it lies on the domain's edges."""
    pts = []
    for t in loop.Trims:
        if t.EdgeIndex < 0:
            continue  # a singular trim (a pole): no 3-D edge
        edge = brep.Edges[t.EdgeIndex]
        dom = edge.Domain
        ts = np.linspace(dom.T0, dom.T1, EDGE_SAMPLES)
        if t.IsReversed:
            ts = ts[::-1]
        pts.extend((p.X, p.Y, p.Z) for p in (edge.PointAt(float(x)) for x in ts[:-1]))
    if len(pts) < 3:
        return None
    u, v, _ = project_points(surf, np.array(pts))
    (u0, u1), (v0, v1) = surf.domain
    tol_u, tol_v = 1e-6 * (u1 - u0), 1e-6 * (v1 - v0)
    on_edge = (np.minimum(u - u0, u1 - u) < tol_u) | (np.minimum(v - v0, v1 - v) < tol_v)
    if on_edge.all():
        return None
    return np.column_stack([u, v])


def _faces(geometry):
    """(brep, face) pairs of a geometry object, or a bare NURBS surface."""
    import rhino3dm as r

    if isinstance(geometry, r.Extrusion):
        geometry = geometry.ToBrep(True)
    if isinstance(geometry, r.Brep):
        return [(geometry, geometry.Faces[i]) for i in range(len(geometry.Faces))]
    if isinstance(geometry, r.Surface):
        return [(None, geometry)]
    return []


def read_3dm(path: Path) -> Model:
    r = require("rhino3dm", "rhino")
    f = r.File3dm.Read(str(path))
    if f is None:
        raise ModelError(f"{path}: not a readable .3dm file")
    unit = _UNIT_NAMES.get(str(f.Settings.ModelUnitSystem).split(".")[-1])
    if unit is None:
        raise ModelError(f"{path}: unit system {f.Settings.ModelUnitSystem} is not supported; give --units")
    surfaces, skipped = [], []
    for k, obj in enumerate(f.Objects):
        for brep, face in _faces(obj.Geometry):
            name = f"object {k} face {len(surfaces)}"
            try:
                ns = face.ToNurbsSurface()
                if ns is None:
                    raise ValueError("no NURBS form")
                surf = nurbs_to_surface(ns, name)
                loops = []
                if brep is not None:
                    outer = face.OuterLoop
                    ordered = [outer] + [lp for lp in face.Loops if lp is not outer and lp.LoopType != outer.LoopType]
                    for lp in ordered:
                        uv = _loop_uv(brep, lp, surf)
                        if uv is not None:
                            loops.append(uv)
                    if loops and _loop_uv(brep, outer, surf) is None:
                        (u0, u1), (v0, v1) = surf.domain  # holes in an untrimmed outer boundary
                        loops.insert(0, np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]]))
                surfaces.append(Surface(surf.degree, surf.knots_u, surf.knots_v, surf.control, surf.weights,
                                        trims=tuple(loops), name=name,
                                        body=k if brep is not None and brep.IsSolid else -1))
            except Exception as exc:  # rhino3dm raises assorted errors on bad geometry
                skipped.append(f"{name} ({exc})")
    notes = (f"{path}: skipped {len(skipped)} face(s): {', '.join(skipped[:10])}",) if skipped else ()
    if not surfaces:
        raise ModelError(f"{path}: no surfaces (Breps, NURBS surfaces or extrusions) in the file")
    return Model(surfaces, source=str(path), notes=notes, units=unit)
