"""3MF slice stack (``layers.3mf``), read back by lib3mf (the 3MF Consortium's reference
library), on nested tubes whose layer areas are known: a ring of radius 20 (outer), 15 (a
hole) and 5 (an island in the hole)."""

import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest

from pointslice import Model, slice_model
from pointslice.export.formats import EXPORTERS, parse_formats
from pointslice.export.regions import layer_polygons
from pointslice.model import revolve

lib3mf = pytest.importorskip("lib3mf", reason="lib3mf (the 3MF reference reader) is not installed: pip install lib3mf")

EPS = 0.05
H = 1.0
RADII = (20.0, 15.0, 5.0)  # outer, hole, island
HEIGHT = 3.0


def tubes(*radii, height=HEIGHT, source="tubes"):
    lin = np.array([0, 0, 1, 1], float)
    return Model([revolve([[r, 0], [r, height]], [1, 1], lin, 1, f"r{r}") for r in radii], source=source)


@pytest.fixture(scope="module")
def island():
    return slice_model(tubes(*RADII, source='odd <&"name>.3dm'), layer_height=H, epsilon=EPS, jobs=1)


@pytest.fixture(scope="module")
def package(island, tmp_path_factory):
    (path,) = EXPORTERS["3mf"](island, tmp_path_factory.mktemp("threemf"), None)
    return path


def read_stack(path):
    """(zbottom, [(ztop, vertices (n, 2), [polygon index arrays])]) through lib3mf."""
    model = lib3mf.get_wrapper().CreateModel()
    model.QueryReader("3mf").ReadFromFile(str(path))
    stacks = model.GetSliceStacks()
    assert stacks.Count() == 1
    stacks.MoveNext()
    stack = stacks.GetCurrentSliceStack()
    objects = model.GetMeshObjects()
    assert objects.Count() == 1 and objects.MoveNext()
    obj = objects.GetCurrentMeshObject()
    assert obj.HasSlices(False) and obj.GetSliceStack().GetResourceID() == stack.GetResourceID()
    assert obj.GetSlicesMeshResolution() == lib3mf.SlicesMeshResolution.Lowres
    slices = []
    for k in range(stack.GetSliceCount()):
        s = stack.GetSlice(k)
        v = np.array([p.Coordinates[:] for p in s.GetVertices()], float).reshape(-1, 2)
        slices.append((s.GetZTop(), v, [np.array(s.GetPolygonIndices(i)) for i in range(s.GetPolygonCount())]))
    return stack.GetBottomZ(), slices


def shoelace(p):
    x, y = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def test_registered():
    assert "3mf" in parse_formats("all") and parse_formats("3MF") == ["3mf"]


def test_package_parts(package):
    with zipfile.ZipFile(package) as zf:
        assert {"[Content_Types].xml", "_rels/.rels", "3D/3dmodel.model"} <= set(zf.namelist())
        root = ET.fromstring(zf.read("3D/3dmodel.model"))  # the odd name is escaped, so this parses
    obj = root.find("{http://schemas.microsoft.com/3dmanufacturing/core/2015/02}resources/"
                    "{http://schemas.microsoft.com/3dmanufacturing/core/2015/02}object")
    assert obj.get("name") == 'odd <&"name>'
    assert "s" in root.get("requiredextensions").split()


def test_slice_stack_read_by_lib3mf(island, package):
    zbottom, slices = read_stack(package)
    assert zbottom == pytest.approx(0.0)
    assert len(slices) == len(island.layers) == round(HEIGHT / H)
    # a layer's slab is [z - h/2, z + h/2] with the plane in its middle; ztop is its top
    tops = [t for t, _, _ in slices]
    assert tops == pytest.approx([H * (i + 1) for i in range(len(slices))], abs=1e-5)
    assert tops == pytest.approx([layer.z + H / 2 for layer in island.layers], abs=1e-5)
    expect = np.pi * np.array(RADII) ** 2 * [1, -1, 1]  # signed: outer CCW, hole CW, island CCW
    for (_, verts, polys), layer in zip(slices, island.layers):
        assert len(polys) == 3
        for idx in polys:
            assert idx[0] == idx[-1] and len(idx) > 3  # closed: the last segment ends at startv
        areas = np.array([shoelace(verts[idx[:-1]]) for idx in polys])
        areas = areas[np.argsort(-np.abs(areas))]
        np.testing.assert_allclose(areas, expect, rtol=0.01)
        # the positive fill rule of these polygons covers the layer's regions (shapely)
        region = layer_polygons(layer, EPS / 20).area
        assert areas.sum() == pytest.approx(region, rel=0.01)
        assert areas.sum() == pytest.approx(np.pi * (RADII[0] ** 2 - RADII[1] ** 2 + RADII[2] ** 2), rel=0.01)


def test_empty_layer_is_a_bare_slice(tmp_path):
    """A layer with no contour is still a slice, with only its ztop (the spec's void slice)."""
    from dataclasses import replace

    res = slice_model(tubes(10.0, height=2.0), layer_height=H, epsilon=EPS, jobs=1)
    empty = replace(res.layers[0], contours=())
    res = replace(res, layers=(empty, *res.layers[1:]))
    (path,) = EXPORTERS["3mf"](res, tmp_path, None)
    _, slices = read_stack(path)
    assert [len(p) for _, _, p in slices] == [0, 1]
    assert slices[1][0] > slices[0][0]
