"""Sub-cell placement of boundary samples from the points themselves.

A cell centre is only good to about half a cell. Around each boundary cell we take the slab
points of its 3 x 3 neighbourhood (a box 3 eps wide and 2 eps tall, centred on the plane),
fit a plane to them (principal axes of their covariance) and move the sample to the nearest
point of that plane's trace on the slicing plane. The error is then set by the curvature
over the box (r^2 kappa / 2, micrometres for CAD parts) instead of the grid.

The covariances come from per-cell moment sums (one compiled pass over the slab), shifted to
each boundary cell's frame and added over the nine neighbours.
Where the fit is not trustworthy (too few points, the surface nearly parallel to the plane,
points not on one plane as at a crease or where two walls meet, or a shift of more than 1.5
cells) the cell centre is kept.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..tol import tol
from .cells import BLUE, RED, LayerCells, box_rows

MIN_POINTS = tol.refine.min_points
MIN_SLOPE = tol.refine.min_slope
MAX_FLATNESS = tol.refine.max_flatness
MAX_SHIFT = tol.refine.max_shift
MIN_PLANE_SPREAD = tol.refine.min_plane_spread

#: Columns of a moment row (:func:`cell_moments`): the count, then the sums of x, y, z, xx,
#: xy, xz, yy, yz, zz; MOMENTS of them. A by-surface row (:func:`surface_moments`) has one
#: more, ABOVE: how many of its points lie on or above the plane.
COUNT, MOMENTS, ABOVE = 0, 10, 10


@njit(cache=True)
def _add_point(a, x, y, z):
    """Add one point to a moment row: n, x, y, z, xx, xy, xz, yy, yz, zz."""
    a[0] += 1.0
    a[1] += x
    a[2] += y
    a[3] += z
    a[4] += x * x
    a[5] += x * y
    a[6] += x * z
    a[7] += y * y
    a[8] += y * z
    a[9] += z * z


@njit(cache=True)
def _moments(inv, lx, ly, lz, m):
    # one pass instead of ten bincounts over the slab
    acc = np.zeros((m, MOMENTS))
    for k in range(len(inv)):
        _add_point(acc[inv[k]], lx[k], ly[k], lz[k])
    return acc


def cell_moments(cells: LayerCells, lx, ly, lz):
    """(m, 10) float64 moment sums per cell: n, x, y, z, xx, xy, xz, yy, yz, zz (cell frame)."""
    f = np.ascontiguousarray
    return _moments(f(cells.point_cell, np.int64), f(lx, float), f(ly, float), f(lz, float), len(cells.keys))


OFFSETS = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], dtype=np.int64)


# the four 2 x 2 blocks of the 3 x 3 neighbourhood that contain the centre cell (index 4)
_BLOCKS = np.array([[0, 1, 3, 4], [1, 2, 4, 5], [3, 4, 6, 7], [4, 5, 7, 8]])


@njit(cache=True)
def _plane_normal(a):
    """The unit normal (vx, vy, vz) of the plane through the points of moment sums ``a`` (the
    smallest eigenvector of their covariance, by the trigonometric solution of the
    characteristic cubic and the longest cross product of two rows of A - lambda I), with
    what :func:`_crossing` goes on with: the mean (mx, my, mz), the smallest and middle
    eigenvalues and the covariance's a00, a01, a11."""
    n = max(a[0], 1.0)
    mx, my, mz = a[1] / n, a[2] / n, a[3] / n
    a00, a01, a02 = a[4] / n - mx * mx, a[5] / n - mx * my, a[6] / n - mx * mz
    a11, a12, a22 = a[7] / n - my * my, a[8] / n - my * mz, a[9] / n - mz * mz
    q = (a00 + a11 + a22) / 3
    p1 = a01 * a01 + a02 * a02 + a12 * a12
    p = np.sqrt(((a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2 * p1) / 6)
    ps = p if p > 0 else 1.0
    b00, b11, b22 = (a00 - q) / ps, (a11 - q) / ps, (a22 - q) / ps
    b01, b02, b12 = a01 / ps, a02 / ps, a12 / ps
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(min(max(det / 2, -1.0), 1.0)) / 3
    big = q + 2 * p * np.cos(phi)
    small = q + 2 * p * np.cos(phi + 2 * np.pi / 3)
    mid = 3 * q - big - small
    # eigenvector: the longest cross product of two rows of A - small I
    r0 = (a00 - small, a01, a02)
    r1 = (a01, a11 - small, a12)
    r2 = (a02, a12, a22 - small)
    best, vx, vy, vz = -1.0, 0.0, 0.0, 1.0
    for u, v in ((r0, r1), (r0, r2), (r1, r2)):
        cx = u[1] * v[2] - u[2] * v[1]
        cy = u[2] * v[0] - u[0] * v[2]
        cz = u[0] * v[1] - u[1] * v[0]
        nn = np.sqrt(cx * cx + cy * cy + cz * cz)
        if nn > best:
            best, vx, vy, vz = nn, cx, cy, cz
    if best > 0:
        vx, vy, vz = vx / best, vy / best, vz / best
    else:
        vx, vy, vz = 0.0, 0.0, 1.0
    return vx, vy, vz, mx, my, mz, small, mid, a00, a01, a11


@njit(cache=True)
def _crossing(a):
    """Shift of the centre to the fitted plane's trace, and whether the fit is trustworthy.

    The plane is the principal axes of the points' covariance (from the moment sums ``a``,
    in the centre cell's frame); its smallest eigenvector, by the trigonometric solution of the
    characteristic cubic and the longest cross product of two rows of A - lambda I, is the
    normal. The sample moves to the nearest point of the plane's trace on z = 0.

    Returns
    -------
    sx, sy : float
        Shift, cells.
    ok : bool
    flatness : float
        Smallest over middle eigenvalue: 0 for points on one plane.
    spread : float
        Points' variance along the trace less the square of the sample's offset from their mean.
    nx, ny : float
        The trace's unit normal in the plane (its direction is (-ny, nx)).
    slope : float
        |n_xy|: the plane's unit normal's part in the slicing plane (0 for a plane parallel to it).
    """
    vx, vy, vz, mx, my, mz, small, mid, a00, a01, a11 = _plane_normal(a)
    slope = np.sqrt(vx * vx + vy * vy)
    d = vx * mx + vy * my + vz * mz
    f = d / max(slope, 1e-12) ** 2
    sx, sy = vx * f, vy * f
    flat = small / max(mid, 1e-300)
    ok = (a[0] >= MIN_POINTS) and (slope >= MIN_SLOPE) and (flat <= MAX_FLATNESS) and (sx * sx + sy * sy <= MAX_SHIFT**2)
    # along the trace (tx, ty): the points' variance, less the square of the sample's offset
    # from their mean; a curve of curvature k bends k * spread / 2 away from the fitted line
    tx, ty = -vy / max(slope, 1e-12), vx / max(slope, 1e-12)
    along = (sx - mx) * tx + (sy - my) * ty
    spread = a00 * tx * tx + 2 * a01 * tx * ty + a11 * ty * ty - along * along
    return sx, sy, ok, flat, spread, vx / max(slope, 1e-12), vy / max(slope, 1e-12), slope


@njit(cache=True)
def _spans_plane(a):
    """Whether the points of moment sums ``a`` spread over a plane rather than along a line:
    their covariance's middle eigenvalue over its trace is at least MIN_PLANE_SPREAD."""
    n = max(a[0], 1.0)
    mid = _plane_normal(a)[7]
    total = (a[4] + a[7] + a[9]) / n - (a[1] * a[1] + a[2] * a[2] + a[3] * a[3]) / (n * n)
    return mid >= MIN_PLANE_SPREAD * total


@njit(cache=True)
def _moved(m, dx, dy, out):
    """A cell's moment sums moved into a neighbour's frame (x -> x + dx, y -> y + dy)."""
    n = m[0]
    out[0] = n
    out[1] = m[1] + n * dx
    out[2] = m[2] + n * dy
    out[3] = m[3]
    out[4] = m[4] + 2 * dx * m[1] + n * dx * dx
    out[5] = m[5] + dy * m[1] + dx * m[2] + n * dx * dy
    out[6] = m[6] + dx * m[3]
    out[7] = m[7] + 2 * dy * m[2] + n * dy * dy
    out[8] = m[8] + dy * m[3]
    out[9] = m[9]


#: a cell's own points lie above and below the plane (the code BLACK has in ``sides``)
BOTH = RED | BLUE


@njit(cache=True)
def _block_sides(row, blocks, b, sides):
    """RED, BLUE or both (BOTH) from the own points of block ``b``'s cells (``b`` past the
    last block: the centre cell alone)."""
    side = 0
    for j in range(blocks.shape[1] if b < blocks.shape[0] else 1):
        i = row[blocks[b, j]] if b < blocks.shape[0] else row[4]
        if i >= 0:
            side |= sides[i]
    return side


@njit(cache=True)
def _refine_kernel(idx, moments, offsets, blocks, shift, ok, whole=None, spread=None, sides=None, slope=None):
    k = idx.shape[0]
    local = np.zeros((9, MOMENTS))
    acc = np.zeros(MOMENTS)
    for c in range(k):
        # the neighbours' moments moved into the centre cell's frame
        for j in range(9):
            i = idx[c, j]
            if i < 0:
                local[j, :] = 0.0
                continue
            _moved(moments[i], offsets[j, 0], offsets[j, 1], local[j])
        for t in range(MOMENTS):
            acc[t] = local[:, t].sum()
        sx, sy, good, _, sp, _, _, sl = _crossing(acc)
        if slope is not None:
            slope[c] = sl
        if whole is not None:
            whole[c] = good
        if spread is not None:
            spread[c] = sp if good else np.nan
        if not good:
            # the four 2 x 2 blocks, then the cell alone (a sliver thinner than the blocks)
            best = np.inf
            for b in range(blocks.shape[0] + 1):
                for t in range(MOMENTS):
                    if b < blocks.shape[0]:
                        acc[t] = local[blocks[b, 0], t] + local[blocks[b, 1], t] + local[blocks[b, 2], t] + local[blocks[b, 3], t]
                    else:
                        acc[t] = local[4, t]
                bx, by, bok, bflat, _, _, _, _ = _crossing(acc)
                # points on one side of the plane only: the trace is where their surface would
                # cross it if it went on, and it may end first (a wall under a face that meets
                # it at an edge dipping below the plane, soapbox.stp)
                if sides is not None and _block_sides(idx[c], blocks, b, sides) != BOTH:
                    bok = False
                if bok and bflat < best:
                    best, sx, sy, good = bflat, bx, by, True
        shift[c, 0], shift[c, 1], ok[c] = sx, sy, good


@njit(cache=True)
def surface_moments(inv, sid, lx, ly, lz, m):
    """Moment sums per (cell, surface) pair, and how many of each pair's points lie above.

    Returns
    -------
    start : (m + 1,) int64
        Cell c's pairs are ``start[c]:start[c + 1]``.
    surface : (p,) int64
    acc : (p, MOMENTS + 1) float64
        The moments of :func:`cell_moments`, then (column ABOVE) the count of points with z >= 0.
    """
    n = len(inv)
    count = np.zeros(m + 1, np.int64)
    for k in range(n):
        count[inv[k] + 1] += 1
    first = np.cumsum(count)
    fill = first[:-1].copy()
    order = np.empty(n, np.int64)
    for k in range(n):
        order[fill[inv[k]]] = k
        fill[inv[k]] += 1
    start = np.zeros(m + 1, np.int64)
    surface = np.empty(n, np.int64)
    acc = np.zeros((n, MOMENTS + 1))
    p = 0
    for c in range(m):
        lo = p
        for t in range(first[c], first[c + 1]):
            k = order[t]
            q = -1
            for r in range(lo, p):
                if surface[r] == sid[k]:
                    q = r
                    break
            if q < 0:
                q = p
                surface[q] = sid[k]
                p += 1
            _add_point(acc[q], lx[k], ly[k], lz[k])
            if lz[k] >= 0:
                acc[q, ABOVE] += 1.0
        start[c + 1] = p
    return start, surface[:p], acc[:p]


MAX_SURFACES = tol.refine.max_surfaces
#: Columns of a row of :func:`surface_traces`.
TRACE = 5


@njit(cache=True)
def _cell_traces(row, start, surface, acc, offsets, sids, sums, above, below, moved, out):
    """Each surface's own plane over one cell's 3 x 3 box (``row``: the nine cells' indices,
    -1 where empty), where that surface crosses the plane there (points above and below).

    Fills ``out[:found]`` with (sx, sy, surface, nx, ny): the shift to the trace, the
    surface and the trace's unit normal, and returns ``found``; the other arguments are
    work arrays of MAX_SURFACES rows (and ``moved`` one of MOMENTS).
    """
    used = 0
    sums[:, :] = 0.0
    above[:] = 0  # bit j: the surface has points above in cell j
    below[:] = 0
    for j in range(9):
        i = row[j]
        if i < 0:
            continue
        for p in range(start[i], start[i + 1]):
            slot = -1
            for r in range(used):
                if sids[r] == surface[p]:
                    slot = r
                    break
            if slot < 0:
                if used == MAX_SURFACES:
                    continue
                slot = used
                sids[slot] = surface[p]
                used += 1
            _moved(acc[p], offsets[j, 0], offsets[j, 1], moved)
            for t in range(MOMENTS):
                sums[slot, t] += moved[t]
            sums[slot, ABOVE] += acc[p, ABOVE]
            if acc[p, ABOVE] > 0:
                above[slot] |= 1 << j
            if acc[p, ABOVE] < acc[p, COUNT]:
                below[slot] |= 1 << j
    found = 0
    for r in range(used):
        if above[r] == 0 or below[r] == 0:
            continue  # all above or all below: the surface does not cross the plane here
        sx, sy, good, _, _, nx, ny, _ = _crossing(sums[r, :MOMENTS])
        # the surface must have points above and below within half a cell of its trace:
        # beyond the end of a trimmed face (the tip of a thread) its plane's trace runs
        # on, the face not
        near = 0
        for ex in (-0.5, 0.5):
            for ey in (-0.5, 0.5):
                cx = int(np.floor(sx + ex + 0.5)) + 1
                cy = int(np.floor(sy + ey + 0.5)) + 1
                if 0 <= cx < 3 and 0 <= cy < 3:
                    near |= 1 << (cy * 3 + cx)
        # points along one line (a face's single row of samples in the box) fix no plane:
        # its "trace" runs through them in any direction
        if good and (above[r] & near) and (below[r] & near) and _spans_plane(sums[r, :MOMENTS]):
            out[found, 0], out[found, 1], out[found, 2], out[found, 3], out[found, 4] = sx, sy, sids[r], nx, ny
            found += 1
    return found


@njit(cache=True)
def _by_surface_kernel(idx, rows, start, surface, acc, offsets, shift, ok):
    # for the cells whose combined fit failed: each surface's own plane over the 3 x 3 box,
    # where exactly one surface crosses the plane there (points above and below)
    sids = np.empty(MAX_SURFACES, np.int64)
    sums = np.zeros((MAX_SURFACES, MOMENTS + 1))
    above = np.zeros(MAX_SURFACES, np.int64)
    below = np.zeros(MAX_SURFACES, np.int64)
    moved = np.zeros(MOMENTS)
    out = np.zeros((MAX_SURFACES, TRACE))
    for c in rows:
        found = _cell_traces(idx[c], start, surface, acc, offsets, sids, sums, above, below, moved, out)
        # two crossing surfaces (a crease, or two bodies passing through each other): which
        # trace is the boundary is not a local question; left to the blocks and the fit
        if found == 1:
            shift[c, 0], shift[c, 1], ok[c] = out[0, 0], out[0, 1], True


@njit(cache=True)
def _traces_kernel(idx, start, surface, acc, offsets, traces, count):
    sids = np.empty(MAX_SURFACES, np.int64)
    sums = np.zeros((MAX_SURFACES, MOMENTS + 1))
    above = np.zeros(MAX_SURFACES, np.int64)
    below = np.zeros(MAX_SURFACES, np.int64)
    moved = np.zeros(MOMENTS)
    for c in range(idx.shape[0]):
        count[c] = _cell_traces(idx[c], start, surface, acc, offsets, sids, sums, above, below, moved, traces[c])


def surface_traces(chain_keys, cells: LayerCells, by_surface):
    """Every surface's own crossing of the plane near each of some cells.

    Parameters
    ----------
    chain_keys : (k,) int64
    cells : LayerCells
    by_surface : tuple
        :func:`surface_moments` of the layer.

    Returns
    -------
    traces : (k, MAX_SURFACES, TRACE) float64
        Per cell, rows (x, y, surface, nx, ny): the nearest point of each crossing surface's
        fitted trace to the cell centre (grid units), as :func:`refine` places a sample on
        one surface alone, and the trace's unit normal.
    count : (k,) int64
        How many rows of each cell's ``traces`` are filled.
    """
    idx = box_rows(cells.keys, chain_keys, cells.width)
    traces = np.zeros((len(chain_keys), MAX_SURFACES, TRACE))
    count = np.zeros(len(chain_keys), np.int64)
    _traces_kernel(idx, *by_surface, OFFSETS.astype(np.float64), traces, count)
    traces[:, :, :2] += (cells.xy(chain_keys) + 0.5)[:, None, :]
    return traces, count


def refine(chain_keys, cells: LayerCells, moments, by_surface=None, cell_points=None):
    """Sub-cell positions of boundary cells, in cell units of the model grid.

    The plane is fitted to the 3 x 3 neighbourhood; where those points are not on one plane
    (a crease between two faces runs through it, or two walls of a sliver), to the flattest of
    the four 2 x 2 blocks around the cell or the cell alone, which usually hold one face only,
    of those whose cells hold points both above and below the plane (``cells.sides``). One compiled pass per chain: the fallback is a branch per cell, and the whole-array
    version spent its time moving (k, 9, 10) temporaries.

    Where the points of several surfaces share the neighbourhood (two walls of a thin
    edge, a face meeting another that lies just under the plane), and the surfaces are known,
    the one surface that crosses the plane there is fitted on its own; where none or several
    do, the blocks as above.

    Parameters
    ----------
    chain_keys : (k,) int64
    cells : LayerCells
    moments : (m, 10) float64
        From :func:`cell_moments`.
    by_surface : callable, optional
        Returns :func:`surface_moments` of the layer (called at most when needed).
    cell_points : callable, optional
        The points of some cells (:func:`.layer.point_lookups`): a by-surface trace is kept
        only where its surface's points lie near it (:func:`_near_points`).

    Returns
    -------
    xy : (k, 2) float64
        Positions in grid units (cell (ix, iy) spans [ix, ix + 1) x [iy, iy + 1)).
    refined : (k,) bool
        Where a plane fit was used.
    spread : (k,) float64
        For the 3 x 3 fits, the points' variance along the trace less the square of the
        sample's offset from their mean (cells^2; NaN elsewhere): see :func:`bend`.
    slope : (k,) float64
        |n_xy| of the plane fitted to all the points of each cell's 3 x 3 box (the unit
        normal's part in the slicing plane; 0 for a box parallel to it), whether or not its
        fit was used.
    """
    idx = box_rows(cells.keys, chain_keys, cells.width)  # (k, 9)
    shift = np.zeros((len(chain_keys), 2))
    ok = np.zeros(len(chain_keys), bool)
    whole = np.zeros(len(chain_keys), bool)
    spread = np.full(len(chain_keys), np.nan)
    slope = np.zeros(len(chain_keys))
    offsets = OFFSETS.astype(np.float64)
    _refine_kernel(idx, np.ascontiguousarray(moments), offsets, _BLOCKS, shift, ok, whole, spread, cells.sides, slope)
    if by_surface is not None and not whole.all():
        rows = np.nonzero(~whole)[0]
        fs, fok = shift[rows].copy(), np.zeros(len(rows), bool)
        _by_surface_kernel(idx[rows], np.arange(len(rows)), *by_surface(), offsets, fs, fok)
        if cell_points is not None and fok.any():
            fok[fok] = _near_points(chain_keys[rows[fok]], fs[fok], cells, by_surface(), cell_points)
        shift[rows[fok]] = fs[fok]
        ok[rows[fok]] = True
    xy = cells.xy(chain_keys) + 0.5
    xy = xy + np.where(ok[:, None], shift, 0.0)
    return xy, ok, spread, slope


MAX_TRACE_GAP = tol.refine.max_trace_gap


def _near_points(keys, shifts, cells: LayerCells, by_surface, cell_points):
    """(k,) bool: where the one surface crossing the plane in each cell's 3 x 3 box has
    points above and below within MAX_TRACE_GAP of its trace's sample (``shifts`` from the
    cell centres).

    :func:`_cell_traces` asks the same of the cells near the sample; a cell holds the points of
    a face's edge and the sample may still lie most of a cell past that edge, where the face's
    plane runs on and the face does not (screw.step z 41.95, the dome's trace 0.67 cells
    into the slot's tip).
    """
    traces, _ = surface_traces(keys, cells, by_surface)
    cols = cells.xy(keys)
    centres = cols + 0.5
    return np.array([has_points(box_points(cols[k], cells, cell_points), centres[k] + shifts[k], traces[k, 0, 2])
                     for k in range(len(keys))], bool)


def box_points(cell, cells: LayerCells, cell_points):
    """The points of ``cell``'s 3 x 3 box: (g, h, sid) as ``cell_points`` gives them."""
    return cell_points(cells.rows(np.asarray(cell, np.int64) + OFFSETS))


def has_points(points, at, surface):
    """Whether ``surface`` has points above and below the plane within MAX_TRACE_GAP of the
    point ``at`` (grid units) among ``points`` (:func:`box_points` of the sample's cell):
    beyond a face's edge its trace runs on, the face not (:func:`_near_points`)."""
    g, h, sid = points
    mine = sid == surface
    d = np.linalg.norm(g[mine] - at, axis=1)
    up = h[mine] >= 0
    return bool((d[up] <= MAX_TRACE_GAP).any() and (d[~up] <= MAX_TRACE_GAP).any())


MAX_BEND_CURVATURE = tol.refine.max_bend_curvature
MAX_BEND = tol.refine.max_bend


def bend(xy, spread, closed, k=2):
    """Undo the plane fit's chord bias on curved boundaries.

    A line fitted to points along an arc of curvature c lies inside the arc; at a sample the
    arc is c * spread / 2 farther out (spread from :func:`refine`). The curvature comes from
    the circle through the samples k either side. Matters where the section's radius is a
    few cells (a small boss, the tip of a cone); on larger radii it is micrometres.

    Parameters
    ----------
    xy : (n, 2) float64
        Ordered samples, cells.
    spread : (n,) float64
    closed : bool

    Returns
    -------
    (n, 2) float64
    """
    n = len(xy)
    if n < 2 * k + 3:
        return xy
    out = np.empty((n, 2))
    _bend_kernel(np.ascontiguousarray(xy, np.float64), np.ascontiguousarray(spread, np.float64), bool(closed), int(k),
                 MAX_BEND, MAX_BEND_CURVATURE, out)
    return out


@njit(cache=True)
def _bend_kernel(xy, spread, closed, k, max_bend, max_curvature, out):
    # one pass, operation for operation what the whole-array form computed (its dozen (n, 2)
    # temporaries cost more than the arithmetic)
    n = len(xy)
    for i in range(n):
        ia, ic = ((i - k) % n, (i + k) % n) if closed else (max(i - k, 0), min(i + k, n - 1))
        ax, ay, bx, by, cx, cy = xy[ia, 0], xy[ia, 1], xy[i, 0], xy[i, 1], xy[ic, 0], xy[ic, 1]
        out[i, 0], out[i, 1] = bx, by
        s = spread[i]
        if not np.isfinite(s) or (not closed and (i < k or i >= n - k)):
            continue
        abx, aby, bcx, bcy, acx, acy = bx - ax, by - ay, cx - bx, cy - by, cx - ax, cy - ay
        cross = abx * bcy - aby * bcx
        lac = np.sqrt(acx * acx + acy * acy)
        lens = np.sqrt(abx * abx + aby * aby) * np.sqrt(bcx * bcx + bcy * bcy) * lac
        curv = 2 * cross / max(lens, 1e-300) if lens > 0 else 0.0  # > 0 turning left
        if not abs(curv) <= max_curvature:
            continue
        # the left normal of the chord a -> c points to the centre where the chain turns left
        d = max(lac, 1e-300)
        step = min(max(curv * s / 2, -max_bend), max_bend)
        # away from the centre of curvature
        out[i, 0] = bx - step * (-acy / d)
        out[i, 1] = by - step * (acx / d)


HEIGHT_SLOPE = tol.refine.height_slope


MAX_HEIGHT_RESIDUAL = tol.refine.max_height_residual
MIN_GRADIENT = tol.refine.min_gradient
CELL_MARGIN = tol.refine.cell_margin


#: Normal equations of a height field more ill-conditioned than this (points along a line, a
#: few points) are solved by least squares instead (the minimum-norm fit): their rounding
#: error, about the condition number times 1e-16, would pass 1e-10 of the coefficients
MAX_GRAM_CONDITION = 1e6
#: fewer points than this fix no quadratic height field (six coefficients, with room to spare)
MIN_HEIGHT_POINTS = 12


def height_crossing(pts, dz, reach=0.5 + CELL_MARGIN):
    """Where the plane fit fails because the surface is nearly parallel to the plane: fit its
    height over the plane as a quadratic z(x, y) and step from the cell centre to the
    quadratic's zero set (Newton along the gradient).

    A surface close to parallel to the plane is a good height field, and it bends over the
    box more than it tilts, which a plane cannot follow. A crease or two walls are no height
    field: the residual refuses them. So is a crossing outside the sample's own cell.

    Parameters
    ----------
    pts : (k, 2) float64
        The 3 x 3 neighbourhood's points relative to the centre cell's centre, cells.
    dz : (k,) float64
        Their heights over the plane, cells.

    reach : float
        How far (cells, in x and in y) from the cell centre the crossing may lie.

    Returns
    -------
    (2,) float64 or None
        The shift of the sample from the cell centre, cells.
    """
    shift, found = height_crossings(pts, dz, np.array([0, len(pts)]), reach)
    return shift[0] if found[0] else None


def height_crossings(pts, dz, start, reach=0.5 + CELL_MARGIN):
    """:func:`height_crossing` of many boxes at once: box i's points are
    ``pts[start[i]:start[i + 1]]``.

    The quadratics come from the boxes' stacked normal equations, one solve for all, and
    Newton steps them all together (one least-squares call a box: 3.5 s of the teapot's
    slice, 15,669 boxes; now 0.9 s).

    Parameters
    ----------
    pts : (n, 2) float64
        The boxes' points relative to their centre cells' centres, cells.
    dz : (n,) float64
        Their heights over the plane, cells.
    start : (m + 1,) int
    reach : float

    Returns
    -------
    shift : (m, 2) float64
        Each box's shift of the sample from the cell centre, cells (0 where none found).
    found : (m,) bool
    """
    start = np.asarray(start, np.int64)
    counts = np.diff(start)
    shift, found = np.zeros((len(counts), 2)), np.zeros(len(counts), bool)
    boxes = np.nonzero(counts >= MIN_HEIGHT_POINTS)[0]
    if not len(boxes):
        return shift, found
    # the points of those boxes, box after box, and where each box's run begins
    size = counts[boxes]
    first = np.concatenate([[0], np.cumsum(size)[:-1]])
    idx = np.repeat(start[boxes] - first, size) + np.arange(size.sum())
    x, y, h = pts[idx, 0], pts[idx, 1], dz[idx]
    a = np.column_stack([np.ones_like(x), x, y, x * x, x * y, y * y])
    coef = _height_fields(*_normal_sums(a, h, first, size), a, h, first, size)
    box = np.repeat(np.arange(len(boxes)), size)
    residual = np.einsum("ij,ij->i", a, coef[box]) - h
    fits = np.sqrt(np.bincount(box, residual * residual, len(boxes)) / size) <= MAX_HEIGHT_RESIDUAL
    p, ok = _zero_set_steps(coef[fits])
    ok &= np.abs(p).max(axis=1) <= reach
    # farther, and the crossing found is another part of the surface than the cell's own (a
    # face a fraction of a degree off the plane crosses it anywhere a micrometre puts it)
    placed = boxes[fits][ok]
    shift[placed], found[placed] = p[ok], True
    return shift, found


def _normal_sums(a, h, first, size):
    """Each box's normal equations, the sums over its rows of ``a``: (m, 6, 6) a^T a and
    (m, 6) a^T h, as ``np.add.reduceat`` of the outer products gives them, without its
    (n, 6, 6) temporary: a compiled pass (:func:`_reduceat_kernel`) where every box has 9 rows
    or more, which keeps to the branches of numpy's sum that it mirrors."""
    if len(size) and size.min() >= 9:
        w = a.shape[1]
        sums = _reduceat_kernel(np.ascontiguousarray(a, np.float64), np.ascontiguousarray(h, np.float64),
                                np.ascontiguousarray(first, np.int64), np.ascontiguousarray(size, np.int64))
        return sums[:, : w * w].reshape(-1, w, w), sums[:, w * w :]
    return np.add.reduceat(a[:, :, None] * a[:, None, :], first), np.add.reduceat(a * h[:, None], first)


@njit(cache=True)
def _terms(a, h, k, out):
    """Row ``k``'s terms of the normal equations: a_i a_j (at i w + j), then a_i h."""
    w = a.shape[1]
    for i in range(w):
        for j in range(w):
            out[i * w + j] = a[k, i] * a[k, j]
        out[w * w + i] = a[k, i] * h[k]


@njit(cache=True)
def _pairwise(a, h, lo, n, res, r, t):
    """numpy's pairwise sum (``pairwise_sum_DOUBLE``, n >= 8) of rows ``lo:lo + n``' terms,
    into ``res``: eight running sums in blocks of 128, combined as a tree, the rest in order;
    longer runs halved on a multiple of 8. ``r`` (8, terms) and ``t`` (terms,): work arrays."""
    if n > 128:
        n2 = n // 2
        n2 -= n2 % 8
        left, right = np.empty(len(res)), np.empty(len(res))
        _pairwise(a, h, lo, n2, left, r, t)
        _pairwise(a, h, lo + n2, n - n2, right, r, t)
        for c in range(len(res)):
            res[c] = left[c] + right[c]
        return
    for j in range(8):
        _terms(a, h, lo + j, r[j])
    i = 8
    while i < n - n % 8:
        for j in range(8):
            _terms(a, h, lo + i + j, t)
            for c in range(len(t)):
                r[j, c] += t[c]
        i += 8
    for c in range(len(res)):
        res[c] = ((r[0, c] + r[1, c]) + (r[2, c] + r[3, c])) + ((r[4, c] + r[5, c]) + (r[6, c] + r[7, c]))
    while i < n:
        _terms(a, h, lo + i, t)
        for c in range(len(t)):
            res[c] += t[c]
        i += 1


@njit(cache=True)
def _reduceat_kernel(a, h, first, size):
    # reduceat keeps each run's first row and adds the pairwise sum of the others to it
    w = a.shape[1]
    out = np.empty((len(first), w * w + w))
    r, t, rest = np.empty((8, w * w + w)), np.empty(w * w + w), np.empty(w * w + w)
    for b in range(len(first)):
        _terms(a, h, first[b], out[b])
        _pairwise(a, h, first[b] + 1, size[b] - 1, rest, r, t)
        for c in range(w * w + w):
            out[b, c] += rest[c]
    return out


def _height_fields(gram, rhs, a, h, first, size):
    """(m, 6) quadratics' coefficients from the stacked normal equations ``gram`` c = ``rhs``;
    least squares on the rows of ``a`` and ``h`` where ``gram`` is ill-conditioned."""
    coef = np.zeros(rhs.shape)
    good = np.linalg.cond(gram) < MAX_GRAM_CONDITION
    if good.any():
        coef[good] = np.linalg.solve(gram[good], rhs[good, :, None])[..., 0]
    for i in np.nonzero(~good)[0]:
        run = slice(first[i], first[i] + size[i])
        coef[i] = np.linalg.lstsq(a[run], h[run], rcond=None)[0]
    return coef


def _zero_set_steps(coef, steps=12):
    """Newton steps along the gradient from (0, 0) to the zero set of each quadratic ``coef``
    (rows c0, cx, cy, cxx, cxy, cyy): the points (m, 2) and where they converged."""
    c0, cx, cy, cxx, cxy, cyy = coef.T
    p = np.zeros((len(coef), 2))
    f_last = np.zeros(len(coef))
    live = np.ones(len(coef), bool)  # still stepping
    flat = np.zeros(len(coef), bool)  # the gradient vanished on the way
    for _ in range(steps):
        i = np.nonzero(live)[0]
        if not len(i):
            break
        px, py = p[i, 0], p[i, 1]
        f = c0[i] + cx[i] * px + cy[i] * py + cxx[i] * px**2 + cxy[i] * px * py + cyy[i] * py**2
        gx = cx[i] + 2 * cxx[i] * px + cxy[i] * py
        gy = cy[i] + cxy[i] * px + 2 * cyy[i] * py
        gg = gx * gx + gy * gy
        stop = gg < MIN_GRADIENT**2
        flat[i[stop]], live[i[stop]] = True, False
        i, f, gx, gy, gg = i[~stop], f[~stop], gx[~stop], gy[~stop], gg[~stop]
        p[i, 0] -= f * gx / gg
        p[i, 1] -= f * gy / gg
        f_last[i] = f
        live[i[np.abs(f) < 1e-9]] = False
    return p, ~flat & (np.abs(f_last) <= 1e-6)


def warm_up():
    """Compile (or load from numba's cache) this module's kernels on empty input."""
    # the signature refine() calls with (a six-argument form would compile a second, unused one)
    _refine_kernel(np.zeros((0, 9), np.int64), np.zeros((0, MOMENTS)), np.zeros((9, 2)), np.zeros((4, 4), np.int64),
                   np.zeros((0, 2)), np.zeros(0, bool), np.zeros(0, bool), np.zeros(0), np.zeros(0, np.uint8), np.zeros(0))
    _moments(np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0), 0)
    _reduceat_kernel(np.ones((9, 6)), np.ones(9), np.zeros(1, np.int64), np.full(1, 9, np.int64))
    for closed in (True, False):
        bend(np.zeros((8, 2)), np.zeros(8), closed)
    # the per-surface fits, as a layer of several surfaces calls them
    by_surface = surface_moments(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0), np.zeros(0),
                                 np.zeros(0), 0)
    _by_surface_kernel(np.zeros((0, 9), np.int64), np.zeros(0, np.int64), *by_surface, OFFSETS.astype(np.float64),
                       np.zeros((0, 2)), np.zeros(0, bool))
    _traces_kernel(np.zeros((0, 9), np.int64), *by_surface, OFFSETS.astype(np.float64),
                   np.zeros((0, MAX_SURFACES, TRACE)), np.zeros(0, np.int64))
