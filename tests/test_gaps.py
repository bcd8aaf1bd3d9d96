"""Open curves: the true gap between the nearest free ends, and joining ends of different curves.

The models are built with known cracks, and every expected number comes from the geometry
built (the crack's chord, the circle's area) or from OpenCascade, never from the code's output.
"""

from types import SimpleNamespace

import numpy as np
import pytest
import shapely

from pointslice import Model, slice_model
from pointslice.model import cylinder
from pointslice.slicing.gaps import Piece, join, true_gaps
from pointslice.testing import defects

EPS = 0.05
R = 10.0
CRACK = 0.1  # mm: two eps, a gap the printer would show
TURN = 0.3  # rad: the model turned off the grid's axes, so both cracks cut the cell rows


def arc(a0, a1, r=R, step=EPS):
    """(k, 2): points on the circle of radius r from angle a0 to a1, about ``step`` apart."""
    t = np.linspace(a0, a1, max(int(abs(a1 - a0) * r / step), 2) + 1)
    return np.c_[r * np.cos(t), r * np.sin(t)]


def piece(xy, closed=False):
    return Piece(np.asarray(xy, float), closed, None, np.zeros((len(xy), 2), np.int64))


def chord(angle, r=R):
    return 2 * r * np.sin(angle / 2)


# -- the matching on its own, on polylines ------------------------------------------------


def two_arcs():
    """A circle broken at angles 0 and pi by gaps of CRACK (as chords), in two arcs."""
    g = CRACK / R  # angular width of each gap (arc length CRACK)
    return [arc(0.0, np.pi - g), arc(np.pi, 2 * np.pi - g)], g


def test_gaps_lie_between_the_ends_of_different_curves():
    (a, b), g = two_arcs()
    gaps = true_gaps([a, b])
    assert len(gaps) == 2  # one per open curve
    widths = sorted(w for _, _, w in gaps)
    assert widths == pytest.approx([chord(g)] * 2, abs=1e-9)
    # at the two breaks, not across the circle between the far ends of one arc
    mids = sorted((x, y) for x, y, _ in gaps)
    expect = sorted([tuple(R * np.cos(g / 2) * np.array([np.cos(m), np.sin(m)])) for m in (np.pi - g / 2, 2 * np.pi - g / 2)])
    assert np.allclose(mids, expect, atol=1e-9)


def test_a_curve_whose_own_ends_are_nearest_reports_them():
    # a quarter missing: one curve, its own ends a quarter circle's chord apart
    c = arc(0.0, 1.5 * np.pi)
    far = arc(0.2, 0.4, r=3 * R)  # another open curve, far from both ends
    gaps = true_gaps([c, far])
    assert len(gaps) == 2
    own = min(gaps, key=lambda g: np.hypot(g[0] - R / 2, g[1] + R / 2))  # the chord from (R, 0) to (0, -R)
    assert own == pytest.approx((R / 2, -R / 2, chord(np.pi / 2)), abs=1e-9)


def test_join_closes_the_chain_of_two_arcs_and_keeps_its_area():
    (a, b), g = two_arcs()
    out, widths = join([piece(a), piece(b[::-1])], 2 * CRACK)  # one arc reversed: ends in any order
    assert len(out) == 1 and out[0].closed
    assert sorted(widths) == pytest.approx([chord(g)] * 2, abs=1e-9)
    poly = shapely.Polygon(out[0].xy)
    assert poly.is_valid
    # the bridges are chords of the gaps: the polygon is the inscribed one, within the two
    # segments cut off by the chords and the arcs' own chordal error
    assert abs(poly.area) == pytest.approx(np.pi * R**2, rel=1e-4)
    # no bridge sample further than the gap from the circle
    assert np.abs(np.hypot(*out[0].xy.T) - R).max() < CRACK


def test_join_leaves_ends_wider_apart_than_asked():
    (a, b), _ = two_arcs()
    out, widths = join([piece(a), piece(b)], 0.5 * CRACK)
    assert len(out) == 2 and not any(p.closed for p in out) and not len(widths)


