"""PNG masks of the layers: regions lit, holes empty, edges anti-aliased by exact pixel coverage."""

from __future__ import annotations

import math
import struct
import zlib
from pathlib import Path

import numpy as np
from numba import njit

from ..planar import shoelace_area
from .atomic import atomic_write
from .common import check_positive, layers_done, rings
from .deflate import zlib_rle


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


def coverage(rings_xy, pixel, origin, shape, as_uint8=False, out=None):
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
    as_uint8 : bool
        True: 255 x the fraction, rounded, as uint8 (one compiled pass, for the masks).
    out : (h, w) array of zeros, optional
        Where to write (of the dtype ``as_uint8`` says; a view, e.g. the PNG's rows after
        their filter bytes); only the cells the rings touch are written.

    Returns
    -------
    (h, w) float64 or uint8
        Covered fraction; row 0 is the top (largest y).
    """
    h, w = int(shape[0]), int(shape[1])
    dtype = np.uint8 if as_uint8 else np.float64
    rings_xy = [np.asarray(r, float) for r in rings_xy if len(r) >= 3]
    if out is None:
        out = np.zeros((max(h, 0), max(w, 0)), dtype)
    if not rings_xy or h <= 0 or w <= 0:
        return out
    # grid units: u along x (columns), v along y (rows counted from the bottom)
    a = np.concatenate([(r - origin) / pixel for r in rings_xy])
    # only the window the rings touch needs the running sums (a part is small on a display)
    c0, r0 = np.clip(np.floor(a.min(axis=0)).astype(np.int64), 0, [w, h])
    c1, r1 = np.clip(np.ceil(a.max(axis=0)).astype(np.int64), 0, [w, h])
    if c1 > c0 and r1 > r0:
        row, col, here, dv = _pieces([(r - origin) / pixel - (c0, r0) for r in rings_xy], (r1 - r0, c1 - c0))
        # by row, and by column within a row (stable: a cell sums its pieces in their order);
        # one stable sort of a key that orders as (row, column), twice as fast as a lexsort
        order = np.argsort(row * (c1 - c0 + 1) + (col + 1), kind="stable")
        row, col, here, dv = row[order], col[order], here[order], dv[order]
        win = out[h - r1:h - r0, c0:c1]
        _accumulate(row, col, here, dv, win, 255.0 if as_uint8 else 1.0)
    return out


def _pieces(rings_uv, shape):
    """The pieces of the rings' edges cut at the grid lines (grid units, the grid's
    bottom-left at (0, 0)): (row, column, signed area to the cell's right side, height)."""
    a = np.ascontiguousarray(np.concatenate(rings_uv))
    b = np.ascontiguousarray(np.concatenate([np.roll(r, -1, axis=0) for r in rings_uv]))
    return _cut_edges(a, b, int(shape[0]), int(shape[1]))


@njit(cache=True, nogil=True)
def _cut_edges(a, b, h, w):
    """:func:`_pieces` compiled: each edge a -> b cut where it crosses an integer grid line
    (its parameters there sorted, its ends included), each piece between two cuts taken by
    its middle's cell, edge by edge in order (the cells' sums add their pieces in this
    order). A piece of no height adds nothing and is left out; one left of the grid goes
    to column -1 with no area of its own (its height still starts its row's running sum)."""
    n = len(a)
    cap = 16
    for i in range(n):  # the most pieces: every edge's grid lines, plus one
        cap += int(abs(math.floor(a[i, 0]) - math.floor(b[i, 0])) + abs(math.floor(a[i, 1]) - math.floor(b[i, 1]))) + 3
    row = np.empty(cap, np.int64)
    col = np.empty(cap, np.int64)
    here = np.empty(cap, np.float64)
    dv = np.empty(cap, np.float64)
    ts = np.empty(64, np.float64)
    m = 0
    for i in range(n):
        ax, ay = a[i, 0], a[i, 1]
        dx, dy = b[i, 0] - ax, b[i, 1] - ay
        nt = _edge_cuts(ax, b[i, 0], dx, ts, 0)
        nt = _edge_cuts(ay, b[i, 1], dy, ts, nt)
        if nt + 2 > len(ts):
            ts = np.concatenate((ts, np.empty(2 * nt, np.float64)))  # a long edge: more room
            nt = _edge_cuts(ax, b[i, 0], dx, ts, 0)
            nt = _edge_cuts(ay, b[i, 1], dy, ts, nt)
        ts[nt] = 0.0
        ts[nt + 1] = 1.0
        _sort_small(ts, nt + 2)
        px, py = ax + ts[0] * dx, ay + ts[0] * dy
        for c in range(1, nt + 2):
            qx, qy = ax + ts[c] * dx, ay + ts[c] * dy
            mx, my = 0.5 * (px + qx), 0.5 * (py + qy)
            d = qy - py
            cc = np.int64(math.floor(mx))
            rr = np.int64(math.floor(my))
            if rr >= 0 and rr < h and cc < w and d != 0.0:
                row[m], dv[m] = rr, d
                if cc < 0:
                    col[m], here[m] = -1, 0.0
                else:
                    col[m], here[m] = cc, d * ((cc + 1) - mx)
                m += 1
            px, py = qx, qy
    return row[:m], col[:m], here[:m], dv[:m]


@njit(cache=True, nogil=True, inline="always")
def _sort_small(ts, n):
    """``ts[:n]`` sorted in place (insertion: an edge crosses a few grid lines)."""
    for i in range(1, n):
        v = ts[i]
        j = i - 1
        while j >= 0 and ts[j] > v:
            ts[j + 1] = ts[j]
            j -= 1
        ts[j + 1] = v


@njit(cache=True, nogil=True, inline="always")
def _edge_cuts(a, b, d, ts, nt):
    """Append to ``ts[nt:]`` the parameters where a -> b (one coordinate, d = b - a) crosses
    the integer lines strictly between them; the new count."""
    lo, hi = min(a, b), max(a, b)
    first = math.floor(lo) + 1  # the first grid line above lo
    count = max(math.ceil(hi) - first, 0.0)
    k = 0
    while k < count:
        if nt < len(ts):
            ts[nt] = min(max((first + k - a) / d, 0.0), 1.0)
        nt += 1
        k += 1
    return nt


@njit(cache=True, nogil=True)
def _accumulate(row, col, here, dv, out, scale):
    """Cells' own areas plus the running sum of the heights to their left, row by row, into
    ``out`` (rows top-down: row v of the grid is out[h - 1 - v]); minus the winding sum
    (counter-clockwise rings run down on their left side), clipped to [0, 1], times
    ``scale`` (255: rounded, for uint8). ``row``, then ``col``, must be sorted.

    Between two cells that pieces cross the running sum is constant: those cells are filled
    with one value (and left alone where it is 0: ``out`` starts as zeros), so a row costs
    its pieces, not its width."""
    h, w = out.shape
    k, n = 0, len(row)
    while k < n:
        v = row[k]
        o = h - 1 - v
        run, c0 = 0.0, 0  # the running sum; the first column not yet written
        while k < n and row[k] == v:
            c = col[k]
            cell, right = 0.0, 0.0
            while k < n and row[k] == v and col[k] == c:
                cell += here[k]
                right += dv[k]
                k += 1
            if c >= 0:
                _fill(out, o, c0, c, run, scale)
                out[o, c] = _level(cell + run, scale)
                c0 = c + 1
            run += right
        _fill(out, o, c0, w, run, scale)


@njit(cache=True, nogil=True, inline="always")
def _level(total, scale):
    """A cell's value from its winding integral (minus: counter-clockwise is negative)."""
    f = min(max(-total, 0.0), 1.0) * scale
    if scale == 255.0:
        f = math.floor(f + 0.5)
    return f


@njit(cache=True, nogil=True, inline="always")
def _fill(out, o, c0, c1, run, scale):
    """Cells c0 to c1 - 1 of row o, which no piece crosses: all the running sum's value."""
    f = _level(0.0 + run, scale)
    if f != 0.0:
        for c in range(c0, c1):
            out[o, c] = f


def coverage_mask(rings_xy, pixel, origin, shape):
    """(h, w) uint8: 255 x :func:`coverage`, rounded (a view of PNG rows, :func:`png_mask`)."""
    return coverage(rings_xy, pixel, origin, shape, as_uint8=True, out=png_mask(shape))


def png_mask(shape):
    """A (h, w) uint8 mask of zeros that is a view of the rows of an unfiltered PNG image (a
    0 byte before each row): :func:`png_bytes` compresses it without a copy."""
    h, w = int(shape[0]), int(shape[1])
    return np.zeros((h, w + 1), np.uint8)[:, 1:]


def _png_rows(mask):
    base = mask.base
    return (isinstance(base, np.ndarray) and base.dtype == np.uint8 and base.flags.c_contiguous
            and base.shape == (mask.shape[0], mask.shape[1] + 1) and mask.ctypes.data == base.ctypes.data + 1
            and not base[:, 0].any())


def _chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def png_bytes(mask):
    """An 8-bit greyscale PNG of a (h, w) uint8 mask, written here: every row unfiltered and
    the image deflated as zlib's run-length strategy would (masks are runs of 0 and 255 with
    grey edges), by :func:`deflate.zlib_rle`, which takes the bytes a run at a time: 7x
    faster than zlib's own ``Z_RLE`` (teapot, 4 Mpixel masks: 0.8 ms against 5.6 ms a layer)
    and 1.5% smaller (one block, one Huffman code)."""
    mask = np.asarray(mask, np.uint8)
    h, w = mask.shape
    if _png_rows(mask):
        raw = mask.base  # the rows already follow their filter bytes: no copy
    else:
        raw = np.zeros((h, w + 1), np.uint8)  # a 0 (no filter) byte before each row
        raw[:, 1:] = mask
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
            + _chunk(b"IDAT", zlib_rle(raw.reshape(-1))) + _chunk(b"IEND", b""))


