"""A trimmed surface's domain as a shapely region: the trim loops combined by even-odd."""

from __future__ import annotations

import numpy as np
import shapely

from .surface import Surface


def polygonal(geometry):
    """The polygonal part of a shapely geometry, made valid: a (Multi)Polygon, possibly empty.

    ``make_valid`` turns a self-crossing or collapsed ring into a mix of polygons, lines and
    points; GEOS refuses overlays of such mixed collections ("Overlay input is
    mixed-dimension"), and a line bounds no area, so only the polygons are kept.
    """
    if geometry is None or geometry.is_empty:
        return shapely.MultiPolygon()
    if not geometry.is_valid:
        geometry = shapely.make_valid(geometry)
    parts = [g for g in shapely.get_parts(geometry) if isinstance(g, shapely.Polygon) and not g.is_empty]
    if not parts:
        return shapely.MultiPolygon()
    return parts[0] if len(parts) == 1 else shapely.union_all(parts)


def loop_polygon(loop):
    """A trim loop's (k, 2) points as a valid (Multi)Polygon (empty where it bounds nothing)."""
    pts = np.asarray(loop, dtype=np.float64)
    pts = pts[np.all(np.isfinite(pts), axis=1)] if pts.ndim == 2 else np.empty((0, 2))
    if len(pts) < 3:
        return shapely.MultiPolygon()
    return polygonal(shapely.Polygon(pts))


def trim_region(surf: Surface):
    """The trimmed domain as a valid shapely (Multi)Polygon, prepared.

    The loops are combined by even-odd (symmetric difference): a point is inside where it lies
    inside an odd number of loops. For an outer loop and holes inside it that is the outer
    loop minus the holes; it does not depend on the loops' orientation, and a loop that had to
    be made valid (split where it crossed itself) still counts each of its pieces once.
    """
    region = shapely.MultiPolygon()
    for loop in surf.trims:
        region = polygonal(shapely.symmetric_difference(region, loop_polygon(loop)))
    shapely.prepare(region)
    return region
