"""FDM tool paths of a layer's region: perimeters (polygon offsets) and rectilinear infill."""

from __future__ import annotations

import numpy as np


def rings_of(geom):
    """Exterior and interior rings of a (multi)polygon as (k, 2) arrays, exteriors first."""
    import shapely

    out = []
    for poly in getattr(geom, "geoms", [geom]):
        if poly.is_empty or not isinstance(poly, shapely.Polygon):
            continue
        out.append(np.asarray(poly.exterior.coords))
        out.extend(np.asarray(r.coords) for r in poly.interiors)
    return out


def infill_lines(region, spacing, angle):
    """Rectilinear infill segments clipped to a region, at ``angle`` degrees."""
    import shapely

    if region.is_empty:
        return []
    rot = shapely.affinity.rotate(region, -angle, origin=(0, 0))
    x0, y0, x1, y1 = rot.bounds
    ys = np.arange(np.floor(y0 / spacing) * spacing, y1 + spacing, spacing)
    lines = shapely.MultiLineString([[(x0 - 1, y), (x1 + 1, y)] for y in ys])
    clipped = shapely.affinity.rotate(rot.intersection(lines), angle, origin=(0, 0))
    segs = []
    for g in getattr(clipped, "geoms", [clipped]):
        if isinstance(g, shapely.LineString) and not g.is_empty:
            segs.append(np.asarray(g.coords))
    # serpentine order: every other line reversed, so the head does not fly back each time
    return [s if k % 2 == 0 else s[::-1] for k, s in enumerate(segs)]
