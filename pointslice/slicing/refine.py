"""Sub-cell placement of boundary samples from the points themselves.

A cell centre is only good to about half a cell. Around each boundary cell we take the slab
points of its 3 x 3 neighbourhood (a box 3 eps wide and 2 eps tall, centred on the plane),
fit a plane to them (principal axes of their covariance) and move the sample to the nearest
point of that plane's trace on the slicing plane. The error is then set by the curvature
over the box (r^2 kappa / 2, micrometres for CAD parts) instead of the grid.

The covariances come from per-cell moment sums (bincount), shifted to each boundary cell's
frame and added over the nine neighbours, so the whole layer is a handful of array passes.
Where the fit is not trustworthy (too few points, the surface nearly parallel to the plane,
points not on one plane as at a crease or where two walls meet, or a shift of more than 1.5
cells) the cell centre is kept.
"""

from __future__ import annotations

import numpy as np

from .cells import LayerCells, _lookup

MIN_POINTS = 6
MIN_SLOPE = 0.02  # |n_xy| of the fitted plane's unit normal: below, the trace is ill-defined
MAX_FLATNESS = 0.05  # smallest / middle eigenvalue
MAX_SHIFT = 1.5  # cells


def cell_moments(cells: LayerCells, lx, ly, lz):
    """(m, 10) float64 moment sums per cell: n, x, y, z, xx, xy, xz, yy, yz, zz (cell frame)."""
    inv = cells.point_cell
    m = len(cells.keys)
    cols = (np.ones_like(lx), lx, ly, lz, lx * lx, lx * ly, lx * lz, ly * ly, ly * lz, lz * lz)
    return np.stack([np.bincount(inv, weights=c, minlength=m) for c in cols], axis=1)


def refine(chain_keys, cells: LayerCells, moments):
    """Sub-cell positions of boundary cells, in cell units of the model grid.

    Parameters
    ----------
    chain_keys : (k,) int64
    cells : LayerCells
    moments : (m, 10) float64
        From :func:`cell_moments`.

    Returns
    -------
    xy : (k, 2) float64
        Positions in grid units (cell (ix, iy) spans [ix, ix + 1) x [iy, iy + 1)).
    refined : (k,) bool
        Where the plane fit was used.
    """
    w = cells.width
    acc = np.zeros((len(chain_keys), 10))
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            idx = _lookup(cells.keys, chain_keys + dy * w + dx)
            ok = idx >= 0
            n, sx, sy, sz, sxx, sxy, sxz, syy, syz, szz = moments[idx[ok]].T
            acc[ok] += np.column_stack(
                [
                    n,
                    sx + n * dx,
                    sy + n * dy,
                    sz,
                    sxx + 2 * dx * sx + n * dx * dx,
                    sxy + dy * sx + dx * sy + n * dx * dy,
                    sxz + dx * sz,
                    syy + 2 * dy * sy + n * dy * dy,
                    syz + dy * sz,
                    szz,
                ]
            )
    n = np.maximum(acc[:, 0], 1)
    mean = acc[:, 1:4] / n[:, None]
    cov = np.empty((len(n), 3, 3))
    iu = [(0, 0, 4), (0, 1, 5), (0, 2, 6), (1, 1, 7), (1, 2, 8), (2, 2, 9)]
    for i, j, c in iu:
        cov[:, i, j] = cov[:, j, i] = acc[:, c] / n - mean[:, i] * mean[:, j]
    vals, vecs = np.linalg.eigh(cov)
    normal = vecs[:, :, 0]
    nxy = normal[:, :2]
    slope = np.linalg.norm(nxy, axis=1)
    # the plane's trace on z = 0: nxy . p = nxy . mean_xy + nz * mean_z; nearest p to the centre
    d = np.einsum("ij,ij->i", nxy, mean[:, :2]) + normal[:, 2] * mean[:, 2]
    shift = nxy * (d / np.maximum(slope, 1e-12) ** 2)[:, None]
    ok = (
        (acc[:, 0] >= MIN_POINTS)
        & (slope >= MIN_SLOPE)
        & (vals[:, 0] <= MAX_FLATNESS * np.maximum(vals[:, 1], 1e-300))
        & (np.linalg.norm(shift, axis=1) <= MAX_SHIFT)
    )
    xy = cells.xy(chain_keys) + 0.5
    xy = xy + np.where(ok[:, None], shift, 0.0)
    return xy, ok
