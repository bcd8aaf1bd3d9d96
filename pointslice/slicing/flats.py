"""Slivers: layers whose plane lies within a cell of a ridge, a crest or a flat top.

A plane just under the top ridge of a tilted box, under the crest of a cylinder lying on its
side, or under the rim where a nearly flat dome meets a wall, cuts the solid in a sliver
narrower than a cell. Its BLACK cells form a band one or two cells wide, which the boundary
tracer reads as an open surface (a band whose outer border encloses next to no area), and
the layer gets an open contour on a closed solid.

What tells the two apart is the height profile across the band. An open surface crosses the
plane once: the points rise (or fall) from one side of the band to the other. A sliver is
crossed twice: the points are above the plane in the middle and below it on both sides (a
ridge, the material in the middle), or the other way round (a groove's bottom, a thin slit).
Each crossing is found from the points of each surface alone (every point remembers its
surface), fitted as a height field across the band, or, where a surface is a wall standing
in the band, at the wall. Where most of the band shows two crossings, the band becomes one
closed contour: out along one crossing and back along the other, its ends where the sliver's
own points end (a wall, or the two crossings meeting).

A sliver a little wider (up to about five cells of BLACK band) the tracer does close, but
its border cells then hold both crossings and the plane fits place them between the two
(a lying cylinder's crest came out 25% too wide or too narrow); such a closed curve is read
the same way when all its cells lie near one middle line (its longest path, or, where the two
crossings were traced as two lines joined at the ends, its principal axis). A band too short
for that middle line (a crest's tip a few cells long) is read along its principal axis, and
a crest too low for the height fit (a fraction of its residual above the plane) between its
points' columns.

Checked against exact answers in tests/test_flats.py. Not handled here: wider bands (their
error is the plane fits' on a nearly flat surface) and the acute tips of a wide sliver (the
screw's top layer).
"""

from __future__ import annotations

import numpy as np

from ..fitting.codes import Mark
from ..tol import tol
from .refine import OFFSETS

#: The 5 x 5 neighbourhood of a cell, for bands up to five cells wide.
_OFFSETS5 = np.array([(dx, dy) for dy in range(-2, 3) for dx in range(-2, 3)], dtype=np.int64)

MIN_TWO_CROSSINGS = tol.flats.min_two_crossings
BAND_HALF_WIDTH = tol.flats.band_half_width
MIN_BAND_LENGTH = tol.flats.min_band_length
MAX_AREA_PER_BORDER_CELL = tol.flats.max_area_per_border_cell
OUTLIER = tol.flats.outlier
PROBES = tol.flats.probes
STRIP_HALF = tol.flats.strip_half
REACH = tol.flats.reach
WALL_SPREAD = tol.flats.wall_spread
MIN_POINTS = tol.flats.min_points
SAME_CROSSING = tol.flats.same_crossing
QUAD_SPREAD = tol.flats.quad_spread
BEYOND = tol.flats.beyond
MAX_RESIDUAL = tol.flats.max_residual
COLUMN_GAP = tol.flats.column_gap
MIN_SHORT_BAND = tol.flats.min_short_band


def _frames(chain):
    """(k, 2) unit tangents and left normals along a path of cells (central differences)."""
    k = len(chain)
    idx = np.arange(k)
    a = np.asarray(chain[np.clip(idx - 2, 0, k - 1)], float)
    b = np.asarray(chain[np.clip(idx + 2, 0, k - 1)], float)
    t = b - a
    t /= np.maximum(np.linalg.norm(t, axis=1), 1e-12)[:, None]
    return t, np.column_stack([-t[:, 1], t[:, 0]])


def _wall_offset(s, u):
    """Where a surface standing in the strip (its points on a line in the plane, thinner than
    WALL_SPREAD across it) crosses the strip's centre line, or None."""
    p = np.column_stack([s, u])
    m = p.mean(axis=0)
    _, sv, vt = np.linalg.svd(p - m, full_matrices=False)
    thick = sv[-1] / np.sqrt(len(p))
    d = vt[0]
    if 2 * thick >= WALL_SPREAD or abs(d[1]) < 0.3:
        return None
    return float(m[0] - d[0] * m[1] / d[1])