def write_png(result, outdir, options):
    prof = options.profile
    check_positive("pixel-size", prof.pixel_size)
    b = result.bbox
    pad = 2 * prof.pixel_size
    origin = (b[0, 0] - pad, b[0, 1] - pad)
    shape = (int(np.ceil((b[1, 1] - b[0, 1] + 2 * pad) / prof.pixel_size)),
             int(np.ceil((b[1, 0] - b[0, 0] + 2 * pad) / prof.pixel_size)))
    paths = []

    def encode(layer):
        return png_bytes(rasterise(result, layer, prof.pixel_size, origin, shape, prof.antialias))

    for k, data in enumerate(map_layers(encode, result.layers)):
        p = Path(outdir) / "png" / f"layer{k:05d}.png"
        with atomic_write(p, "wb") as fh:
            fh.write(data)
        paths.append(p)
        layers_done(k + 1, len(result.layers))
    return paths


def map_layers(fn, layers):
    """``fn`` over the layers, in order, on a thread per core: the coverage kernel and zlib
    run without the GIL. A few per thread are kept submitted ahead of the one taken, so that
    finished images do not pile up in memory and the threads never wait for the caller to
    take a whole window (the G-code's writer takes each layer's paths as it writes it)."""
    import os
    from collections import deque
    from concurrent.futures import ThreadPoolExecutor

    layers = list(layers)
    workers = min(len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1, 8)
    if workers <= 1 or len(layers) <= 1:
        yield from map(fn, layers)
        return
    window = 4 * workers
    with ThreadPoolExecutor(workers) as pool:
        ahead = deque(pool.submit(fn, layer) for layer in layers[:window])
        for layer in layers[window:]:
            yield ahead.popleft().result()
            ahead.append(pool.submit(fn, layer))
        while ahead:
            yield ahead.popleft().result()
