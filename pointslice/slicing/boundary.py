"""Boundary cells of a curve and their order (the paper's Section 6).

The paper floods the outside of each curve 4-connected from a corner of its grown bounding
box and keeps the BLACK cells the flood touches. Walking those cells in order is the same as
tracing the curve's outer border with Moore-neighbour tracing (Jacob's stopping rule), which
visits exactly the BLACK cells that face the outside, in order, and costs the length of the
border instead of the area of the box. It is the one sequential loop of the pipeline, so it
is compiled with numba (cached on disk).

Corner cells (a cell whose predecessor and successor are its 4-neighbours at a right angle)
are removed as in the paper, which leaves a one-cell-thin chain.

An open surface cuts the plane in an open band: its outer border runs up one side and back
down the other, enclosing next to no area. Such a curve is reported open, ordered end to end
along its longest path (two breadth-first searches over the 8-neighbour graph).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.sparse import csgraph

from ..planar import shoelace_area
from ..tol import tol

# clockwise in (row, col) with rows growing downwards: W, NW, N, NE, E, SE, S, SW
_DY = np.array([0, -1, -1, -1, 0, 1, 1, 1], np.int64)
_DX = np.array([-1, -1, 0, 1, 1, 1, 0, -1], np.int64)


@njit(cache=True)
def _moore(mask, seen, sy, sx, limit):
    """Moore-neighbour tracing; stops when the first move (start -> second cell) repeats.

    Background cells scanned on the way are marked in ``seen``: consecutive Moore neighbours
    share an edge, so they all belong to the outside's 4-connected component.
    """
    dy = _DY
    dx = _DX
    out = np.empty((limit, 2), np.int64)
    out[0, 0] = sy
    out[0, 1] = sx
    n = 1
    cy, cx = sy, sx
    by, bx = sy, sx - 1
    fy, fx = -1, -1  # the second cell of the trace
    while n < limit:
        d = 0
        for k in range(8):
            if dy[k] == by - cy and dx[k] == bx - cx:
                d = k
                break
        found = False
        ny, nx = cy, cx
        for k in range(1, 9):
            nd = (d + k) % 8
            ny = cy + dy[nd]
            nx = cx + dx[nd]
            if not mask[ny, nx]:
                seen[ny, nx] = True
            else:
                pd = (d + k - 1) % 8
                by = cy + dy[pd]
                bx = cx + dx[pd]
                found = True
                break
        if not found:
            break
        if cy == sy and cx == sx and ny == fy and nx == fx:
            n -= 1  # drop the start, visited again as the last cell
            break
        if n == 1:
            fy, fx = ny, nx
        cy, cx = ny, nx
        out[n, 0] = cy
        out[n, 1] = cx
        n += 1
    return out[:n]


@njit(cache=True)
def _facing_out(path, seen, mask, lo):
    """The path's cells with an outside 4-neighbour, as (x, y) + ``lo`` (the model grid's
    cells), and how many distinct cells they are: one pass for a boolean selection, a column
    swap and a shift (70 us a chain in numpy, a third of the trace).

    Clears ``mask`` at the cells counted (it is not needed after the trace).
    """
    out = np.empty((len(path), 2), np.int64)
    kept = distinct = 0
    for i in range(len(path)):
        y, x = path[i, 0], path[i, 1]
        if seen[y, x - 1] or seen[y, x + 1] or seen[y - 1, x] or seen[y + 1, x]:
            out[kept, 0], out[kept, 1] = x + lo[0], y + lo[1]
            kept += 1
            if mask[y, x]:
                mask[y, x] = False
                distinct += 1
    return out[:kept], distinct


@njit(cache=True)
def _box(cells):
    """The cells' box less one (its lower corner) and its width and height plus three: a
    margin of outside cells all round, as the min/max passes made it."""
    lo = cells[0].copy()
    hi = cells[0].copy()
    for i in range(1, len(cells)):
        for d in range(2):
            lo[d] = min(lo[d], cells[i, d])
            hi[d] = max(hi[d], cells[i, d])
    return lo - 1, hi - lo + 3


@njit(cache=True)
def _fill(mask, cells, lo):
    """Mark the cells in their box; (x, y) in it of the left-most one, lowest row first."""
    best, sx, sy = -1, 0, 0
    for i in range(len(cells)):
        x, y = cells[i, 0] - lo[0], cells[i, 1] - lo[1]
        mask[y, x] = True
        key = x * mask.shape[0] + y
        if best < 0 or key < best:
            best, sx, sy = key, x, y
    return sx, sy


@njit(cache=True)
def _clear(mask, seen, cells, lo, path):
    """Clear what a trace wrote: ``mask`` at the cells, ``seen`` around the path's cells (the
    trace marks only the 8 neighbours of the cells it steps on)."""
    for i in range(len(cells)):
        mask[cells[i, 1] - lo[1], cells[i, 0] - lo[0]] = False
    for i in range(len(path)):
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                seen[path[i, 0] + dy, path[i, 1] + dx] = False


#: The traces' boxes, kept between calls (all False outside a trace): a new zeroed box for each
#: curve cost a memset of its whole area (most of the trace's time on a large ring).
_SCRATCH = {"buf": np.zeros(0, np.bool_), "dirty": False}


def _boxes(h, w):
    """Two all-False (h, w) boxes (mask, seen) from the scratch buffer."""
    size = h * w
    if _SCRATCH["dirty"] or len(_SCRATCH["buf"]) < 2 * size:
        # a trace that did not finish may have left cells set: start again from zeros
        _SCRATCH["buf"] = np.zeros(max(2 * size, len(_SCRATCH["buf"])), np.bool_)
    buf = _SCRATCH["buf"]
    return buf[:size].reshape(h, w), buf[size : 2 * size].reshape(h, w)


def _trace(cells):
    """(border, distinct): :func:`trace_outer` and the number of distinct cells in it."""
    cells = np.ascontiguousarray(cells, np.int64)
    lo, shape = _box(cells)
    mask, seen = _boxes(int(shape[1]), int(shape[0]))
    _SCRATCH["dirty"] = True
    # start at the left-most cell (lowest row among those): its west neighbour is outside
    sx, sy = _fill(mask, cells, lo)
    seen[int(sy), int(sx) - 1] = True
    path = _moore(mask, seen, int(sy), int(sx), 4 * len(cells) + 8)
    # keep the cells the paper's 4-connected outside flood fill reaches: those with an outside
    # 4-neighbour (the trace also steps through cells that touch the outside only diagonally)
    border, distinct = _facing_out(path, seen, mask, lo)
    _clear(mask, seen, cells, lo, path)
    _SCRATCH["dirty"] = False
    return border, distinct


def trace_outer(cells):
    """Ordered outer border of an 8-connected set of cells.

    Parameters
    ----------
    cells : (m, 2) int64
        (ix, iy) of one curve's BLACK cells.

    Returns
    -------
    (k, 2) int64
        Border cells in order (a cell where the curve pinches appears twice): the BLACK cells
        with a 4-neighbour outside, exactly those the paper's flood fill marks BOUNDARY.
    """
    return _trace(cells)[0]


def remove_corners(chain):
    """Drop corner cells of a closed chain (three cells forming a right angle).

    Removing every corner at once would cut a diagonal staircase apart; removing them one by
    one along the chain is the same as removing every other one in each run of corners. The
    chain comes back rotated to start on a non-corner where it has corners.
    """
    if len(chain) <= 4:
        return chain
    chain = np.ascontiguousarray(chain, np.int64)
    return _take_rows(chain, _corners_kept(chain))


@njit(cache=True)
def _corners_kept(chain):
    """Indices of the cells :func:`remove_corners` keeps, in the order it keeps them."""
    n = len(chain)
    corner = np.zeros(n, np.bool_)
    for i in range(n):
        # scalar reads, not row views (each view a reference count; half the pass)
        p, q = (i - 1) % n, (i + 1) % n
        px, py, qx, qy, x, y = chain[p, 0], chain[p, 1], chain[q, 0], chain[q, 1], chain[i, 0], chain[i, 1]
        d1 = abs(px - x) + abs(py - y)
        d2 = abs(qx - x) + abs(qy - y)
        corner[i] = d1 == 1 and d2 == 1 and abs(px - qx) == 1 and abs(py - qy) == 1
    if corner.all() or not corner.any():
        return np.arange(n) if corner.all() else np.nonzero(~corner)[0]
    # from the first non-corner on: every other cell of each run of corners, its first included
    start = int(np.argmin(corner))
    keep = np.empty(n, np.int64)
    kept = run_start = 0
    for j in range(n):
        i = (start + j) % n
        if not corner[i]:
            run_start = j + 1
        elif (j - run_start) % 2 == 0:
            continue
        keep[kept] = i
        kept += 1
    return keep[:kept]


def dedupe_closed(chain):
    """Remove consecutive repeats (and a repeat of the first cell at the end)."""
    if len(chain) < 2:
        return chain
    chain = np.ascontiguousarray(chain, np.int64)
    return _take_rows(chain, _distinct_cells(chain))


@njit(cache=True)
def _take_rows(chain, idx):
    """``chain[idx]`` for a (n, 2) int64 chain, compiled: numpy's fancy indexing of the rows
    cost as much as finding them."""
    out = np.empty((len(idx), 2), np.int64)
    for k in range(len(idx)):
        out[k, 0], out[k, 1] = chain[idx[k], 0], chain[idx[k], 1]
    return out


@njit(cache=True)
def _distinct_cells(chain):
    """Indices of the cells that differ from the one before (cyclically); the first alone
    where all are one cell."""
    n = len(chain)
    keep = np.empty(n, np.int64)
    kept = 0
    for i in range(n):
        p = (i - 1) % n
        if chain[i, 0] != chain[p, 0] or chain[i, 1] != chain[p, 1]:
            keep[kept] = i
            kept += 1
    if kept == 0:
        keep[0] = 0
        kept = 1
    return keep[:kept]




def longest_path(graph, nodes):
    """Node indices of a longest shortest path in the sub-graph on ``nodes`` (ends first/last)."""
    sub = graph[nodes][:, nodes]
    order = csgraph.breadth_first_order(sub, 0, directed=False, return_predecessors=False)
    a = order[-1]
    order, pred = csgraph.breadth_first_order(sub, a, directed=False, return_predecessors=True)
    b = order[-1]
    path = [b]
    while path[-1] != a:
        path.append(pred[path[-1]])
    return np.asarray(nodes)[np.array(path[::-1])]


OPEN_AREA_PER_CELL = tol.boundary.open_area_per_cell
SMALL_EXTENT = tol.boundary.small_extent


def order_curve(cells):
    """Order one curve's cells into a chain.

    Parameters
    ----------
    cells : (m, 2) int64
        (ix, iy) of the curve's BLACK cells.

    Returns
    -------
    chain : (k, 2) int64
        Closed: the outer border with corners removed. Open: a longest path, end to end.
    closed : bool
    """
    from .cells import neighbour_graph

    border, distinct = _trace(cells)
    border = dedupe_closed(border)
    extent = _box(np.ascontiguousarray(cells, np.int64))[1].max() - 3
    area = abs(shoelace_area(border))
    if extent <= SMALL_EXTENT or area > OPEN_AREA_PER_CELL * distinct:
        return remove_corners(border), True
    lo = cells.min(axis=0)
    local = cells - lo + 1
    width = int(local[:, 0].max() + 2)
    keys = local[:, 1] * width + local[:, 0]
    srt = np.argsort(keys)
    graph = neighbour_graph(keys[srt], width)
    return cells[srt[longest_path(graph, np.arange(len(cells)))]], False


FLAT_WIDTH = tol.boundary.flat_width


def unfold_flat(xy, chain, marks, closed):
    """A closed chain enclosing no area, opened.

    Where a surface is cut in a stretch shorter than the grid can tell from a ring (a
    curve under SMALL_EXTENT cells, always taken as closed), its samples run out and back
    along one line, or are one or two points: a ring of zero area, which no region can be
    made of. Such a chain is kept as the open curve from one of its ends to the other.

    Parameters
    ----------
    xy : (n, 2) float64
        Samples, cells.
    chain : (n, 2) int64
    marks : (n,) int8 or None
    closed : bool

    Returns
    -------
    xy, chain, marks, closed
        As given where the chain is open or encloses area.
    """
    n = len(xy)
    if not closed or _surely_ring(np.ascontiguousarray(xy, np.float64), FLAT_WIDTH):
        return xy, chain, marks, closed
    perimeter = float(np.linalg.norm(xy - np.roll(xy, 1, axis=0), axis=1).sum())
    area = abs(shoelace_area(xy))
    if area >= 0.5 * FLAT_WIDTH * perimeter and area > 1e-6:
        # a ring (the common case), without the row-wise unique below: a chain of one or two
        # distinct points (1e-9 apart at most) encloses far less than this
        return xy, chain, marks, closed
    _, first = np.unique(np.round(xy, 9), axis=0, return_index=True)
    if len(first) < 3:  # one or two points: no ring at all
        idx = np.sort(first)
        return xy[idx], chain[idx], None if marks is None else marks[idx], False
    if area >= 0.5 * FLAT_WIDTH * perimeter:
        return xy, chain, marks, closed
    # the chain walks out and back (a cell visited twice is refined to the same point): from
    # a tip, where the samples either side coincide, its samples in order of first visit
    same = np.linalg.norm(np.roll(xy, 1, axis=0) - np.roll(xy, -1, axis=0), axis=1) < 1e-9
    start = int(np.argmax(same)) if same.any() else int(np.argmax(np.linalg.norm(xy - xy[0], axis=1)))
    walk = (start + np.arange(n)) % n
    _, first = np.unique(np.round(xy[walk], 9), axis=0, return_index=True)
    idx = walk[np.sort(first)]
    return xy[idx], chain[idx], None if marks is None else marks[idx], False


@njit(cache=True)
def _surely_ring(xy, flat_width):
    """Whether :func:`unfold_flat`'s ring test (area at least half ``flat_width`` times the
    perimeter, and over 1e-6) passes whatever the order of its sums: one compiled pass, its
    sums' rounding bounded (n + 2 units of 2^-53 of the magnitudes added, for this sum and for
    numpy's), instead of a roll, a norm and two dot products a chain; False where it cannot
    tell, and the numpy form decides as before."""
    n = len(xy)
    per = s1 = s2 = mag = 0.0
    for i in range(n):
        h, k = (i - 1) % n, (i + 1) % n
        dx, dy = xy[i, 0] - xy[h, 0], xy[i, 1] - xy[h, 1]
        per += np.sqrt(dx * dx + dy * dy)
        a, b = xy[i, 0] * xy[k, 1], xy[k, 0] * xy[i, 1]
        s1 += a
        s2 += b
        mag += abs(a) + abs(b)
    slack = (n + 2) * 4.5e-16
    area = 0.5 * abs(s1 - s2) - slack * mag
    return area >= 0.5 * flat_width * per * (1.0 + slack) and area > 1e-6


def warm_up():
    """Compile (or load from numba's cache) this module's kernels on a tiny input."""
    trace_outer(np.array([[1, 1], [2, 1], [2, 2]], np.int64))
    # a staircase of five cells: the corner and the repeat kernels
    remove_corners(dedupe_closed(np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2], [2, 2]], np.int64)))
    _surely_ring(np.zeros((3, 2)), FLAT_WIDTH)