def _surface_crossings(s, u, h):
    """Crossings of one surface's points with the plane across the band.

    ``s``, ``u``: offsets across and along the band (cells); ``h``: height above the plane
    (cells). A wall standing in the strip crosses where it stands; any other surface is fitted
    as a height field h = a + b s + c s^2 + e u, and the roots of its trace on the strip's
    centre line (u = 0) are its crossings.

    Returns
    -------
    roots : (r,) float64
        Offsets s of the crossings (for a wall, where it stands).
    rising : (r,) int8
        +1 where the surface rises through the plane with s, -1 where it falls, 0 for a wall.
    height : callable(s) -> h, or None for a wall
        The fitted height field on the centre line.
    """
    none = np.zeros(0), np.zeros(0, np.int8), None
    wall = _wall_offset(s, u)
    if wall is not None:
        # a wall sampled only below the plane may still poke above it between its samples:
        # whether it bounds the sliver is for the surface beside it to say
        return np.array([wall]), np.zeros(1, np.int8), None
    # a crest (a cylinder on its side) is a parabola across the band; a plane fits c = 0
    quad = np.ptp(s) > QUAD_SPREAD and len(s) >= MIN_POINTS + 2 and len(np.unique(np.round(s, 3))) >= 3
    a = np.column_stack([np.ones_like(s), s, u] + ([s * s] if quad else []))
    coef, *_ = np.linalg.lstsq(a, h, rcond=None)
    if np.sqrt(np.mean((a @ coef - h) ** 2)) > MAX_RESIDUAL:
        return none
    c0, c1 = coef[0], coef[1]
    c2 = coef[3] if quad else 0.0

    def height(x):
        return c0 + c1 * x + c2 * x * x

    if abs(c2) < 1e-9:
        if abs(c1) < 1e-9:
            return none
        roots = np.array([-c0 / c1])
    else:
        disc = c1 * c1 - 4 * c2 * c0
        if disc < 0:
            # a crest a fraction of the fit's residual above the plane, its own points above
            # it: the fit misses it (teapot z 49.55, 0.001 cells under the spout's top)
            return _profile_crossings(s, h) if h.min() < 0 < h.max() else none
        r = np.sqrt(disc)
        roots = np.sort(np.array([(-c1 - r) / (2 * c2), (-c1 + r) / (2 * c2)]))
    # a root beyond the surface's own points is where its extension would cross, not it
    roots = roots[(roots >= s.min() - BEYOND) & (roots <= s.max() + BEYOND)]
    return roots, np.sign(c1 + 2 * c2 * roots).astype(np.int8), height


def _profile_crossings(s, h):
    """Crossings of one surface's height profile across the band, read between its points.

    The points come in columns across the band (their spacing, about half a cell): each
    column's mean height, joined by straight lines, crosses the plane where the sign changes.
    Between two columns the profile is a chord: under a crest it puts the crossings inside
    the sliver, by less than a column's spacing.

    Returns
    -------
    roots, rising, height : as :func:`_surface_crossings`
    """
    o = np.argsort(s)
    s, h = s[o], h[o]
    col = np.r_[0, np.cumsum(np.diff(s) > COLUMN_GAP)]
    count = np.bincount(col)
    cs, ch = np.bincount(col, s) / count, np.bincount(col, h) / count
    i = np.nonzero(np.sign(ch[:-1]) * np.sign(ch[1:]) < 0)[0]
    roots = cs[i] - ch[i] * (cs[i + 1] - cs[i]) / (ch[i + 1] - ch[i])
    return roots, np.sign(ch[i + 1] - ch[i]).astype(np.int8), lambda x: np.interp(x, cs, ch)


