"""Two faces closer than a cell: a wedge tapering to its tip (issue 13, soapbox.stp).

The models are vertical planar walls, so every plane cuts them in the same polygon, known
exactly: the contour is checked against it both ways (Hausdorff distance).
"""

import numpy as np
import pytest

shapely = pytest.importorskip("shapely")

from pointslice import Model  # noqa: E402
from pointslice.evaluation.planes import slice_planes  # noqa: E402
from pointslice.model import Surface  # noqa: E402
from pointslice.params import SliceParams  # noqa: E402

EPS = 0.05


def walls(polygon, height=1.0):
    """A prism's side walls over ``polygon`` ((k, 2), counter-clockwise), one face per edge."""
    faces = []
    for p, q in zip(polygon, np.roll(polygon, -1, axis=0)):
        corners = np.array([[[*p, 0.0], [*p, height]], [[*q, 0.0], [*q, height]]])
        faces.append(Surface.bezier(corners, name="wall"))
    return Model(faces, source="wedge")


def wedge(angle, rotation, length=2.0):
    """A quadrilateral with a tip of ``angle`` degrees at (0.013, 0.021) (the model's lowest x
    and y there: its sides start on grid lines, as soapbox.stp's wall does), turned by
    ``rotation`` degrees about the tip; 0.14 mm wide ``length`` from the tip at 4 degrees."""
    a = np.radians(angle)
    pts = np.array([[0.0, 0.0], [length + 1.0, 0.0], [length + 1.0, 1.5], [length * np.cos(a), length * np.sin(a)]])
    r = np.radians(rotation)
    turn = np.array([[np.cos(r), -np.sin(r)], [np.sin(r), np.cos(r)]])
    return pts @ turn.T + [0.013, 0.021]


@pytest.mark.parametrize("angle, rotation", [(4, 0), (4, 90), (4, 30), (2, 0), (8, 17)])
def test_wedge_thinner_than_a_cell_is_followed_to_its_tip(angle, rotation):
    # the last 0.7 mm (14 cells) of a 4-degree wedge is narrower than a cell: its BLACK band is
    # one cell wide, the chain passes each of its cells twice, and both passes were put on the
    # same points, cut as a dangling sheet's spike or crossing each other: the tip was lost
    # (3.7 to 28 eps short)
    polygon = wedge(angle, rotation)
    res = slice_planes(walls(polygon), SliceParams(0.1, EPS, jobs=1), heights=[0.55])
    (layer,) = res.layers
    (contour,) = layer.contours
    assert contour.closed and layer.spikes == 0
    exact = shapely.Polygon(polygon + res.model.translate[:2]).exterior
    curve = shapely.LineString(contour.sample(spacing=EPS / 10))
    assert shapely.hausdorff_distance(curve, exact, densify=0.01) <= EPS


def test_dangling_sheet_is_still_cut():
    # a fin of one face sticking out of the wedge's wide end: a spike of one surface, cut as
    # before (the two passes of its fold lie on the same face)
    polygon = wedge(4, 0)
    model = walls(polygon)
    fin = np.array([[[3.013, 0.8, 0.0], [3.013, 0.8, 1.0]], [[4.013, 0.8, 0.0], [4.013, 0.8, 1.0]]])
    model = Model(list(model.surfaces) + [Surface.bezier(fin, name="fin")], source="wedge with fin")
    res = slice_planes(model, SliceParams(0.1, EPS, jobs=1), heights=[0.55])
    (layer,) = res.layers
    assert layer.spikes == 1
    (contour,) = layer.contours
    pts = contour.sample(spacing=EPS / 10)
    assert pts[:, 0].max() < 3.013 + EPS
