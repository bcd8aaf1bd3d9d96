"""Open curves of a layer: where their free ends are, how far apart, and joining them.

A model that was never sewn (faces exported one by one, each trimmed on its own) cuts a
plane in pieces of curve that end where one face ends and start again where the next one
begins. Where two faces meet within eps they are the same surface at the printer's
resolution: their pieces are joined by default. Where they are further apart the layer has a
true gap: it lies between the free end of one piece and the nearest free end of *another*
piece (or of the same piece, where that is nearest: a missing patch leaves one curve with its
own two ends facing each other), never between the two far ends of one piece.

Ends are matched greedily, nearest pair first, each end once. A matching turns the pieces
into chains (a piece's two ends are its own link): a pair of ends of different pieces joins
them; a pair that meets the chain's own other end closes it. The same matching, without a
limit on the distance, gives the gap report: one gap per open curve (2n free ends make n
pairs), each at the middle of its two ends.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist

from ..tol import tol

SAME_SURFACE = tol.gaps.same_surface
#: Ends are two per piece: end 2 i is piece i's first sample, end 2 i + 1 its last.
START, END = 0, 1


@dataclass(frozen=True, eq=False)
class Piece:
    """One curve of a layer before it is fitted.

    Attributes
    ----------
    xy : (k, 2) float64
        Ordered samples, mm.
    closed : bool
    marks : (k,) int8 or None
        The slicing's marks per sample (see :func:`pointslice.fitting.fit_chain`).
    cells : (j, 2) int64
        The cell chain it came from (for the debug pictures).
    """

    xy: np.ndarray
    closed: bool
    marks: np.ndarray | None
    cells: np.ndarray


def free_ends(curves):
    """(2 n, 2) float64: first and last point of each open curve, in order.

    Parameters
    ----------
    curves : sequence of (k, 2) array_like
    """
    if not len(curves):
        return np.zeros((0, 2))
    return np.array([(np.asarray(c)[0], np.asarray(c)[-1]) for c in curves], float).reshape(-1, 2)


def contour_ends(contour):
    """(2, 2) float64: where a fitted open contour starts and ends."""
    return contour.spline()([contour.knots[contour.degree], contour.knots[-contour.degree - 1]])


def match_ends(ends, width=np.inf):
    """Greedy nearest-first matching of free ends.

    Parameters
    ----------
    ends : (2 n, 2) float64
        From :func:`free_ends`: ends 2 i and 2 i + 1 belong to curve i.
    width : float
        Pairs further apart than this are not matched.

    Returns
    -------
    partner : (2 n,) int64
        The end each end is matched with, -1 where none.
    distance : (2 n,) float64
        Distance to the partner, inf where none.
    """
    m = len(ends)
    partner = np.full(m, -1, np.int64)
    distance = np.full(m, np.inf)
    if m < 2:
        return partner, distance
    d = pdist(ends)
    i, j = np.triu_indices(m, 1)  # pdist's order
    ok = d <= width
    i, j, d = i[ok], j[ok], d[ok]
    for k in np.argsort(d, kind="stable"):
        a, b = i[k], j[k]
        if partner[a] < 0 and partner[b] < 0:
            partner[a], partner[b] = b, a
            distance[a] = distance[b] = d[k]
    return partner, distance


def true_gaps(curves):
    """The gaps of a layer's open curves: between the nearest free ends, of different curves
    or of one curve's own two ends, whichever is nearer.

    Parameters
    ----------
    curves : sequence of (k, 2) array_like
        The open curves' points, ordered end to end (only the ends are used).

    Returns
    -------
    tuple of (x, y, width)
        One per matched pair of ends (as many as there are curves): the middle of the gap and
        its width, mm, in the order of the curves.
    """
    ends = free_ends(curves)
    partner, distance = match_ends(ends)
    first = np.nonzero(partner > np.arange(len(ends)))[0]
    mid = 0.5 * (ends[first] + ends[partner[first]])
    return tuple((float(x), float(y), float(w)) for (x, y), w in zip(mid, distance[first]))


END_REACH = tol.gaps.end_reach
END_LATERAL = tol.gaps.end_lateral
END_DZ = tol.gaps.end_dz


def _end_at_plane(along, dz, eps):
    """How far a face reaches along the tangent at dz = 0, from its points' ``along`` and
    heights ``dz`` (mm): the upper hull of the points (dz, along) at dz = 0.

    A face edge that is not vertical ends further out above the plane than below it (or the
    other way round): its points fill the region below a line in (dz, along), and the hull's
    crossing of dz = 0 is that line's, within the sample spacing, whatever the points inside.
    """
    lo, hi = dz <= 0, dz >= 0
    if not lo.any() or not hi.any():
        near = np.abs(dz) <= END_DZ * eps
        return float(along[near].max()) if near.any() else None
    a0, d0 = along[lo][:, None], dz[lo][:, None]
    a1, d1 = along[hi][None, :], dz[hi][None, :]
    span = d1 - d0
    # each segment from a point below to one above the plane, where it crosses the plane
    at0 = np.where(span > 0, a0 + (a1 - a0) * (-d0) / np.where(span > 0, span, 1.0), np.maximum(a0, a1))
    return float(at0.max())


def extend_ends(pieces, points, surface_ids, z, eps):
    """Open pieces with each free end moved out to where its own face ends near the plane.

    The chain of cells ends at its last BLACK cell, and the sample there is that cell's
    crossing: where a face ends (a crack, a missing patch) the face itself goes on for up to
    a cell or two, and a gap measured between the samples would be that much wider than the
    crack. Each end is carried along its tangent to where the same face (the surface of the
    point nearest the end) ends at the plane, read off the slab points near the tangent line.

    Parameters
    ----------
    pieces : sequence of Piece
    points : (n, 3) float64
        The layer's slab points, mm.
    surface_ids : (n,) int or None
        The surface of each point; without them nothing is moved (the face across a narrow
        crack could not be told from the end's own).
    z, eps : float

    Returns
    -------
    list of Piece
    """
    from scipy.spatial import cKDTree

    if surface_ids is None or not any(not p.closed and len(p.xy) >= 3 for p in pieces):
        return list(pieces)
    xy, dz, ids = points[:, :2], points[:, 2] - z, np.asarray(surface_ids)
    tree = cKDTree(xy)
    out = []
    for p in pieces:
        if p.closed or len(p.xy) < 3:
            out.append(p)
            continue
        ends = []
        for tip, back in ((p.xy[0], p.xy[min(3, len(p.xy) - 1)]), (p.xy[-1], p.xy[-1 - min(3, len(p.xy) - 1)])):
            t = tip - back
            t = t / max(np.linalg.norm(t), 1e-300)
            idx = np.asarray(tree.query_ball_point(tip, END_REACH * eps), np.int64)
            own = ids[idx[np.argmin(np.linalg.norm(xy[idx] - tip, axis=1))]] if len(idx) else -1
            rel = xy[idx] - tip
            along = rel @ t
            ok = (ids[idx] == own) & (np.abs(rel @ [-t[1], t[0]]) <= END_LATERAL * eps)
            reach = _end_at_plane(along[ok], dz[idx][ok], eps) if ok.sum() else None
            ends.append(tip + min(reach, END_REACH * eps) * t if reach is not None and reach > 0 else None)
        xy_new = np.vstack([e for e in [ends[0]] if e is not None] + [p.xy] + [e for e in [ends[1]] if e is not None])
        marks = p.marks
        if marks is not None:
            marks = np.r_[np.zeros(int(ends[0] is not None), np.int8), marks, np.zeros(int(ends[1] is not None), np.int8)]
        out.append(Piece(xy_new, False, marks, p.cells))
    return out


def _walk(partner, start_end):
    """Pieces of the chain that enters piece ``start_end // 2`` at end ``start_end``, in
    order: list of (piece, reversed), and whether the chain comes back to its start."""
    order = []
    first = start_end // 2
    entry = start_end
    while True:
        piece = entry // 2
        order.append((piece, entry % 2 == END))
        nxt = partner[entry ^ 1]  # leave by the other end
        if nxt < 0:
            return order, False
        if nxt == start_end and nxt // 2 == first:
            return order, True
        entry = nxt


def _chain_start(partner, piece):
    """The end at which the chain holding ``piece`` begins (its start where it is a cycle)."""
    entry = 2 * piece
    seen = set()
    while partner[entry] >= 0 and entry not in seen:
        seen.add(entry)
        entry = partner[entry] ^ 1  # step back into the previous piece, by its far end
    if entry in seen or partner[entry] >= 0:
        return 2 * piece
    return entry


def _bridge(a, b, step):
    """(k, 2): points strictly between ``a`` and ``b``, no further apart than ``step``."""
    n = int(np.ceil(np.linalg.norm(b - a) / step)) - 1 if step > 0 else 0
    t = (np.arange(1, n + 1) / (n + 1))[:, None] if n > 0 else np.zeros((0, 1))
    return a + t * (b - a)


def _concatenate(pieces, order, closed):
    """One Piece from ``pieces`` taken in ``order`` ((index, reversed) pairs), the gaps between
    consecutive ones filled with straight samples at the pieces' own spacing."""
    parts = [(pieces[i].xy[::-1] if rev else pieces[i].xy, None if pieces[i].marks is None else
              (pieces[i].marks[::-1] if rev else pieces[i].marks), pieces[i].cells[::-1] if rev else pieces[i].cells)
             for i, rev in order]
    spacing = np.concatenate([np.linalg.norm(np.diff(p[0], axis=0), axis=1) for p in parts])
    step = float(np.median(spacing)) if len(spacing) else 0.0
    with_marks = any(m is not None for _, m, _ in parts)
    xy, marks = [], []
    for k, (p, m, _) in enumerate(parts):
        xy.append(p)
        marks.append(m if m is not None else np.zeros(len(p), np.int8))
        if k + 1 < len(parts) or closed:
            fill = _bridge(p[-1], parts[(k + 1) % len(parts)][0][0], step)
            xy.append(fill)
            marks.append(np.zeros(len(fill), np.int8))
    return Piece(np.vstack(xy), closed, np.concatenate(marks).astype(np.int8) if with_marks else None,
                 np.vstack([c for _, _, c in parts]))


def _flat(xy):
    """Whether a closed run of samples encloses no area: its mean width (2 area / perimeter)
    is under :data:`.boundary.FLAT_WIDTH` of its sample spacing (a flat ring that
    :func:`.boundary.unfold_flat` opened must not be closed again by the join)."""
    from ..planar import shoelace_area
    from .boundary import FLAT_WIDTH

    seg = np.linalg.norm(xy - np.roll(xy, 1, axis=0), axis=1)
    if len(xy) < 3:
        return True
    return abs(shoelace_area(xy)) < 0.5 * FLAT_WIDTH * float(np.median(seg)) * float(seg.sum())


def bridged(pieces, width):
    """Where :func:`join` bridges the open pieces' ends at most ``width`` apart.

    Returns
    -------
    tuple of (x, y, width)
        The middle of each bridged pair of ends and its width, mm.
    """
    opened = [p.xy for p in pieces if not p.closed and len(p.xy) >= 2]
    if not opened or width <= 0:
        return ()
    ends = free_ends(opened)
    partner, distance = match_ends(ends, width)
    first = np.nonzero(partner > np.arange(len(ends)))[0]
    mid = 0.5 * (ends[first] + ends[partner[first]])
    return tuple((float(x), float(y), float(w)) for (x, y), w in zip(mid, distance[first]))


def join(pieces, width):
    """Join the open pieces whose free ends are at most ``width`` apart.

    Parameters
    ----------
    pieces : sequence of Piece
    width : float
        mm.

    Returns
    -------
    pieces : list of Piece
        The closed ones as they were; each chain of joined open pieces in the place of its
        first piece (closed where its own two ends were matched), the others as they were.
    widths : (j,) float64
        Widths of the gaps bridged, mm.
    """
    open_idx = [i for i, p in enumerate(pieces) if not p.closed and len(p.xy) >= 2]
    if not open_idx or width <= 0:
        return list(pieces), np.zeros(0)
    opened = [pieces[i] for i in open_idx]
    partner, distance = match_ends(free_ends([p.xy for p in opened]), width)
    if (partner < 0).all():
        return list(pieces), np.zeros(0)
    widths = distance[partner > np.arange(len(partner))]
    replaced = {}
    done = np.zeros(len(opened), bool)
    for k in range(len(opened)):
        if done[k]:
            continue
        order, closed = _walk(partner, _chain_start(partner, k))
        for i, _ in order:
            done[i] = True
        first = min(i for i, _ in order)
        if len(order) == 1 and not closed:
            replaced[open_idx[first]] = opened[first]
            continue
        joined = _concatenate(opened, order, closed)
        if closed and _flat(joined.xy):
            joined = _concatenate(opened, order, False)  # out and back along one line: no ring
        replaced[open_idx[first]] = joined
    out = []
    for i, p in enumerate(pieces):
        if p.closed or len(p.xy) < 2:
            out.append(p)
        elif i in replaced:
            out.append(replaced[i])
    return out, widths


__all__ = ["Piece", "SAME_SURFACE", "bridged", "contour_ends", "extend_ends", "free_ends", "join", "match_ends", "true_gaps"]
