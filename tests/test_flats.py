"""Layers whose plane lies within eps of a flat top, a ridge or a crest (slicing/flats.py).

Each case is an OpenCascade solid sliced at a single plane near its highest point and
compared with the exact answer: the analytic section, and OpenCascade's own plane section.
"""

import numpy as np
import pytest

pytest.importorskip("OCP")

import shapely  # noqa: E402
from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform  # noqa: E402
from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder  # noqa: E402
from OCP.gp import gp_Ax1, gp_Ax2, gp_Dir, gp_Pnt, gp_Trsf, gp_Vec  # noqa: E402

from pointslice.api import prepare  # noqa: E402
from pointslice.evaluation.exact import compare_layer, exact_section  # noqa: E402
from pointslice.export.regions import layer_polygons  # noqa: E402
from pointslice.model import Model  # noqa: E402
from pointslice.model.occ import shape_to_surfaces  # noqa: E402
from pointslice.params import SliceParams  # noqa: E402
from pointslice.sampling import sample  # noqa: E402
from pointslice.slicing.grid import Grid  # noqa: E402
from pointslice.slicing.layer import slice_layer  # noqa: E402

EPS = 0.05
TILT = 0.5


def _moved(shape, trsf):
    return BRepBuilderAPI_Transform(shape, trsf, True).Shape()


def _box(tilt=0.0):
    shape = BRepPrimAPI_MakeBox(gp_Pnt(-10, -5, -2.5), 20.0, 10.0, 5.0).Shape()
    if tilt:
        t = gp_Trsf()
        t.SetRotation(gp_Ax1(gp_Pnt(0, 0, 0), gp_Dir(1, 0, 0)), tilt)
        shape = _moved(shape, t)
    return shape


def _lying_cylinder(radius, length):
    return BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(-length / 2, 0, 0), gp_Dir(1, 0, 0)), radius, length).Shape()


class _Sliced:
    """A solid placed as pointslice places it, sliced at any one plane."""

    def __init__(self, shape):
        surfaces, _ = shape_to_surfaces(shape, "test")
        params = SliceParams(layer_height=0.1, epsilon=EPS)
        self.model, self.params, self.plan, bbox, _, _ = prepare(Model(surfaces, source="test"), params)
        self.top = float(bbox[1, 2])
        self.grid = Grid.around(bbox, EPS)
        t = gp_Trsf()
        t.SetTranslation(gp_Vec(*map(float, self.model.translate)))
        self.shape = _moved(shape, t)

    def layer(self, z):
        pts, ids = sample(self.model, self.plan, z - EPS, z + EPS, clip=False, with_ids=True)
        m = (pts[:, 2] >= z - EPS) & (pts[:, 2] < z + EPS)
        p = self.params
        layer, _ = slice_layer(pts[m], z, 0, self.grid, surface_ids=ids[m], tolerance=p.tolerance,
                               degree=p.degree, corner_angle=p.corner_angle)
        return layer


@pytest.fixture(scope="module")
def box():
    return _Sliced(_box())


@pytest.mark.parametrize("below", [EPS / 10, EPS / 2])
def test_box_just_below_its_top_is_the_whole_rectangle(box, below):
    layer = box.layer(box.top - below)
    assert [c.closed for c in layer.contours] == [True]
    region = layer_polygons(layer, EPS / 20)
    rect = shapely.box(-10, -5, 10, 5)
    # the outline within a tenth of eps all round: less than perimeter x eps / 10 of area apart
    assert region.symmetric_difference(rect).area < 60 * EPS / 10


def test_box_just_above_its_top_is_empty(box):
    assert box.layer(box.top + EPS / 10).contours == ()


@pytest.fixture(scope="module")
def tilted_box():
    return _Sliced(_box(TILT))


@pytest.mark.parametrize("below", [0.001, 0.01, EPS / 2])
def test_tilted_box_ridge_is_a_closed_sliver(tilted_box, below):
    """Under the ridge of a box tilted 0.5 rad about x the section is a 20 mm long strip
    below * (tan 0.5 + cot 0.5) wide (0.002 to 0.06 mm: a cell or less): one closed contour,
    within eps of the exact section, its area that of the strip."""
    z = tilted_box.top - below
    layer = tilted_box.layer(z)
    assert [c.closed for c in layer.contours] == [True]
    exact = exact_section(tilted_box.shape, z)
    assert compare_layer(layer, exact).max <= EPS
    width = below * (np.tan(TILT) + 1 / np.tan(TILT))
    assert shapely.Polygon(layer.contours[0].sample(spacing=EPS / 20)).is_valid  # simple
    region = layer_polygons(layer, EPS / 20)
    assert region.area == pytest.approx(20 * width, rel=0.08)


