"""B-spline basis functions, shared by the surfaces, the sampling and the curve fit.

:func:`basis_rows` gives each parameter's nonzero basis values (Cox-de Boor, compiled), and
:func:`basis_rows_d1` their first derivatives too;
:func:`basis_matrix` the same as a sparse matrix (scipy's ``BSpline.design_matrix``), or
their first derivatives.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numba import njit


@njit(cache=True)
def _raise_degree(x, t, s, j0, j1, row, left, right):
    """Cox-de Boor's triangle from degree j0 - 1 to j1 in place: ``row[:j0]`` holds the
    degree j0 - 1 values at ``x`` on span ``s``, and ``left`` / ``right`` their differences."""
    for j in range(j0, j1 + 1):
        left[j] = x - t[s + 1 - j]
        right[j] = t[s + j] - x
        saved = 0.0
        for i in range(j):
            temp = row[i] / (right[i + 1] + left[j - i])
            row[i] = saved + right[i + 1] * temp
            saved = left[j - i] * temp
        row[j] = saved


@njit(cache=True)
def basis_rows(u, t, k, span=None):
    """Nonzero B-spline basis values at each parameter (Cox-de Boor, The NURBS Book A2.2).

    Parameters
    ----------
    u : (m,) float64
    t : float64 array
        Knots.
    k : int
        Degree.
    span : (m,) int64, optional
        The knot span (t[s] <= u < t[s + 1]) whose polynomial piece to evaluate; by default
        the one containing u, with u outside the knots on the first or last span (as scipy's
        ``design_matrix``). Forcing it evaluates a span's piece at its own end knot.

    Returns
    -------
    vals : (m, k + 1) float64
    first : (m,) int64
        Index of each row's first basis function.
    """
    m, nt = len(u), len(t)
    vals = np.empty((m, k + 1))
    first = np.empty(m, np.int64)
    left = np.empty(k + 1)
    right = np.empty(k + 1)
    for r in range(m):
        x = u[r]
        if span is None:
            s = min(max(np.searchsorted(t, x, side="right") - 1, k), nt - k - 2)
        else:
            s = span[r]
        vals[r, 0] = 1.0
        _raise_degree(x, t, s, 1, k, vals[r], left, right)
        first[r] = s - k
    return vals, first


@njit(cache=True)
def basis_rows_d1(u, t, k):
    """Nonzero B-spline basis values and their first derivatives at each parameter.

    The values as :func:`basis_rows`; the derivatives from the degree k - 1 values of the
    same span, N'_{i,k} = k N_{i,k-1} / (t_{i+k} - t_i) - k N_{i+1,k-1} / (t_{i+k+1} - t_{i+1})
    (The NURBS Book, eq. 2.7), a term with an empty support left out.

    Parameters
    ----------
    u : (m,) float64
    t : float64 array
        Knots.
    k : int
        Degree.

    Returns
    -------
    vals, ders : (m, k + 1) float64
    first : (m,) int64
        Index of each row's first basis function.
    """
    m, nt = len(u), len(t)
    vals = np.empty((m, k + 1))
    ders = np.zeros((m, k + 1))
    first = np.empty(m, np.int64)
    left = np.empty(k + 1)
    right = np.empty(k + 1)
    low = np.zeros(k + 1)
    for r in range(m):
        x = u[r]
        s = min(max(np.searchsorted(t, x, side="right") - 1, k), nt - k - 2)
        vals[r, 0] = 1.0
        if k > 0:
            _raise_degree(x, t, s, 1, k - 1, vals[r], left, right)
            low[:k] = vals[r, :k]  # N_{s-k+1+i, k-1}, i < k
            _raise_degree(x, t, s, k, k, vals[r], left, right)
        for i in range(k + 1):
            d = 0.0
            if i > 0:
                span = t[s + i] - t[s - k + i]
                if span > 0.0:
                    d += k * low[i - 1] / span
            if i < k:
                span = t[s + i + 1] - t[s - k + i + 1]
                if span > 0.0:
                    d -= k * low[i] / span
            ders[r, i] = d
        first[r] = s - k
    return vals, ders, first


def basis_matrix(x, knots, degree, deriv=0):
    """Sparse B-spline basis values (or first derivatives) at parameters ``x``.

    Parameters
    ----------
    x : (m,) float64
        Parameters, clipped into the base interval.
    knots : (n + degree + 1,) float64
        Clamped knot vector.
    degree : int
    deriv : {0, 1}

    Returns
    -------
    (m, n) scipy.sparse.csr_array
    """
    from scipy.interpolate import BSpline  # 0.2 s to import: only where it is used

    t = np.asarray(knots, dtype=np.float64)
    x = np.clip(np.asarray(x, dtype=np.float64), t[degree], t[-degree - 1])
    if deriv == 0:
        return BSpline.design_matrix(x, t, degree)
    # N'_{i,p} = p/(t_{i+p}-t_i) N_{i,p-1} - p/(t_{i+p+1}-t_{i+1}) N_{i+1,p-1}: the basis of
    # the hodograph on t[1:-1] times a difference matrix.
    n = len(t) - degree - 1
    if degree == 0:
        return sp.csr_array((len(x), n))
    low = BSpline.design_matrix(x, t[1:-1], degree - 1)
    span = t[degree + 1 : n + degree] - t[1:n]
    scale = np.divide(degree, span, out=np.zeros_like(span), where=span > 0)
    rows = np.repeat(np.arange(n - 1), 2)
    cols = np.stack([np.arange(n - 1), np.arange(1, n)], axis=1).ravel()
    vals = np.stack([-scale, scale], axis=1).ravel()
    diff = sp.csr_array((vals, (rows, cols)), shape=(n - 1, n))
    return (low @ diff).tocsr()