def test_join_chains_three_pieces_and_keeps_closed_ones():
    g = CRACK / R
    parts = [arc(0, 2 - g), arc(2, 4 - g)[::-1], arc(4, 2 * np.pi - g)]
    ring = piece(arc(0, 2 * np.pi, r=2.0)[:-1], closed=True)
    out, widths = join([piece(parts[0]), ring, piece(parts[1]), piece(parts[2])], 2 * CRACK)
    assert len(widths) == 3
    assert out[1] is ring and len(out) == 2 and out[0].closed
    assert abs(shapely.Polygon(out[0].xy).area) == pytest.approx(np.pi * R**2, rel=1e-4)


# -- a cylinder of patches with two cracks of 0.1 mm ----------------------------------------


def cracked_cylinder(crack=CRACK, turn=TURN):
    """The cylinder's side in four quarter patches, two of them turned about the axis by
    crack / R: each opens a crack of ``crack`` (arc length) at one side and overlaps its
    neighbour at the other. The cracks are at the patches' starts, 90 and 270 degrees, and the
    whole model is turned by ``turn``."""
    split = defects.split_bezier(cylinder(R, 20.0))
    side = [i for i, s in enumerate(split.surfaces) if "side" in s.name]
    assert len(side) == 4
    model = defects.crack(defects.crack(split, side[1], crack), side[3], crack)
    c, s = np.cos(turn), np.sin(turn)
    turned = [x.transformed(matrix=[[c, -s, 0], [s, c, 0], [0, 0, 1]]) for x in model.surfaces]
    return Model(turned, source="cylinder with two cracks")


@pytest.fixture(scope="module")
def cracked():
    return cracked_cylinder()


def crack_middles(crack=CRACK, turn=TURN):
    g = crack / R
    ang = turn + np.array([np.pi / 2, 3 * np.pi / 2]) + g / 2
    return R * np.cos(g / 2) * np.c_[np.cos(ang), np.sin(ang)]


def slice_cracked(model, close_gaps=0.0):
    return slice_model(model, layer_height=4.0, epsilon=EPS, jobs=1, close_gaps=close_gaps)


def test_cracks_are_reported_with_their_true_width_and_place(cracked):
    res = slice_cracked(cracked)
    assert res.layers
    for layer in res.layers:
        assert len(layer.contours) == 2 and not any(c.closed for c in layer.contours), layer.index
        assert len(layer.gaps) == 2
        where = np.array([(x, y) for x, y, _ in layer.gaps])
        d = np.linalg.norm(where[:, None] - crack_middles()[None], axis=2)
        assert d.min(axis=1).max() < EPS, (layer.index, layer.gaps)  # one gap at each crack
        assert sorted(d.argmin(axis=1)) == [0, 1]
        for _, _, w in layer.gaps:
            assert w == pytest.approx(chord(CRACK / R), abs=EPS / 4), (layer.index, layer.gaps)


def test_a_crack_just_wider_than_eps_reads_its_own_width():
    """The chain stops at its last BLACK cell, a cell or more short of the face's edge: the
    gap is measured to where each face ends at the plane, not between the last samples."""
    crack = 1.4 * EPS
    res = slice_cracked(cracked_cylinder(crack, turn=1.0))
    widths = [w for layer in res.layers for _, _, w in layer.gaps]
    assert len(widths) >= len(res.layers)  # it does split (at one crack or both)
    assert np.allclose(widths, chord(crack / R), atol=EPS / 5), widths


def test_close_gaps_joins_the_two_curves_into_the_circle(cracked):
    res = slice_cracked(cracked, close_gaps=2 * CRACK)
    for layer in res.layers:
        assert len(layer.contours) == 1 and layer.contours[0].closed, layer.index
        assert not layer.gaps
        assert layer.closed_gaps == 2
        # where: on the circle, one at each crack (90 and 270 degrees, turned by TURN), each as wide
        assert len(layer.closed_gap_sites) == 2
        for x, y, w in layer.closed_gap_sites:
            assert abs(np.hypot(x, y) - R) < EPS and w == pytest.approx(chord(CRACK / R), abs=EPS / 4)
        ang = sorted(np.arctan2(y, x) % (2 * np.pi) for x, y, _ in layer.closed_gap_sites)
        assert np.allclose(ang, np.array([0.5, 1.5]) * np.pi + TURN, atol=2 * CRACK / R), (layer.index, ang)
        poly = shapely.Polygon(layer.contours[0].sample(spacing=0.01))
        assert poly.is_valid
        assert poly.area == pytest.approx(np.pi * R**2, rel=2e-3), layer.index  # counter-clockwise
        radial = np.hypot(*layer.contours[0].sample(spacing=0.01).T) - R
        assert np.abs(radial).max() < EPS, layer.index