@pytest.mark.parametrize("radius, d", [(1.0, 0.0002), (1.0, 0.001), (1.0, 0.002), (5.0, 0.0002)])
def test_lying_cylinder_crest_is_a_closed_strip(radius, d):
    """A cylinder on its side, the plane d under its top line: the section is a 10 mm strip of
    the chord's width 2 sqrt(2 r d - d^2) (0.04 to 0.13 mm: one to three cells), closed and
    simple. The narrowest is a band the tracer read as open; the wider ones it closed, with
    their border cells holding both crossings, or as two lines joined at the ends (areas were
    25% off)."""
    cyl = _Sliced(_lying_cylinder(radius, 10.0))
    z = cyl.top - d
    layer = cyl.layer(z)
    assert [c.closed for c in layer.contours] == [True]
    chord = 2 * np.sqrt(2 * radius * d - d * d)
    assert shapely.Polygon(layer.contours[0].sample(spacing=EPS / 20)).is_valid  # simple
    region = layer_polygons(layer, EPS / 20)
    assert region.area == pytest.approx(10.0 * chord, rel=0.02)
    assert compare_layer(layer, exact_section(cyl.shape, z)).max <= EPS


def _groove_under_a_dome(radius=50.0, below=40.0, width=0.0125):
    """A block with a void cut in it: the part beyond the wall x = 0 of a sphere of ``radius``
    centred at (-c, 0, 0), c chosen so that the plane z = ``below`` cuts the void in a circular
    segment ``width`` wide against the wall. The sphere meets the wall at z = sqrt(R^2 - c^2),
    9 um above the plane: a groove closing over it, as in soapbox.stp at z 16.15."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Common, BRepAlgoAPI_Cut
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeSphere

    r = np.sqrt(radius**2 - below**2)
    c = r - width
    sphere = BRepPrimAPI_MakeSphere(gp_Pnt(-c, 0, 0), radius).Shape()
    beyond = BRepPrimAPI_MakeBox(gp_Pnt(0, -20, below - 10), 30.0, 40.0, 20.0).Shape()
    void = BRepAlgoAPI_Common(sphere, beyond).Shape()
    block = BRepPrimAPI_MakeBox(gp_Pnt(-5, -5, below - 2), 10.0, 10.0, 3.0).Shape()
    return BRepAlgoAPI_Cut(block, void).Shape(), r, c


def test_groove_tapering_to_its_tips_is_a_closed_hole():
    """The groove's section is a circular segment 0.25 cells wide and 2 sqrt(r^2 - c^2) long
    (1.7 mm), a hole in the block's rectangle: where it narrows to its tips the dome's
    crossing comes within 0.15 cells of the wall's. Its band was read as an open curve and
    dropped (the curve distance was the segment's half length), or its tips cut off."""
    shape, r, c = _groove_under_a_dome()
    groove = _Sliced(shape)
    z = 40.0 + float(groove.model.translate[2])
    layer = groove.layer(z)
    assert sorted(c.closed for c in layer.contours) == [True, True]
    exact = exact_section(groove.shape, z)
    assert compare_layer(layer, exact).max <= EPS
    region = layer_polygons(layer, EPS / 20)
    half = np.sqrt(r * r - c * c)
    assert half > 0.8  # a groove 34 cells long
    x0, y0 = groove.model.translate[:2]
    segment = shapely.Point(-c + x0, y0).buffer(r, 4096).intersection(shapely.box(x0, y0 - 5, x0 + 5, y0 + 5))
    # its area that of the segment, to within 10 um along its outline
    assert abs(region.area - (100 - segment.area)) < 0.01 * segment.length



def _ellipsoid(a, b, c, cut):
    """The solid x^2/a^2 + y^2/b^2 + z^2/c^2 <= 1 (a unit sphere scaled along the axes), the
    part x < -``cut`` cut off: the grid, placed from the bounding box, then has the top's
    section inside one column of cells."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRepBuilderAPI import BRepBuilderAPI_GTransform
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeSphere
    from OCP.gp import gp_GTrsf

    g = gp_GTrsf()
    for i, v in enumerate((a, b, c), start=1):
        g.SetValue(i, i, v)
    e = BRepBuilderAPI_GTransform(BRepPrimAPI_MakeSphere(gp_Pnt(0, 0, 0), 1.0).Shape(), g, True).Shape()
    half = BRepPrimAPI_MakeBox(gp_Pnt(-2 * a, -2 * b, -2 * c), 2 * a - cut, 4 * b, 4 * c).Shape()
    return BRepAlgoAPI_Cut(e, half).Shape()


def test_crest_tip_a_fraction_of_a_cell_wide_is_a_closed_loop():
    """An ellipsoid (3, 24, 10) mm, the plane 56 nm under its top: the section is the ellipse
    of semi-axes (a, b) sqrt(1 - (1 - d/c)^2), 0.02 x 0.16 mm (0.4 x 3.3 cells), like the
    teapot's spout top at z 49.55 (its crest's curvature across the band, 1 / 0.9 mm, too).
    Its band, three cells of one column, was read as an open curve: too short for a sliver's
    middle line (and read along the axis, two of its cells fell in one bin). Closed, within
    eps of the ellipse both ways."""
    a, b, c, d = 3.0, 24.0, 10.0, 5.6e-5
    solid = _Sliced(_ellipsoid(a, b, c, 2.0125))
    z = solid.top - d
    layer = solid.layer(z)
    assert [k.closed for k in layer.contours] == [True]
    f = np.sqrt(1 - (1 - d / c) ** 2)
    assert 0.3 < 2 * a * f / EPS < 0.5 and 3 < 2 * b * f / EPS < 3.5
    x0, y0 = solid.model.translate[:2]
    th = np.linspace(0, 2 * np.pi, 400, endpoint=False)
    ellipse = np.column_stack([x0 + a * f * np.cos(th), y0 + b * f * np.sin(th)])
    pts = layer.contours[0].sample(spacing=EPS / 20)
    to_ellipse = max(shapely.LinearRing(ellipse).distance(shapely.Point(p)) for p in pts)
    to_loop = max(shapely.LinearRing(pts).distance(shapely.Point(p)) for p in ellipse)
    assert max(to_ellipse, to_loop) <= EPS
    assert compare_layer(layer, exact_section(solid.shape, z)).max <= EPS


def test_crest_above_the_plane_by_a_fraction_of_the_fits_residual():
    """A crest 0.001 cells above the plane on a crease (a parabola of curvature 0.03 / cell^2
    on one side, a face falling 0.05 per cell on the other: the teapot's spout top at z 49.55
    lies on a patch's edge), sampled in columns half a cell apart, one 0.03 cells from the
    crest. The height field fitted across the band misses the crest (it peaks under the
    plane): the crossings are read between the columns, within a column's spacing of the
    exact ones, -sqrt(0.001 / 0.03) and 0.001 / 0.05."""
    from pointslice.slicing.flats import _surface_crossings

    s = np.repeat(np.arange(-2.5, 2.5, 0.5) + 0.47, 3)
    u = np.tile([-0.8, -0.15, 0.5], len(s) // 3)
    h = np.where(s < 0, 0.001 - 0.03 * s * s, 0.001 - 0.05 * s)
    roots, rising, _ = _surface_crossings(s, u, h)
    exact = np.array([-np.sqrt(0.001 / 0.03), 0.001 / 0.05])
    assert list(rising) == [1, -1]
    assert np.abs(roots - exact).max() < 0.5
    assert exact[0] <= roots[0] < roots[1] <= exact[1]  # chords under the crest: inside it


def test_short_bands_of_every_degenerate_shape():
    """A closed band shorter than a sliver's middle line is read along its principal axis
    (slicing/flats.py, ``_straight_middle``), down to a single cell: cad12 raised IndexError
    on a one-cell band (a random cloud, a truncated .xyz, the cracked teapot). Each case:
    None, or the centroids of its unit bins along the axis."""
    from pointslice.slicing.flats import _band_path

    def band(cells):
        return _band_path(np.array(cells, dtype=np.int64) + 40)

    # one cell (its SVD has one axis), two cells: too short for three bins
    assert band([(0, 0)]) is None
    assert band([(0, 0), (0, 1)]) is None
    assert band([(0, 0), (1, 1)]) is None
    # one column, one row: no spread across the axis; every cell its own bin, in order
    for cells in ([(0, y) for y in range(3)], [(0, y) for y in range(7)], [(x, 0) for x in range(5)]):
        mid = band(cells)
        want = np.array(cells, float) + 40.5
        assert mid is not None and len(mid) == len(cells)
        o = np.argsort(mid @ (want[-1] - want[0]))
        assert np.allclose(mid[o], want)
    # a diagonal row: cells sqrt(2) apart along it, three still fill three bins, four leave one empty
    assert len(band([(i, i) for i in range(3)])) == 3
    assert band([(i, i) for i in range(4)]) is None
    # two columns side by side: each bin the middle of its pair
    mid = band([(x, y) for y in range(4) for x in (0, 1)])
    assert np.allclose(np.sort(mid[:, 1]), 40.5 + np.arange(4)) and np.allclose(mid[:, 0], 41.0)


def test_every_small_band_is_read_without_error():
    # every connected set of cells in a 3 x 3 block (the short-band reader's whole domain at
    # this size, compact blobs and L shapes included): None, or three or more points inside
    import itertools

    from scipy.sparse.csgraph import connected_components
    from scipy.spatial.distance import cdist

    from pointslice.slicing.flats import _band_path

    block = [(x, y) for y in range(3) for x in range(3)]
    for r in range(1, 10):
        for cells in itertools.combinations(block, r):
            c = np.array(cells, dtype=np.int64)
            if connected_components(cdist(c, c, "chebyshev") <= 1)[0] != 1:
                continue
            mid = _band_path(c)
            if mid is not None:
                assert len(mid) >= 3
                assert (mid >= c.min(axis=0)).all() and (mid <= c.max(axis=0) + 1).all()