def _strip_crossings(g, h, sid, centre, t, n, reach=REACH):
    """The two crossings of a strip, or None.

    Two patches meeting on one line give that line twice, rising the same way: one crossing.
    A sliver's two crossings rise opposite ways; or one is a wall, standing where the surface
    beside it is on the sliver's side of the plane; or both are walls (a thin plate).

    Returns
    -------
    roots : (2,) float64
        s1 < s2, cells along ``n`` from ``centre``.
    side : int
        +1: the points between them lie above the plane (under a ridge), -1: below (a
        groove's bottom), 0: both (between two walls).
    """
    d = g - centre
    s, u = d @ n, d @ t
    near = (np.abs(u) <= STRIP_HALF) & (np.abs(s) <= reach + 0.5)
    if sid is None:
        sid = np.zeros(len(g), np.int64)
    roots, rising, fits, walls, crossing = [], [], [], [], []
    for k in np.unique(sid[near]):
        m = near & (sid == k)
        if m.sum() < MIN_POINTS:
            continue
        r, w, f = _surface_crossings(s[m], u[m], h[m])
        inside = np.abs(r) <= reach
        if f is None:
            walls.extend(r[inside])
        else:
            roots.extend(r[inside])
            rising.extend(w[inside])
            fits.extend([f] * int(inside.sum()))
            # whether its own points lie on both sides of the plane (the surface crosses it
            # here, not only its fit's extension)
            crossing.extend([h[m].min() < 0 < h[m].max()] * int(inside.sum()))
    if not roots:
        return (np.sort(walls), 0) if len(walls) == 2 else None
    order = np.argsort(roots)
    roots, rising = np.asarray(roots)[order], np.asarray(rising)[order]
    fits, crossing = [fits[i] for i in order], [crossing[i] for i in order]
    same = np.r_[False, (np.diff(roots) <= SAME_CROSSING) & (rising[1:] == rising[:-1])]
    keep = np.nonzero(~same)[0]
    roots, rising, fits, crossing = roots[keep], rising[keep], [fits[i] for i in keep], [crossing[i] for i in keep]
    if len(roots) == 2:
        if rising[0] == rising[1]:
            return None
        return roots, 1 if rising[0] > 0 else -1
    if len(roots) != 1 or not walls:
        return None
    walls = np.asarray(walls)
    w = walls[np.argmin(np.abs(walls - roots[0]))]
    if abs(w - roots[0]) <= SAME_CROSSING:
        if not crossing[0]:
            return None  # the surface ends on the wall: one crossing, not a sliver
        # the surface does cross the plane this close to the wall: the sliver's tip, where it
        # tapers to nothing (soapbox.stp z 16.15, a groove 0.25 cells wide at most), its two
        # crossings one, at the wall
        return np.array([w, w]), 0
    side = 1 if fits[0](0.5 * (w + roots[0])) > 0 else -1
    return np.sort([w, roots[0]]), side


def _straight_ends(line, ends=2, look=5):
    """Mask of the crossing points to keep: the first and last ``ends`` left out where they
    stray more than OUTLIER cells from the line through the ``look`` points inside them.

    A band's end cell is often a corner cell, its frame turned from the band's: its strip
    reads the crossings askew, and the fitted curve swings out of the sliver there.
    """
    k = len(line)
    keep = np.ones(k, bool)
    if k < 2 * (ends + look):
        return keep
    for outer, inner in ((np.arange(ends), np.arange(ends, ends + look)),
                         (np.arange(k - ends, k), np.arange(k - ends - look, k - ends))):
        p = line[inner]
        m = p.mean(axis=0)
        d = np.linalg.svd(p - m, full_matrices=False)[2][0]
        off = np.abs((line[outer] - m) @ np.array([-d[1], d[0]]))
        keep[outer] = off <= OUTLIER
    # only an outer run can go: a kept end cell beyond a dropped one is dropped too
    first = np.argmax(keep[:ends + 1]) if not keep[:ends].all() else 0
    last = k - 1 - np.argmax(keep[::-1][:ends + 1]) if not keep[k - ends:].all() else k - 1
    keep[:first] = False
    keep[last + 1:] = False
    keep[first:last + 1] = True
    return keep


def _end_shift(g, h, centre, t, n, roots, side, longest=1.0):
    """How far (cells, along ``t``) the sliver's own points reach past its end cell's centre.

    Those are the points between the two crossings on the sliver's side of the plane: under a
    ridge the ones above it, ending where the ridge's faces end (a wall) or where the two
    crossings meet.
    """
    d = g - centre
    s = d @ n
    mine = (s >= roots[0] - 0.25) & (s <= roots[1] + 0.25) & (h * side >= 0)
    if not mine.any():
        return 0.0
    return float(np.clip((d[mine] @ t).max(), -0.5, longest))


