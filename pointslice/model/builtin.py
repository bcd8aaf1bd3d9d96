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


#: Highest Bezier degree a .bpt patch may have (the format's files are bicubic; 30 is generous).
MAX_BPT_DEGREE = 30
#: Fewest bytes one patch takes in a .bpt file ("1 1" and four points of "0 0 0").
MIN_BPT_PATCH_BYTES = 28
#: Bytes of memory per byte of .bpt text once read into surfaces (measured on the teapot: ~4).
BPT_MEMORY_FACTOR = 8


def _tokens(chunks):
    """Whitespace-separated tokens from an iterable of text chunks (a token may span two)."""
    tail = ""
    for chunk in chunks:
        parts = (tail + chunk).split()
        if not parts:
            tail = ""
            continue
        # the last token may continue in the next chunk, unless the chunk ended in whitespace
        tail = "" if chunk[-1:].isspace() else parts.pop()
        yield from parts
    if tail:
        yield tail


def _bpt_patches(tokens, name, max_patches=None):
    """Surfaces from a .bpt token stream; every count is checked before it is trusted."""
    it = iter(tokens)

    def take(n):
        vals = np.array([t for _, t in zip(range(n), it)], dtype=float)
        if len(vals) != n:
            raise ValueError(f"truncated ({len(vals)} of {n} values)")
        return vals

    count = int(next(it, "missing"))
    if count < 1:
        raise ValueError(f"patch count {count} is not positive")
    if max_patches is not None and count > max_patches:
        raise ValueError(f"the header's {count} patches cannot fit in the file (at most {max_patches}): "
                         f"truncated, or a wrong count")
    surfaces = []
    for i in range(count):
        try:
            p, q = (int(next(it)), int(next(it)))
        except StopIteration:
            raise ValueError(f"patch {i} is truncated (file ends after {i} of {count} patches)") from None
        if not (1 <= p <= MAX_BPT_DEGREE and 1 <= q <= MAX_BPT_DEGREE):
            raise ValueError(f"patch {i}: degrees {p} {q} are not between 1 and {MAX_BPT_DEGREE}")
        try:
            vals = take((p + 1) * (q + 1) * 3)
        except ValueError as exc:
            raise ValueError(f"patch {i} is {exc}") from None
        if not np.all(np.isfinite(vals)):
            raise ValueError(f"patch {i} has coordinates that are not finite")
        surfaces.append(Surface.bezier(vals.reshape(p + 1, q + 1, 3), name=f"patch {i}"))
    extra = sum(1 for _ in zip(range(1000), it))
    if extra:
        raise ValueError(f"{extra}{'+' if extra == 1000 else ''} unexpected values after {count} patches")
    return surfaces


def read_bpt(path_or_text, name="bpt", max_patches=None):
    """Read Bezier patches in the teapot.bpt format.

    The first line is the patch count; each patch is a line ``p q`` (degrees) followed by
    (p + 1)(q + 1) lines ``x y z``, row by row.

    Parameters
    ----------
    path_or_text : str or iterable of str
        The whole text, or chunks of it (a file is read chunk by chunk, never whole).
    name : str
        For messages.
    max_patches : int, optional
        Refuse a header claiming more patches (a file's size bounds its count).
    """
    chunks = [path_or_text] if isinstance(path_or_text, str) else path_or_text
    try:
        return _bpt_patches(_tokens(chunks), name, max_patches)
    except (ValueError, IndexError, OverflowError, ModelError) as exc:
        raise ModelError(f"{name}: not a valid Bezier patch file ({exc})") from None


def read_bpt_file(path, chunk=1 << 20, available=None):
    """Read a .bpt file chunk by chunk, refusing one too large for memory from its size first.

    ``available``: bytes of memory free (None: not checked).
    """
    size = path.stat().st_size
    if available is not None and size * BPT_MEMORY_FACTOR > available / 2:
        raise ModelError(f"{path}: {size / 2**30:.3g} GiB of patches would need about "
                         f"{size * BPT_MEMORY_FACTOR / 2**30:.3g} GiB of memory "
                         f"({available / 2**30:.3g} GiB available)")
    with open(path, encoding="utf-8", errors="replace") as fh:
        return read_bpt(iter(lambda: fh.read(chunk), ""), str(path),
                        max_patches=max(1, size // MIN_BPT_PATCH_BYTES))


def teapot():
    """Newell's Utah teapot (32 bicubic Bezier patches), scaled to about 130 mm long.

    The patch data are the public-domain tables of Martin Newell (1975), as distributed in
    mkeeter/teapot-mrep (teapot.bpt), identical to three.js's TeapotGeometry tables.
    """
    text = resources.files(__package__).joinpath("data/teapot.bpt").read_text()
    model = Model(read_bpt(text, "teapot"), source="teapot")
    return model.transformed(scale=TEAPOT_SCALE)


BUILTINS = {"teapot": teapot, "sphere": sphere, "torus": torus, "cylinder": cylinder}
