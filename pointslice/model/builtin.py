"""Built-in models: the Utah teapot and exact rational NURBS shapes of revolution."""

from __future__ import annotations

from importlib import resources

import numpy as np

from ..errors import ModelError
from .model import Model
from .surface import Surface

_S = np.sqrt(0.5)
# Full circle as a degree-2 rational B-spline: 9 control points on the unit square.
_CIRCLE_XY = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1], [1, 0]], float)
_CIRCLE_W = np.array([1, _S, 1, _S, 1, _S, 1, _S, 1])
_CIRCLE_KNOTS = np.array([0, 0, 0, 1, 1, 2, 2, 3, 3, 4, 4, 4], float) / 4

#: Scale that makes the teapot data (6.525 units long) about 130 mm long.
TEAPOT_SCALE = 20.0


def revolve(profile, profile_weights, profile_knots, degree, name=""):
    """Revolve a (rational) profile curve in the (r, z) half-plane about the z axis.

    Parameters
    ----------
    profile : (m, 2) float64
        Control points (r, z) of the profile, r >= 0 (r = 0 gives a collapsed pole edge).
    profile_weights : (m,) float64
    profile_knots : (m + degree + 1,) float64
    degree : int

    Returns
    -------
    Surface
        Degree 2 around the axis (u), ``degree`` along the profile (v).
    """
    profile = np.asarray(profile, float)
    ctrl = np.empty((9, len(profile), 3))
    ctrl[..., 0] = _CIRCLE_XY[:, None, 0] * profile[None, :, 0]
    ctrl[..., 1] = _CIRCLE_XY[:, None, 1] * profile[None, :, 0]
    ctrl[..., 2] = profile[None, :, 1]
    weights = _CIRCLE_W[:, None] * np.asarray(profile_weights, float)[None, :]
    return Surface((2, degree), _CIRCLE_KNOTS, profile_knots, ctrl, weights, name=name)


def sphere(radius=20.0):
    """Exact rational sphere centred at the origin (poles are collapsed edges)."""
    prof = np.array([[0, -1], [1, -1], [1, 0], [1, 1], [0, 1]], float) * radius
    w = np.array([1, _S, 1, _S, 1])
    knots = np.array([0, 0, 0, 1, 1, 2, 2, 2], float) / 2
    return Model([revolve(prof, w, knots, 2, "sphere")], source=f"sphere(radius={radius:g})")


def torus(major=30.0, minor=10.0):
    """Exact rational torus about the z axis, centred at the origin."""
    if not 0 < minor < major:
        raise ModelError("torus: need 0 < minor radius < major radius")
    prof = np.column_stack([major + minor * _CIRCLE_XY[:, 0], minor * _CIRCLE_XY[:, 1]])
    return Model(
        [revolve(prof, _CIRCLE_W, _CIRCLE_KNOTS, 2, "torus")],
        source=f"torus(major={major:g}, minor={minor:g})",
    )


def cylinder(radius=10.0, height=20.0):
    """Closed solid cylinder on z = 0: side wall and two disk caps (collapsed at the centre)."""
    lin = np.array([0, 0, 1, 1], float)
    side = revolve([[radius, 0], [radius, height]], [1, 1], lin, 1, "cylinder side")
    bottom = revolve([[0, 0], [radius, 0]], [1, 1], lin, 1, "cylinder bottom")
    top = revolve([[radius, height], [0, height]], [1, 1], lin, 1, "cylinder top")
    return Model([side, bottom, top], source=f"cylinder(radius={radius:g}, height={height:g})")


def read_bpt(path_or_text, name="bpt"):
    """Read Bezier patches in the teapot.bpt format.

    The first line is the patch count; each patch is a line ``p q`` (degrees) followed by
    (p + 1)(q + 1) lines ``x y z``, row by row.
    """
    text = path_or_text
    try:
        tokens = text.split()
        count = int(tokens[0])
        pos = 1
        surfaces = []
        for i in range(count):
            p, q = int(tokens[pos]), int(tokens[pos + 1])
            pos += 2
            n = (p + 1) * (q + 1) * 3
            vals = np.array(tokens[pos : pos + n], dtype=float)
            if len(vals) != n:
                raise ValueError(f"patch {i} is truncated")
            pos += n
            surfaces.append(Surface.bezier(vals.reshape(p + 1, q + 1, 3), name=f"patch {i}"))
    except (ValueError, IndexError) as exc:
        raise ModelError(f"{name}: not a valid Bezier patch file ({exc})") from None
    if pos != len(tokens):
        raise ModelError(f"{name}: {len(tokens) - pos} unexpected values after {count} patches")
    return surfaces


def teapot():
    """Newell's Utah teapot (32 bicubic Bezier patches), scaled to about 130 mm long.

    The patch data are the public-domain tables of Martin Newell (1975), as distributed in
    mkeeter/teapot-mrep (teapot.bpt), identical to three.js's TeapotGeometry tables.
    """
    text = resources.files(__package__).joinpath("data/teapot.bpt").read_text()
    model = Model(read_bpt(text, "teapot"), source="teapot")
    return model.transformed(scale=TEAPOT_SCALE)


BUILTINS = {"teapot": teapot, "sphere": sphere, "torus": torus, "cylinder": cylinder}
