"""PNG masks of the layers: regions lit, holes empty, edges anti-aliased by exact pixel coverage."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..planar import shoelace_area
from .atomic import atomic_write
from .common import check_positive, rings


def rasterise(result, layer, pixel, origin, shape, antialias=True):
    """(h, w) uint8 mask of a layer: regions lit, holes empty (outers minus holes, by nesting).

    Parameters
    ----------
    result : SliceResult
    layer : Layer
    pixel : float
        Pixel size, mm.
    origin : (2,) float
        (x, y) of the image's bottom-left corner, mm.
    shape : (2,) int
        (h, w); row 0 is the top (y decreasing down the rows), column 0 the left.
    antialias : bool
        True: each pixel's grey level is 255 x the fraction of it the region covers, computed
        exactly for the rings (sampled within eps / 20 of the curves). False: binary, 255 where
        the pixel's centre is inside (Pillow's polygon fill).

    Returns
    -------
    (h, w) uint8
    """
    closed = [r for r in rings(result, layer) if r.role != "open"]
    if antialias:
        return coverage_mask([r.points for r in closed], pixel, origin, shape)
    from PIL import Image, ImageDraw

    img = Image.new("L", (shape[1], shape[0]), 0)
    draw = ImageDraw.Draw(img)
    # a ring inside another is smaller: drawing by decreasing area nests outers, holes, islands
    for ring in sorted(closed, key=lambda r: -abs(shoelace_area(r.points))):
        px = (ring.points[:, 0] - origin[0]) / pixel
        py = shape[0] - (ring.points[:, 1] - origin[1]) / pixel  # image rows grow downwards
        draw.polygon(list(zip(px.tolist(), py.tolist())), fill=255 if ring.role == "outer" else 0)
    return np.asarray(img)


def coverage(rings_xy, pixel, origin, shape):
    """Exact area fraction of each pixel inside oriented rings (winding number, clipped to [0, 1]).

    The font rasterisers' signed-area accumulation: every edge is cut at the pixel grid lines;
    each piece, lying in one cell, adds to that cell the signed area between it and the cell's
    right side, and its full height to every cell further right in the row (a running sum
    along x). Summed over a closed ring this is the integral of its winding number over each
    cell, so outer rings counter-clockwise and holes clockwise give the covered area exactly.

    Parameters
    ----------
    rings_xy : list of (k, 2) float arrays
        Closed rings (last point not repeated), mm; outers CCW, holes CW.
    pixel : float
        Pixel size, mm.
    origin : (2,) float
        (x, y) of the grid's bottom-left corner, mm.
    shape : (2,) int
        (h, w).

    Returns
    -------
    (h, w) float64
        Covered fraction; row 0 is the top (largest y).
    """
    h, w = int(shape[0]), int(shape[1])
    rings_xy = [np.asarray(r, float) for r in rings_xy if len(r) >= 3]
    if not rings_xy or h <= 0 or w <= 0:
        return np.zeros((max(h, 0), max(w, 0)))
    # grid units: u along x (columns), v along y (rows counted from the bottom)
    a = np.concatenate([(r - origin) / pixel for r in rings_xy])
    out = np.zeros((h, w))
    # only the window the rings touch needs the running sums (a part is small on a display)
    c0, r0 = np.clip(np.floor(a.min(axis=0)).astype(np.int64), 0, [w, h])
    c1, r1 = np.clip(np.ceil(a.max(axis=0)).astype(np.int64), 0, [w, h])
    if c1 > c0 and r1 > r0:
        win = _coverage_window([(r - origin) / pixel - (c0, r0) for r in rings_xy], (r1 - r0, c1 - c0))
        out[h - r1:h - r0, c0:c1] = win
    return out


def _coverage_window(rings_uv, shape):
    """:func:`coverage` in grid units: rings (k, 2) with the grid's bottom-left at (0, 0)."""
    h, w = shape
    a = np.concatenate(rings_uv)
    b = np.concatenate([np.roll(r, -1, axis=0) for r in rings_uv])
    t, edge = _grid_cuts(a, b)
    p = a[edge] + t[:, None] * (b - a)[edge]
    same = edge[1:] == edge[:-1]  # consecutive cuts of one edge bound a piece inside one cell
    p0, p1 = p[:-1][same], p[1:][same]
    mid = 0.5 * (p0 + p1)
    dv = p1[:, 1] - p0[:, 1]
    col = np.floor(mid[:, 0]).astype(np.int64)
    row = np.floor(mid[:, 1]).astype(np.int64)
    keep = (row >= 0) & (row < h) & (col < w) & (dv != 0)
    col, row, dv, um = col[keep], row[keep], dv[keep], mid[keep, 0]
    # a piece left of the grid covers no visible cell but counts in full for the whole row:
    # column -1 (index 0 of the padded grid) takes it and is dropped at the end
    left = col < 0
    col[left] = -1
    here = dv * ((col + 1) - um)
    here[left] = 0.0
    size = h * (w + 2)
    flat = row * (w + 2) + col + 1
    cell = np.bincount(flat, weights=here, minlength=size)
    right = np.bincount(flat + 1, weights=dv, minlength=size)
    acc = cell.reshape(h, w + 2) + np.cumsum(right.reshape(h, w + 2), axis=1)
    # counter-clockwise rings run down on their left side: the winding number is minus the sum
    return np.clip(-acc[::-1, 1:w + 1], 0.0, 1.0)


def coverage_mask(rings_xy, pixel, origin, shape):
    """(h, w) uint8: 255 x :func:`coverage`, rounded."""
    return np.rint(255.0 * coverage(rings_xy, pixel, origin, shape)).astype(np.uint8)


def _grid_cuts(a, b):
    """Parameters where edges a -> b (n, 2) cross integer grid lines, with their ends.

    Returns
    -------
    t : (m,) float64
        Sorted within each edge, 0 and 1 included.
    edge : (m,) int64
        Which edge each parameter belongs to; non-decreasing.
    """
    n = len(a)
    ts, ids = [np.zeros(n), np.ones(n)], [np.arange(n), np.arange(n)]
    for axis in (0, 1):
        lo, hi = np.minimum(a[:, axis], b[:, axis]), np.maximum(a[:, axis], b[:, axis])
        first = np.floor(lo) + 1  # the first grid line above lo
        count = np.maximum(np.ceil(hi) - first, 0).astype(np.int64)  # lines strictly inside
        e = np.repeat(np.arange(n), count)
        k = first[e] + (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count))
        d = (b - a)[e, axis]
        ts.append(np.clip((k - a[e, axis]) / d, 0.0, 1.0))
        ids.append(e)
    t, edge = np.concatenate(ts), np.concatenate(ids)
    order = np.lexsort((t, edge))
    return t[order], edge[order]


def png_bytes(mask):
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(mask).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def write_png(result, outdir, options):
    prof = options.profile
    check_positive("pixel-size", prof.pixel_size)
    b = result.bbox
    pad = 2 * prof.pixel_size
    origin = (b[0, 0] - pad, b[0, 1] - pad)
    shape = (int(np.ceil((b[1, 1] - b[0, 1] + 2 * pad) / prof.pixel_size)),
             int(np.ceil((b[1, 0] - b[0, 0] + 2 * pad) / prof.pixel_size)))
    paths = []
    for k, layer in enumerate(result.layers):
        p = Path(outdir) / "png" / f"layer{k:05d}.png"
        with atomic_write(p, "wb") as fh:
            fh.write(png_bytes(rasterise(result, layer, prof.pixel_size, origin, shape, prof.antialias)))
        paths.append(p)
    return paths
