"""Layer cells (the paper's Section 4) and their separation into curves (Section 5).

Everything here works on sparse integer cells: a cell is a key ``iy * width + ix`` on the
model's eps grid, so a layer costs its own points and cells, never the area of the build
plate. Colours are bit codes: ``ABOVE = 1`` (RED), ``BELOW = 2`` (BLUE), both (BLACK).

Degenerate cases, by construction:
- a point exactly on the plane (dz = 0; the caller snaps rounding noise of a few ulps to 0)
  counts as above, so a flat face lying on the plane marks its cells RED and the walls below
  it BLUE: the layer shows the material below the face, outlined where RED meets BLUE;
- a surface tangent to the plane from one side gives RED (or BLUE) cells only and, unless
  it touches the other colour, no BLACK cells: it does not cut the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

GRAY, RED, BLUE, BLACK = 0, 1, 2, 3


def lookup(sorted_keys, query):
    """Index of each query key in ``sorted_keys``, or -1 where absent."""
    pos = np.searchsorted(sorted_keys, query)
    pos = np.minimum(pos, len(sorted_keys) - 1)
    found = sorted_keys[pos] == query if len(sorted_keys) else np.zeros(len(query), bool)
    return np.where(found, pos, -1)


@njit(cache=True)
def _lower_bound(keys, x, p):
    """First index of sorted ``keys`` holding at least ``x``, galloping out from the hint ``p``
    (in 0..len(keys)): the next cell of a chain has its boxes' keys near the last one's."""
    m = len(keys)
    step = 1
    if p < m and keys[p] < x:
        lo = hi = p + 1
        while hi < m and keys[hi] < x:
            lo = hi + 1
            step *= 2
            hi = lo + step
        hi = min(hi, m)
    else:
        hi = p
        lo = hi - 1
        while lo >= 0 and keys[lo] >= x:
            hi = lo
            step *= 2
            lo = hi - step
        lo = max(lo + 1, 0)
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(cache=True)
def _box_kernel(sorted_keys, centre, width, out):
    m = len(sorted_keys)
    hint = np.zeros(3, np.int64)
    for c in range(len(centre)):
        for r in range(3):
            # the row's three cells are consecutive keys: one search, then a walk
            base = centre[c] + (r - 1) * width - 1
            p = _lower_bound(sorted_keys, base, hint[r])
            hint[r] = p
            for j in range(3):
                while p < m and sorted_keys[p] < base + j:
                    p += 1
                out[c, 3 * r + j] = p if p < m and sorted_keys[p] == base + j else -1


def box_rows(sorted_keys, centre, width):
    """(k, 9) int64: :func:`lookup` of each centre key's 3 x 3 box, in the order of
    :data:`.refine.OFFSETS` (rows dy = -1, 0, 1, each dx = -1, 0, 1): one binary search a row
    instead of one a cell, and no (k, 9) temporaries."""
    out = np.empty((len(centre), 9), np.int64)
    _box_kernel(np.ascontiguousarray(sorted_keys, np.int64), np.ascontiguousarray(centre, np.int64), int(width), out)
    return out


@njit(cache=True)
def runs_of(order, start, rows):
    """``order[start[i]:start[i + 1]]`` for each ``i`` of ``rows`` that is >= 0, one after
    the other (int64): the points of some cells, without a list of slices to concatenate."""
    total = 0
    for i in rows:
        if i >= 0:
            total += start[i + 1] - start[i]
    out = np.empty(total, np.int64)
    k = 0
    for i in rows:
        if i >= 0:
            for p in range(start[i], start[i + 1]):
                out[k] = order[p]
                k += 1
    return out


def repeated(keys):
    """(k,) bool: which of ``keys`` occur more than once (np.unique's counts > 1, one sort).

    numpy's sort (SIMD) and one comparison of neighbours; the membership test only where some
    key repeats (rare along a chain): 2.6x faster than numba's argsort and a pass over it.
    """
    keys = np.asarray(keys)
    srt = np.sort(keys)
    twice = srt[1:][srt[1:] == srt[:-1]]
    if not len(twice):
        return np.zeros(len(keys), bool)
    return np.isin(keys, twice)


@dataclass(frozen=True, eq=False)
class LayerCells:
    """The cells of one layer.

    Attributes
    ----------
    width : int
        Row length of the key space (cells per row of the model grid).
    keys : (m,) int64
        Sorted keys of all cells holding points (GRAY in the paper).
    colour : (m,) uint8
        RED, BLUE or BLACK per cell, after the RED/BLUE transitions were marked BLACK.
    first_black : (m,) bool
        BLACK because points lie above and below in the cell itself (the paper's Fig. 5).
    point_cell : (n,) int64
        Index into ``keys`` of each slab point.
    sides : (m,) uint8
        RED, BLUE or BLACK per cell from its own points alone (before the transitions).
    """

    width: int
    keys: np.ndarray
    colour: np.ndarray
    first_black: np.ndarray
    point_cell: np.ndarray
    sides: np.ndarray | None = None

    @property
    def black_keys(self):
        return self.keys[self.colour == BLACK]

    def xy(self, keys):
        """(k, 2) int64 cell indices (ix, iy) of ``keys``."""
        return np.column_stack([keys % self.width, keys // self.width])

    def rows(self, cxy):
        """Index into ``keys`` of each cell (ix, iy) of ``cxy`` ((k, 2) int), -1 where empty."""
        cxy = np.asarray(cxy)
        return lookup(self.keys, (cxy[:, 1] * self.width + cxy[:, 0]).astype(np.int64))


def classify(ix, iy, above, width) -> LayerCells:
    """Colour the cells of one layer from its slab points.

    Parameters
    ----------
    ix, iy : (n,) int64
        Cell indices of the slab points (>= 1 and < width - 1: the grid has a margin).
    above : (n,) bool
        Point at or above the plane.
    width : int
    """
    keys = np.ascontiguousarray(iy * width + ix, np.int64)
    # one sort, then one compiled pass: the same cells and colours as np.unique, two bincounts
    # and a sorted lookup per direction (which took three times as long); the order among
    # equal keys does not matter to the pass, so a radix sort (2 / 3 of np.argsort's time)
    order = _radix_argsort(keys)
    uk, inv, colour, marked = _classify_kernel(keys, order, np.ascontiguousarray(above, np.bool_), int(width))
    return LayerCells(width=width, keys=uk, colour=marked, first_black=colour == BLACK, point_cell=inv, sides=colour)


RADIX_BITS = 11


@njit(cache=True)
def _radix_argsort(keys):
    """Stable argsort of int64 ``keys`` (np.argsort(kind="stable")), least significant
    RADIX_BITS first: a few counting passes over the keys' span instead of a comparison sort."""
    n = len(keys)
    order = np.arange(n)
    if n < 2:
        return order
    lo = keys.min()
    span = keys.max() - lo
    size = 1 << RADIX_BITS
    tmp = np.empty(n, np.int64)
    shift = 0
    while shift == 0 or (span >> shift) > 0:
        count = np.zeros(size + 1, np.int64)
        for i in range(n):
            count[((keys[i] - lo) >> shift & (size - 1)) + 1] += 1
        for d in range(size):
            count[d + 1] += count[d]
        for i in range(n):
            p = order[i]
            d = (keys[p] - lo) >> shift & (size - 1)
            tmp[count[d]] = p
            count[d] += 1
        order, tmp = tmp, order
        shift += RADIX_BITS
    return order


@njit(cache=True)
def by_cell(point_cell, m):
    """Points grouped by cell, (order, start): cell i's points are order[start[i]:start[i + 1]],
    in their own order (np.argsort(point_cell, kind="stable"), by one counting pass)."""
    start = np.zeros(m + 1, np.int64)
    for c in point_cell:
        start[c + 1] += 1
    for i in range(m):
        start[i + 1] += start[i]
    at = start[:-1].copy()
    order = np.empty(len(point_cell), np.int64)
    for p in range(len(point_cell)):
        order[at[point_cell[p]]] = p
        at[point_cell[p]] += 1
    return order, start


@njit(cache=True)
def _classify_kernel(keys, order, above, width):
    n = len(keys)
    uk = np.empty(n, np.int64)
    inv = np.empty(n, np.int64)
    colour = np.zeros(n, np.uint8)
    m = -1
    for t in range(n):
        p = order[t]
        k = keys[p]
        if m < 0 or k != uk[m]:
            m += 1
            uk[m] = k
        inv[p] = m
        colour[m] |= RED if above[p] else BLUE
    m += 1
    uk = uk[:m].copy()
    colour = colour[:m].copy()
    # RED next to BLUE in x or y: the surface passes between the two, both become BLACK
    # (both directions read the colours before any transition was marked)
    marked = colour.copy()
    for step in (1, width):
        j = 0
        for i in range(m):
            target = uk[i] + step
            while j < m and uk[j] < target:
                j += 1
            if j == m:
                break
            if uk[j] == target:
                a, b = colour[i], colour[j]
                if (a == RED and b == BLUE) or (a == BLUE and b == RED):
                    marked[i] = BLACK
                    marked[j] = BLACK
    return uk, inv, colour, marked


def neighbour_graph(keys, width):
    """8-neighbour adjacency of a sorted set of cell keys.

    Returns
    -------
    (m, m) scipy.sparse.csr_array, symmetric
    """
    rows, cols = [], []
    for step in (1, width - 1, width, width + 1):
        nb = lookup(keys, keys + step)
        ok = nb >= 0
        rows.append(np.nonzero(ok)[0])
        cols.append(nb[ok])
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    g = sp.csr_array((np.ones(len(r), np.int8), (r, c)), shape=(len(keys), len(keys)))
    return (g + g.T).tocsr()


@njit(cache=True)
def _label8(keys, width):
    # union-find over the four forward neighbours; building a sparse graph for csgraph cost
    # five times as much as the labelling itself
    m = len(keys)
    parent = np.arange(m)
    steps = np.array([1, width - 1, width, width + 1], np.int64)
    # each neighbour's position only moves forward as i does: a walk, not a binary search
    # (numba's scalar searchsorted made this ten times slower)
    at = np.zeros(4, np.int64)
    for i in range(m):
        for s in range(4):
            target = keys[i] + steps[s]
            j = at[s]
            while j < m and keys[j] < target:
                j += 1
            at[s] = j
            if j < m and keys[j] == target:
                a, b = i, j
                while parent[a] != a:
                    parent[a] = parent[parent[a]]
                    a = parent[a]
                while parent[b] != b:
                    parent[b] = parent[parent[b]]
                    b = parent[b]
                if a != b:
                    parent[max(a, b)] = min(a, b)
    # number the components by their first cell, as csgraph.connected_components does
    labels = np.empty(m, np.int32)
    count = 0
    for i in range(m):
        r = i
        while parent[r] != r:
            r = parent[r]
        if r == i:
            labels[i] = count
            count += 1
        else:
            labels[i] = labels[r]
    return labels


def separate(black_keys, width):
    """Split BLACK cells into curves: 8-connected components (the paper's 3 x 3 mask).

    Parameters
    ----------
    black_keys : (m,) int64
        Sorted.
    width : int

    Returns
    -------
    labels : (m,) int32
        Component of each cell, 0 .. count - 1, numbered in order of each one's first cell.
    """
    return _label8(np.ascontiguousarray(black_keys, np.int64), int(width))


def warm_up():
    """Compile (or load from numba's cache) this module's kernels on a tiny input."""
    separate(np.array([0, 1], np.int64), 4)
    classify(np.array([1, 2], np.int64), np.array([1, 1], np.int64), np.array([True, False]), 4)
    box_rows(np.array([5, 6], np.int64), np.array([5], np.int64), 4)
    runs_of(np.arange(2), np.array([0, 1, 2]), np.array([-1, 1]))
    by_cell(np.array([1, 0, 1], np.int64), 2)
