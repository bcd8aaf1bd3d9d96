"""Rational tensor-product B-spline surfaces, evaluated as sparse basis matrices.

A surface of degree (p, q) with clamped knot vectors U, V, control points P (nu, nv, 3) and
weights w (nu, nv) is evaluated in homogeneous coordinates Pw = (w P, w):

    S(u, v) = sum_ij N_ip(u) N_jq(v) Pw_ij   (then divided by its last coordinate)

The basis values at a set of parameters form a sparse matrix (scipy's
``BSpline.design_matrix``, p + 1 non-zeros per row); a grid is two such matrices and a
``tensordot``, a scattered set is their row-wise Kronecker product. Nothing loops over points.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numba import njit

from ..basis import basis_matrix, basis_rows, basis_rows_d1
from ..errors import ModelError


@njit(cache=True)
def _tensor_points(vu, fu, vv, fv, pw):
    """(m, 4) float64: sum_ij vu[r, i] vv[r, j] pw[fu[r] + i, fv[r] + j] for each row r."""
    out = np.zeros((vu.shape[0], pw.shape[2]))
    for r in range(vu.shape[0]):
        for i in range(vu.shape[1]):
            for j in range(vv.shape[1]):
                w = vu[r, i] * vv[r, j]
                for c in range(pw.shape[2]):
                    out[r, c] += w * pw[fu[r] + i, fv[r] + j, c]
    return out


@njit(cache=True)
def _tensor_derivs(vu, du, fu, vv, dv, fv, pw):
    """(3, m, 4) float64: the homogeneous points and their u and v partials at each row, as
    :func:`_tensor_points` with the basis derivatives ``du`` / ``dv`` in place of the values."""
    out = np.zeros((3, vu.shape[0], pw.shape[2]))
    for r in range(vu.shape[0]):
        for i in range(vu.shape[1]):
            for j in range(vv.shape[1]):
                w, wu, wv = vu[r, i] * vv[r, j], du[r, i] * vv[r, j], vu[r, i] * dv[r, j]
                for c in range(pw.shape[2]):
                    x = pw[fu[r] + i, fv[r] + j, c]
                    out[0, r, c] += w * x
                    out[1, r, c] += wu * x
                    out[2, r, c] += wv * x
    return out


def _rowwise_kron(a, b):
    """Row-wise Kronecker product of two sparse matrices with the same row count.

    Row i of the result is kron(a[i], b[i]): the tensor-product basis at point i.
    """
    a = sp.csr_array(a)
    b = sp.csr_array(b)
    m = a.shape[0]
    na = np.diff(a.indptr)
    nb = np.diff(b.indptr)
    a_row = np.repeat(np.arange(m), na)  # row of each stored entry of a
    rep = nb[a_row]  # each entry of a meets every entry of b in its row
    ia = np.repeat(np.arange(a.nnz), rep)
    start = np.repeat(np.cumsum(rep) - rep, rep)
    rows = a_row[ia]
    ib = b.indptr[rows] + (np.arange(len(ia)) - start)
    data = a.data[ia] * b.data[ib]
    cols = a.indices[ia] * b.shape[1] + b.indices[ib]
    return sp.csr_array((data, (rows, cols)), shape=(m, a.shape[1] * b.shape[1]))


@dataclass(frozen=True, eq=False)
class Surface:
    """A rational tensor-product B-spline surface, optionally trimmed.

    Attributes
    ----------
    degree : (int, int)
        Degrees (p, q) in u and v.
    knots_u : (nu + p + 1,) float64
    knots_v : (nv + q + 1,) float64
        Clamped knot vectors.
    control : (nu, nv, 3) float64
        Control points in millimetres.
    weights : (nu, nv) float64
        Positive weights (ones for a polynomial surface).
    trims : tuple of (k, 2) float64
        Closed trim loops in (u, v); the first is the outer loop, the rest are holes.
        Empty for an untrimmed surface.
    name : str
        Where the surface came from (face number, patch name), for messages.
    body : int
        The body (solid, shell, Brep) the surface bounds, for assemblies: a layer cutting
        several bodies is the union of each body's own section (:mod:`pointslice.slicing.bodies`),
        so that a chamber enclosed by touching bodies stays a hole. 0 where the source has one
        body or says nothing.
    """

    degree: tuple[int, int]
    knots_u: np.ndarray
    knots_v: np.ndarray
    control: np.ndarray
    weights: np.ndarray
    trims: tuple = field(default=())
    name: str = ""
    body: int = 0

    def __post_init__(self):
        p, q = (int(d) for d in self.degree)
        ku = np.asarray(self.knots_u, dtype=np.float64)
        kv = np.asarray(self.knots_v, dtype=np.float64)
        cp = np.asarray(self.control, dtype=np.float64)
        w = np.ones(cp.shape[:2]) if self.weights is None else np.asarray(self.weights, float)
        where = f"surface {self.name!r}" if self.name else "surface"
        if p < 1 or q < 1:
            raise ModelError(f"{where}: degrees must be at least 1, got {(p, q)}")
        if cp.ndim != 3 or cp.shape[2] != 3:
            raise ModelError(f"{where}: control points must have shape (nu, nv, 3), got {cp.shape}")
        nu, nv = cp.shape[:2]
        if len(ku) != nu + p + 1 or len(kv) != nv + q + 1:
            raise ModelError(
                f"{where}: knot vectors of length {len(ku)}, {len(kv)} do not match "
                f"{nu} x {nv} control points of degree {(p, q)}"
            )
        if np.any(np.diff(ku) < 0) or np.any(np.diff(kv) < 0):
            raise ModelError(f"{where}: knot vectors must be non-decreasing")
        if ku[-p - 1] <= ku[p] or kv[-q - 1] <= kv[q]:
            raise ModelError(f"{where}: empty parameter domain")
        if w.shape != (nu, nv) or not np.all(w > 0):
            raise ModelError(f"{where}: weights must be positive, one per control point")
        if not (np.all(np.isfinite(cp)) and np.all(np.isfinite(w))):
            raise ModelError(f"{where}: control points or weights are not finite")
        object.__setattr__(self, "degree", (p, q))
        object.__setattr__(self, "knots_u", ku)
        object.__setattr__(self, "knots_v", kv)
        object.__setattr__(self, "control", cp)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "trims", tuple(np.asarray(t, float) for t in self.trims))
        object.__setattr__(self, "body", int(self.body))

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def bezier(cls, control, weights=None, name=""):
        """A (rational) Bezier patch: a B-spline with no interior knots."""
        cp = np.asarray(control, dtype=np.float64)
        p, q = cp.shape[0] - 1, cp.shape[1] - 1
        ku = np.r_[np.zeros(p + 1), np.ones(p + 1)]
        kv = np.r_[np.zeros(q + 1), np.ones(q + 1)]
        return cls((p, q), ku, kv, cp, weights, name=name)

    def transformed(self, matrix=None, translate=(0.0, 0.0, 0.0), scale=1.0):
        """The same surface under x -> scale * (matrix @ x) + translate (rigid/similar maps only)."""
        cp = self.control * scale
        if matrix is not None:
            cp = cp @ np.asarray(matrix, float).T
        cp = cp + np.asarray(translate, float)
        return Surface(self.degree, self.knots_u, self.knots_v, cp, self.weights, self.trims, self.name, self.body)

    # -- properties -----------------------------------------------------------------------
    @property
    def homogeneous(self):
        """(nu, nv, 4) float64: control points as (w x, w y, w z, w)."""
        return np.concatenate([self.control * self.weights[..., None], self.weights[..., None]], -1)

    @property
    def domain(self):
        """((u0, u1), (v0, v1)): the base parameter rectangle."""
        p, q = self.degree
        return (self.knots_u[p], self.knots_u[-p - 1]), (self.knots_v[q], self.knots_v[-q - 1])

    @property
    def is_rational(self):
        return not np.allclose(self.weights, self.weights.flat[0])

    def spans(self):
        """Non-empty knot spans: ((a, b) pairs in u, (c, d) pairs in v) as two (k, 2) arrays."""
        out = []
        for t, d in ((self.knots_u, self.degree[0]), (self.knots_v, self.degree[1])):
            k = np.unique(t[d : len(t) - d])
            out.append(np.stack([k[:-1], k[1:]], axis=1))
        return out[0], out[1]

    # -- evaluation -----------------------------------------------------------------------
    def evaluate_homogeneous(self, u, v, du=0, dv=0):
        """Homogeneous points (or their partial derivatives) at scattered parameters.

        Parameters
        ----------
        u, v : (m,) float64
        du, dv : {0, 1}
            Order of the partial derivative in u and v.

        Returns
        -------
        (m, 4) float64
        """
        p, q = self.degree
        if du == 0 and dv == 0:
            ku, kv = self.knots_u, self.knots_v
            vu, fu = basis_rows(np.clip(np.asarray(u, np.float64), ku[p], ku[-p - 1]), ku, p)
            vv, fv = basis_rows(np.clip(np.asarray(v, np.float64), kv[q], kv[-q - 1]), kv, q)
            return _tensor_points(vu, fu, vv, fv, self.homogeneous)
        bu = basis_matrix(u, self.knots_u, p, du)
        bv = basis_matrix(v, self.knots_v, q, dv)
        return _rowwise_kron(bu, bv) @ self.homogeneous.reshape(-1, 4)

    def evaluate(self, u, v):
        """Points at scattered parameters.

        Parameters
        ----------
        u, v : (m,) float64

        Returns
        -------
        (m, 3) float64
        """
        h = self.evaluate_homogeneous(np.atleast_1d(u), np.atleast_1d(v))
        return h[:, :3] / h[:, 3:]

    def derivatives(self, u, v):
        """Points and first partial derivatives at scattered parameters (quotient rule).

        Returns
        -------
        S, Su, Sv : (m, 3) float64 each
        """
        (p, q), ku, kv = self.degree, self.knots_u, self.knots_v
        u = np.clip(np.atleast_1d(np.asarray(u, np.float64)), ku[p], ku[-p - 1])
        v = np.clip(np.atleast_1d(np.asarray(v, np.float64)), kv[q], kv[-q - 1])
        # one compiled pass for all three: the Gauss-Newton loops (trims onto their edges,
        # projections) call this a few hundred times a model, where sparse products cost ms
        h, hu, hv = _tensor_derivs(*basis_rows_d1(u, ku, p), *basis_rows_d1(v, kv, q), self.homogeneous)
        w = h[:, 3:]
        s = h[:, :3] / w
        return s, (hu[:, :3] - hu[:, 3:] * s) / w, (hv[:, :3] - hv[:, 3:] * s) / w

    def evaluate_grid(self, u, v):
        """Points on the tensor grid u x v: two sparse basis matrices and a tensordot.

        Parameters
        ----------
        u : (a,) float64
        v : (b,) float64

        Returns
        -------
        (a, b, 3) float64
        """
        p, q = self.degree
        bu = basis_matrix(u, self.knots_u, p)
        bv = basis_matrix(v, self.knots_v, q)
        pw = self.homogeneous
        nu, nv = pw.shape[:2]
        tmp = (bu @ pw.reshape(nu, nv * 4)).reshape(len(u), nv, 4)
        h = np.tensordot(tmp, bv.toarray(), axes=([1], [1])).transpose(0, 2, 1)
        return h[..., :3] / h[..., 3:]


def project_points(surface: Surface, points, grid=48, iterations=15):
    """Closest points on a surface: nearest node of a parameter grid, then Gauss-Newton.

    Parameters
    ----------
    surface : Surface
    points : (m, 3) float64
    grid : int
        Nodes per knot span and direction for the starting guesses.
    iterations : int

    Returns
    -------
    u, v : (m,) float64
        Parameters of the foot points, inside the domain.
    distance : (m,) float64
    """
    from scipy.spatial import cKDTree

    pts = np.asarray(points, dtype=np.float64)
    su, sv = surface.spans()
    per = max(4, grid // max(1, int(np.sqrt(len(su) * len(sv)))))
    gu = np.unique(np.concatenate([np.linspace(a, b, per) for a, b in su]))
    gv = np.unique(np.concatenate([np.linspace(a, b, per) for a, b in sv]))
    nodes = surface.evaluate_grid(gu, gv).reshape(-1, 3)
    _, idx = cKDTree(nodes).query(pts)
    u = gu[idx // len(gv)].astype(float)
    v = gv[idx % len(gv)].astype(float)
    (u0, u1), (v0, v1) = surface.domain
    # a closed direction (seam) wraps around instead of stopping at the domain's edge
    t = np.linspace(0, 1, 7)
    closed_u = np.allclose(surface.evaluate(np.full(7, u0), v0 + t * (v1 - v0)),
                           surface.evaluate(np.full(7, u1), v0 + t * (v1 - v0)), atol=1e-9)
    closed_v = np.allclose(surface.evaluate(u0 + t * (u1 - u0), np.full(7, v0)),
                           surface.evaluate(u0 + t * (u1 - u0), np.full(7, v1)), atol=1e-9)

    def wrap(x, lo, hi, closed):
        return lo + np.mod(x - lo, hi - lo) if closed else np.clip(x, lo, hi)

    active = np.arange(len(pts))
    for _ in range(iterations):
        if not len(active):
            break
        s, du, dv = surface.derivatives(u[active], v[active])
        r = s - pts[active]
        a11 = np.einsum("ij,ij->i", du, du)
        a12 = np.einsum("ij,ij->i", du, dv)
        a22 = np.einsum("ij,ij->i", dv, dv)
        b1 = -np.einsum("ij,ij->i", du, r)
        b2 = -np.einsum("ij,ij->i", dv, r)
        det = a11 * a22 - a12 * a12
        ok = np.abs(det) > 1e-30
        det = np.where(ok, det, 1.0)
        step_u = np.where(ok, (a22 * b1 - a12 * b2) / det, 0.0)
        step_v = np.where(ok, (a11 * b2 - a12 * b1) / det, 0.0)
        u[active] = wrap(u[active] + step_u, u0, u1, closed_u)
        v[active] = wrap(v[active] + step_v, v0, v1, closed_v)
        # converged: the step moves the foot point by less than a nanometre
        moved = np.sqrt(a11 * step_u**2 + a22 * step_v**2)
        active = active[moved > 1e-9]
    d = np.linalg.norm(surface.evaluate(u, v) - pts, axis=1)
    return u, v, d


def warm_up():
    """Compile (or load from numba's cache) the evaluation's kernels on a bilinear patch."""
    knots = np.array([0.0, 0.0, 1.0, 1.0])
    at = np.array([0.5])
    patch = Surface((1, 1), knots, knots, np.zeros((2, 2, 3)), np.ones((2, 2)))
    patch.evaluate(at, at)
    patch.derivatives(at, at)
    basis_rows(at, knots, 1, np.array([1], np.int64))  # spans given, as the sampling plan calls it