def test_close_gaps_narrower_than_the_crack_leaves_it_open(cracked):
    res = slice_cracked(cracked, close_gaps=0.5 * CRACK)
    assert all(len(layer.gaps) == 2 and not layer.closed_gaps for layer in res.layers)


# -- bearing.iges (x1000): not sewn ----------------------------------------------------------

def prepared(path, scale):
    """A function slicing only the given layers of a model (all of the bearing's 314 take 30 s)."""
    from pointslice.api import prepare
    from pointslice.params import SliceParams
    from pointslice.sampling import sample
    from pointslice.slicing.grid import Grid
    from pointslice.slicing.layer import slice_layer

    params = SliceParams(epsilon=EPS, jobs=1)
    model, params, plan, bbox, z, _ = prepare(str(path), params, scale)
    grid = Grid.around(bbox, EPS)

    def slice_some(indices, close_gaps=0.0):
        layers = []
        for i in indices:
            pts, ids = sample(model, plan, z[i] - EPS, z[i] + EPS, clip=False, with_ids=True)
            keep = (pts[:, 2] >= z[i] - EPS) & (pts[:, 2] < z[i] + EPS)
            layer, _ = slice_layer(pts[keep], z[i], i, grid, surface_ids=ids[keep], refine_mode=params.refine.value,
                                   tolerance=params.tolerance, degree=params.degree,
                                   corner_angle=params.corner_angle, close_gaps=close_gaps)
            layers.append(layer)
        return layers

    return model, slice_some


def exact_free_ends(model, z):
    """(k, 2): ends of OpenCascade's exact section edges that no other edge shares, and the
    distance from each to the nearest other such end."""
    from scipy.spatial import cKDTree

    from pointslice.evaluation.accuracy import placed_file_shape
    from pointslice.evaluation.exact import exact_section

    lines = exact_section(placed_file_shape(SimpleNamespace(model=model)), z)
    ends = np.array([p for ln in lines for p in (ln[0], ln[-1])])
    d, _ = cKDTree(ends).query(ends, k=2)
    free = ends[d[:, 1] > 1e-3]
    d, _ = cKDTree(free).query(free, k=2)
    return free, d[:, 1]


@pytest.fixture(scope="module")
def bearing(shared_model):
    pytest.importorskip("OCP", reason="needs the cad extra")
    return prepared(shared_model("bearing.iges"), 1000.0)


def test_bearing_gaps_are_its_holes(bearing):
    """Layer 0 (z 0.05) crosses six small holes where the bracket's arms meet its bosses
    (faces that do not meet in the file: OpenCascade's own section ends there too). The
    report gives each hole's width, between the ends of the two curves either side."""
    model, slice_some = bearing
    layer, above = slice_some([0, 3])
    free, widths = exact_free_ends(model, layer.z)
    assert len(layer.gaps) == len(free) // 2 == 6
    for x, y, w in layer.gaps:
        # a hole of the exact section: its two free ends, nearest to each other, either side
        k = np.argsort(np.linalg.norm(free - [x, y], axis=1))[:2]
        assert np.linalg.norm(free[k].mean(axis=0) - [x, y]) < EPS
        assert w == pytest.approx(np.linalg.norm(free[k[0]] - free[k[1]]), abs=EPS / 2)
        assert w == pytest.approx(widths[k[0]], abs=EPS / 2)
    # above the holes (z 0.35) the faces meet: closed, as OpenCascade's section is
    assert not len(exact_free_ends(model, above.z)[0])
    assert above.contours and all(c.closed for c in above.contours)


def test_bearing_close_gaps_closes_the_holes(bearing):
    """With --close-gaps wider than the holes (3.3 mm at most, by OpenCascade's section), every
    contour is closed, one gap bridged per hole."""
    model, slice_some = bearing
    layers = slice_some([0, 1, 2], close_gaps=3.5)
    for layer in layers:
        free, widths = exact_free_ends(model, layer.z)
        assert widths.max(initial=0.0) < 3.5 - 2 * EPS
        assert layer.contours and all(c.closed for c in layer.contours), layer.index
        assert layer.closed_gaps == len(free) // 2, layer.index