def _band_path(members):
    """(k, 2) float64: the middle line of a thin band, end to end, or None where the curve is
    not one.

    A band is thin when every one of its cells lies within BAND_HALF_WIDTH of its longest
    path (a ring's longest path goes half way round, leaving the other half far from it).
    """
    from scipy.spatial import cKDTree

    from .boundary import longest_path
    from .cells import neighbour_graph

    lo = members.min(axis=0)
    local = members - lo + 1
    width = int(local[:, 0].max() + 2)
    keys = local[:, 1] * width + local[:, 0]
    srt = np.argsort(keys)
    path = members[srt[longest_path(neighbour_graph(keys[srt], width), np.arange(len(members)))]]
    if len(path) < MIN_BAND_LENGTH:
        # too short for the middle below (its disc spans the band's whole length, and every
        # strip would be read at one point, in no direction): the tip of a crest, a few
        # cells long (teapot z 49.55, the spout's top)
        return _straight_middle(members, MIN_SHORT_BAND)
    # the path may hug one side of a wide band: the strips are read from its middle
    tree = cKDTree(members + 0.5)
    near = tree.query_ball_point(path + 0.5, BAND_HALF_WIDTH + 0.5)
    middle = np.array([(members[idx] + 0.5).mean(axis=0) for idx in near])
    if cKDTree(middle).query(members + 0.5)[0].max() <= BAND_HALF_WIDTH:
        return middle
    return _straight_middle(members)


def _straight_middle(members, min_length=MIN_BAND_LENGTH):
    """The middle line of a straight band, or None: the centroids of its cells in unit bins
    along its principal axis, where every cell lies within BAND_HALF_WIDTH of the axis.

    The longest path misses a band whose two crossings were traced as two lines joined at
    the ends (a ring around cells of one colour): straight, it is still one sliver.

    Degenerate bands (short ones come here from :func:`_band_path`, down to a single cell):
    fewer cells than ``min_length`` cannot fill ``min_length`` unit bins (one cell, whose SVD
    has a single axis, and two cells: None); a band of one column or one row has no spread
    across its axis (``across`` all 0: kept); a diagonal row of cells sqrt(2) apart leaves
    an empty bin from four cells on (None); a compact blob (2 x 2) has no principal axis, and
    any axis SVD picks bins it within BAND_HALF_WIDTH.
    """
    if len(members) < max(min_length, 2):
        return None
    p = members + 0.5
    m = p.mean(axis=0)
    _, _, vt = np.linalg.svd(p - m, full_matrices=False)
    along, across = (p - m) @ vt[0], (p - m) @ vt[1]
    if np.abs(across - np.median(across)).max() > BAND_HALF_WIDTH:
        return None
    # (a band along a grid axis has its cells a whole number apart: rounding must not merge two)
    bins = np.floor(along - along.min() + 1e-9).astype(np.int64)
    count = np.bincount(bins)
    if (count == 0).any() or len(count) < min_length:
        return None
    return np.column_stack([np.bincount(bins, p[:, j]) / count for j in range(2)])


def _tapered(left, right, chain, width, read):
    """The loop's two sides where the sliver tapers to nothing, or None where it is all tip.

    At a tip (a strip whose two crossings are one, ``width`` 0: :func:`_strip_crossings`) the
    two sides would touch, and the fit's self-crossing check cuts the loop there (soapbox.stp
    z 16.15: a groove 0.25 cells wide at most lost 0.8 mm of each end). Those strips are left
    out, but for the outermost that found its tip itself (``read``; one that found nothing
    copies its neighbour's, and at the band's end cell that lies past the tip): one point.
    """
    wide = width > 0
    if wide.sum() < 3:
        return None
    ends = np.nonzero(wide | read)[0]
    keep = wide.copy()
    keep[[ends[0], ends[-1]]] = True
    return left[keep], right[keep], chain[keep]


