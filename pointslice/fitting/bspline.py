"""B-spline approximation of ordered chains within a tolerance (the paper's Section 7).

1. Parameters by chord length (closed chains include the closing chord).
2. Knots from the chain's complexity: equal shares of a measure that adds arc length and
   turning angle (of the chain smoothed over a few cells, so the grid's staircase does not
   count), so curvy stretches get more knots than straight ones.
3. One sparse least-squares solve (normal equations, banded, cyclic when closed).
4. The true maximum error |Q_i - C(u_i)| (an upper bound of the distance from Q_i to the
   curve) is checked; every knot span holding a point over tolerance is halved, and the fit
   repeats. A chain that cannot be fitted that way falls back to the polyline through its
   points (degree 1, exact), so the tolerance always holds.

Closed chains get periodic curves. Knots and control points are laid out for
``scipy.interpolate.BSpline(knots, control_points, degree)`` over its base interval
``[knots[degree], knots[-degree - 1]]``; a periodic curve repeats its first ``degree``
control points at the end.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.interpolate import BSpline
from scipy.sparse.linalg import spsolve

MAX_ROUNDS = 30
SMOOTH = 4  # cells over which the chain is smoothed to measure turning
TURN_PER_SPAN = np.pi / 8
MAX_SAMPLES_PER_SPAN = 400


@dataclass(frozen=True, eq=False)
class Contour:
    """One fitted curve of a layer, in millimetres.

    Attributes
    ----------
    closed : bool
    degree : int
    knots : (n + degree + 1,) float64
    control_points : (n, 2) float64
    max_error : float
        max |Q_i - C(u_i)| over the fitted samples, mm.
    n_samples : int
        Boundary samples (cells) the curve was fitted to.
    """

    closed: bool
    degree: int
    knots: np.ndarray
    control_points: np.ndarray
    max_error: float
    n_samples: int

    @property
    def n_control(self) -> int:
        """Distinct control points (a periodic curve's repeated ones counted once)."""
        n = len(self.control_points)
        return n - self.degree if self.closed and self.degree > 0 else n

    def spline(self) -> BSpline:
        return BSpline(self.knots, self.control_points, self.degree)

    def sample(self, count=None, spacing=None):
        """(k, 2) float64 points along the curve (the last equals the first when closed)."""
        t0, t1 = self.knots[self.degree], self.knots[-self.degree - 1]
        if count is None:
            length = np.linalg.norm(np.diff(self.control_points, axis=0), axis=1).sum()
            count = int(np.clip(length / (spacing or 0.01), 16, 200000))
        u = np.linspace(t0, t1, count)
        return self.spline()(u)


def _chord_params(q, closed):
    seg = np.linalg.norm(np.diff(np.vstack([q, q[:1]]) if closed else q, axis=0), axis=1)
    u = np.r_[0.0, np.cumsum(seg)]
    return (u[:-1], u[-1]) if closed else (u, u[-1])


def _complexity_knots(q, u, total, closed, spans):
    """Base knots (spans + 1, from 0 to total) at equal shares of length plus turning.

    Turning is measured between tangents a few samples apart, at a stride that keeps the
    noise of cell-sized steps from adding up.
    """
    m = len(q)
    k = max(SMOOTH, m // 256)
    idx = np.arange(0, m, k)
    if closed:
        tang = q[(idx + k) % m] - q[(idx - k) % m]
        uu = np.r_[u[idx], total]
        tang = np.vstack([tang, tang[:1]])
    else:
        tang = q[np.minimum(idx + k, m - 1)] - q[np.maximum(idx - k, 0)]
        uu = u[idx]
    ang = np.unwrap(np.arctan2(tang[:, 1], tang[:, 0]))
    turn = np.r_[0.0, np.cumsum(np.abs(np.diff(ang)))]
    if spans is None:
        # a span per TURN_PER_SPAN of turning, and at least one per MAX_SAMPLES_PER_SPAN samples
        spans = max(4 if closed else 1, int(np.ceil(turn[-1] / TURN_PER_SPAN)), int(np.ceil(m / MAX_SAMPLES_PER_SPAN)))
    g = uu / total + turn / max(turn[-1], 1e-12)
    if not closed:
        g, uu = np.r_[g, g[-1]], np.r_[uu, total]
    b = np.interp(np.linspace(0, g[-1], spans + 1), g, uu)
    b[0], b[-1] = 0.0, total
    return np.unique(b)


def _design(u, base, degree, closed):
    """Sparse design matrix and full knot vector for base knots ``base``."""
    if closed:
        n = len(base) - 1
        total = base[-1]
        t = np.r_[base[n - degree : n] - total, base, base[1 : degree + 1] + total]
        a = BSpline.design_matrix(u, t, degree).tocoo()
        a = sp.csr_array((a.data, (a.row, a.col % n)), shape=(len(u), n))
    else:
        t = np.r_[[base[0]] * degree, base, [base[-1]] * degree]
        a = BSpline.design_matrix(np.clip(u, base[0], base[-1]), t, degree).tocsr()
    return a, t


def _solve(a, q, closed):
    """Least squares with a faint second-difference penalty on the control polygon.

    The penalty (1e-6 of the data term's scale) changes nothing where a span holds data, but
    keeps a span with too few samples from swinging out between them.
    """
    ata = (a.T @ a).tocsc()
    n = ata.shape[0]
    if n >= 3:
        i = np.arange(n if closed else n - 2)
        rows = np.repeat(i, 3)
        cols = (np.stack([i, i + 1, i + 2], axis=1) % n).ravel()
        vals = np.tile([1.0, -2.0, 1.0], len(i))
        d = sp.csr_array((vals, (rows, cols)), shape=(len(i), n))
        ata = ata + (d.T @ d).tocsc() * (1e-6 * ata.diagonal().mean())
    ata = ata + sp.identity(n, format="csc") * (1e-12 * max(ata.diagonal().max(), 1e-300))
    c = spsolve(ata, a.T @ q)
    return np.asarray(c).reshape(-1, q.shape[1])


def _polyline(q, closed, n):
    """Degree-1 B-spline through the points: exact, the fallback of last resort."""
    if len(q) == 1:
        return Contour(closed, 1, np.array([0.0, 0.0, 1.0, 1.0]), np.vstack([q, q]), 0.0, n)
    u, total = _chord_params(q, closed)
    if closed:
        knots = np.r_[u[-1] - total, u, total, total + u[1]]
        return Contour(True, 1, knots, np.vstack([q, q[:1]]), 0.0, n)
    return Contour(False, 1, np.r_[u[0], u, u[-1]], q.copy(), 0.0, n)


def fit_chain(points, closed, tolerance, degree=3, hard_tolerance=None):
    """Approximate an ordered chain by a B-spline within ``tolerance``.

    Parameters
    ----------
    points : (m, 2) float64
        Ordered samples, mm.
    closed : bool
        Fit a periodic curve (the chain wraps around).
    tolerance : float
        Bound on max |Q_i - C(u_i)|, mm.
    degree : int
    hard_tolerance : float, optional
        Where noise in the samples keeps ``tolerance`` out of reach with a reasonable count of
        knots, the best fit is still accepted if it is within this bound; otherwise (and by
        default) the chain falls back to its polyline.

    Returns
    -------
    Contour
    """
    q = np.asarray(points, dtype=np.float64)
    n_in = len(q)
    # drop repeated consecutive samples: they carry no shape and break chord parameters
    keep = np.r_[True, np.any(np.diff(q, axis=0) != 0, axis=1)]
    q = q[keep]
    if closed and len(q) > 1 and np.all(q[0] == q[-1]):
        q = q[:-1]
    if len(q) < 2 * degree + 2:
        return _polyline(q, closed, n_in)
    u, total = _chord_params(q, closed)
    if total <= 0:
        return _polyline(q[:1], closed, n_in)
    base = _complexity_knots(q, u, total, closed, None)
    best = None
    for _ in range(MAX_ROUNDS):
        a, t = _design(u, base, degree, closed)
        c = _solve(a, q, closed)
        err = np.linalg.norm(a @ c - q, axis=1)
        worst = float(err.max())
        if best is None or worst < best[0]:
            best = (worst, t, c)
        if worst <= tolerance:
            break
        bad = np.unique(np.searchsorted(base, u[err > tolerance], side="right") - 1)
        bad = bad[(bad >= 0) & (bad < len(base) - 1)]
        mids = 0.5 * (base[bad] + base[bad + 1])
        base = np.unique(np.r_[base, mids])
        if len(base) - 1 > len(q) // 4:
            break
    worst, t, c = best
    if worst <= max(tolerance, hard_tolerance or 0.0):
        ctrl = np.vstack([c, c[:degree]]) if closed else c
        return Contour(closed, degree, t, ctrl, worst, n_in)
    return _polyline(q, closed, n_in)
