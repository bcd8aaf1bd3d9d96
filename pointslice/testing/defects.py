"""A suite of model defects, made from clean models, each sized relative to eps.

The defects CAD models pick up between systems: cracks between patches, duplicated and
flipped patches, overlapping bodies, dangling fins, a missing patch, collapsed edges, a model
far from the origin. Every function returns a new :class:`Model`; the clean one is unchanged.
"""

from __future__ import annotations

import numpy as np

from ..model import Model, Surface
from ..sampling.density import bezier_control


def split_bezier(model: Model) -> Model:
    """Every knot span as a patch of its own (a sphere becomes 8 patches, poles collapsed)."""
    out = []
    for s in model.surfaces:
        su, sv = s.spans()
        for a, b in su:
            for c, d in sv:
                (h,) = bezier_control(s, np.array([[a, b, c, d]]))
                w = h[..., 3]
                out.append(Surface.bezier(h[..., :3] / w[..., None], w, name=f"{s.name} [{a:g},{b:g}]x[{c:g},{d:g}]"))
    return Model(out, source=f"{model.source} (split)")


def _rotate_z(surface: Surface, angle):
    c, s = np.cos(angle), np.sin(angle)
    return surface.transformed(matrix=[[c, -s, 0], [s, c, 0], [0, 0, 1]])


def crack(model: Model, index: int, gap: float) -> Model:
    """Turn patch ``index`` about the z axis so that a crack of ``gap`` mm opens at one of its
    sides (and it overlaps its neighbour by as much at the other): a patch moved along the
    surface, as a sloppy export leaves it."""
    s = model.surfaces[index]
    r = np.median(np.hypot(s.control[..., 0], s.control[..., 1]))
    surfaces = list(model.surfaces)
    surfaces[index] = _rotate_z(s, gap / r)
    return Model(surfaces, source=f"{model.source} crack {gap:g}")


def duplicate(model: Model, index: int) -> Model:
    return Model(list(model.surfaces) + [model.surfaces[index]], source=f"{model.source} duplicate")


def flip(model: Model, index: int) -> Model:
    """Reverse patch ``index``'s u direction: the same points, the normal flipped."""
    s = model.surfaces[index]
    ku = s.knots_u[0] + s.knots_u[-1] - s.knots_u[::-1]
    flipped = Surface(s.degree, ku, s.knots_v, s.control[::-1], s.weights[::-1], name=f"{s.name} flipped")
    surfaces = list(model.surfaces)
    surfaces[index] = flipped
    return Model(surfaces, source=f"{model.source} flipped")


def remove(model: Model, index: int) -> Model:
    return Model([s for i, s in enumerate(model.surfaces) if i != index], source=f"{model.source} missing {index}")


def plane_patch(corners, name="fin"):
    """A bilinear patch on four corners ((2, 2, 3): rows then columns)."""
    return Surface.bezier(np.asarray(corners, float), name=name)


def fin(model: Model, inside: bool, length=5.0, height=None) -> Model:
    """A dangling vertical fin: a thin planar patch in the x-z plane, at the model's widest
    point, pointing out of the solid (``inside=False``) or lying wholly inside it."""
    box = model.bbox()
    zc = 0.5 * (box[0, 2] + box[1, 2])
    h = height if height is not None else 0.25 * (box[1, 2] - box[0, 2])
    x1 = box[1, 0]
    x0, x1 = (x1 - 0.2 * (x1 - box[0, 0]) - length, x1 - 0.2 * (x1 - box[0, 0])) if inside else (x1 - 1.0, x1 + length)
    yc = 0.5 * (box[0, 1] + box[1, 1])
    corners = [[[x0, yc, zc - h / 2], [x0, yc, zc + h / 2]], [[x1, yc, zc - h / 2], [x1, yc, zc + h / 2]]]
    return Model(list(model.surfaces) + [plane_patch(corners)], source=f"{model.source} fin {'in' if inside else 'out'}")


def moved(model: Model, offset=(1e5, 1e5, 0.0)) -> Model:
    return Model([s.transformed(translate=offset) for s in model.surfaces], source=f"{model.source} far")


def union(*models: Model) -> Model:
    """Bodies that overlap or pass into each other, as one model (no boolean)."""
    return Model([s for m in models for s in m.surfaces], source=" + ".join(m.source for m in models))