def sliver_loop(chain, closed, members, cells, cell_points):
    """A closed contour around a sliver: a band of cells crossed twice across its width.

    The boundary tracer reads a band one or two cells wide as an open surface's; one a little
    wider it closes, but its border cells then hold both crossings, which the plane fits
    cannot tell apart. Either way the strips across the band give the two crossings.

    Parameters
    ----------
    chain : (k, 2) int64
        The curve's cells as ``order_curve`` ordered them: end to end where ``closed`` is
        False, the outer border where it is True.
    closed : bool
    members : (m, 2) int64
        All the curve's BLACK cells.
    cells : LayerCells
    cell_points : callable(rows) -> (g (p, 2) float64, h (p,) float64, sid (p,) int or None)
        The points of the given cells: position (grid units), height above the plane (cells)
        and surface.

    Returns
    -------
    (xy (m, 2) float64 grid units, chain (m, 2) int64, marks (m,) int8), or None
        The loop, out along one crossing and back along the other (each sample with the cell
        it came from, its four ends marked as corners for the fit), or None where the band is
        not a sliver.
    """
    if closed:
        from ..planar import shoelace_area

        # cheap first: a band w cells wide encloses about (w - 1) / 2 cells per border cell
        if abs(shoelace_area(chain)) > MAX_AREA_PER_BORDER_CELL * len(chain):
            return None
        centres = _band_path(members)
        if centres is None:
            return None
        chain = np.floor(centres).astype(np.int64)
    k = len(chain)
    if k < 3:
        return None
    if closed:
        offsets, reach = _OFFSETS5, REACH + 1.0
    else:
        centres = chain + 0.5
        offsets, reach = OFFSETS, REACH
    t, n = _frames(centres)
    two = np.full((k, 2), np.nan)
    side = np.zeros(k, np.int8)
    strips = [None] * k

    def read(i):
        g, h, sid = cell_points(cells.rows(chain[i] + offsets))
        strips[i] = (g, h)
        found = _strip_crossings(g, h, sid, centres[i], t[i], n[i], reach) if len(g) else None
        if found is not None:
            two[i], side[i] = found

    # a few strips first: most bands are an open surface's, and one strip in two showing a
    # single crossing settles it
    probe = np.unique(np.linspace(0, k - 1, min(k, PROBES)).astype(np.int64))
    for i in probe:
        read(i)
    if (~np.isnan(two[probe, 0])).mean() < MIN_TWO_CROSSINGS:
        return None
    for i in np.setdiff1d(np.arange(k), probe):
        read(i)
    ok = ~np.isnan(two[:, 0])
    if ok.mean() < MIN_TWO_CROSSINGS:
        return None
    # a strip that missed one of its crossings takes its neighbours' offsets
    idx = np.arange(k)
    two = np.column_stack([np.interp(idx, idx[ok], two[ok, j]) for j in range(2)])
    votes = side[ok].sum()
    major = int(np.sign(votes))
    left = centres + two[:, :1] * n
    right = centres + two[:, 1:] * n
    keep = _straight_ends(left) & _straight_ends(right)
    if keep.sum() < 3:
        return None
    left, right, chain, strips = left[keep], right[keep], chain[keep], [x for x, y in zip(strips, keep) if y]
    centres, t, n, two, read = centres[keep], t[keep], n[keep], two[keep], ok[keep]
    k = len(chain)
    # the ends: as far as the sliver's points reach
    # (outwards along the band's last few cells: the end cell's own frame may be turned)
    span = min(k - 1, 5)
    for i, j in ((0, span), (k - 1, k - 1 - span)):
        if two[i, 1] == two[i, 0]:
            continue  # a tip: the crossings meet in its own strip, and the wall's points go on
        out = centres[i] - centres[j]
        out /= max(np.linalg.norm(out), 1e-12)
        g, h = strips[i]
        shift = _end_shift(g, h, centres[i], out, n[i], two[i], major, reach + 1.0) * out
        left[i] += shift
        right[i] += shift
    tapered = _tapered(left, right, chain, two[:, 1] - two[:, 0], read)
    if tapered is None:
        return None
    left, right, chain = tapered
    k = len(chain)
    xy = np.vstack([left, right[::-1]])
    # the four ends of the two crossings are corners whatever their angle (a fitted spline
    # rounding a turn across a sliver's width swings out of it)
    marks = np.zeros(2 * k, np.int8)
    marks[[0, k - 1, k, 2 * k - 1]] = Mark.CREASE
    return xy, np.vstack([chain, chain[::-1]]), marks
