"""Real CAD files from ../shared/models, against OpenCascade's exact sections."""

import numpy as np
import pytest

from pointslice import slice_model

pytest.importorskip("OCP", reason="needs the cad extra: pip install 'pointslice[cad]'")
pytest.importorskip("shapely", reason="needs shapely (the cad extra)")

from pointslice.evaluation.exact import compare_layer, off_the_faces, unexplained  # noqa: E402

EPS = 0.05


@pytest.fixture(scope="module")
def sliced(shared_model):
    """``sliced(name, scale, layer_height)``: the model sliced once for all tests of this module."""
    cache = {}

    def get(name, scale, layer_height):
        key = (name, scale, layer_height)
        if key not in cache:
            cache[key] = slice_model(str(shared_model(name)), layer_height=layer_height, epsilon=EPS, scale=scale, jobs=2)
        return cache[key]

    return get


@pytest.mark.parametrize(
    "name, scale, layer_height",
    [
        ("occ_bottle.brep", 1.0, 1.0),
        ("propeller.rle", 0.1, 1.0),
        ("screw.step", 1.0, 0.7),
        ("hammer.iges", 1 / 200, 2.0),
    ],
)
def test_brep_layers_match_exact_section(name, scale, layer_height, sliced, exact_reference):
    from pointslice.testing.references import chosen_layers

    r = sliced(name, scale, layer_height)
    ref = exact_reference(r)  # OpenCascade's sections and distances, cached between runs
    assert len(r.layers) >= 10
    # every layer where the set of faces the plane crosses changes, three of each unchanged run
    layers = chosen_layers(r.layers, ref.face_zranges())
    checked = 0
    for layer in layers:
        exact = ref.section(layer.z)
        if not exact:
            continue
        assert layer.contours, f"{name}: layer {layer.index} is empty"
        c = compare_layer(layer, exact)
        # both ways within eps: every exact point near a contour, every contour point near the section
        if c.to_contours_max >= EPS:
            # the section can bridge a region trimmed out of a face of an unsewn model
            # (hammer.iges): then the section points no contour comes near must lie off the faces
            _, on = off_the_faces(layer, exact, None, EPS, distance=lambda p: ref.distance_within(p, EPS))
            assert not len(on), (name, layer.index, c, on[:3])
        if c.to_exact_max >= EPS:
            # BRepAlgoAPI_Section can miss part of a face of an unsewn model (hammer.iges):
            # then the contour point must at least lie on a face, by OpenCascade's own distance
            _, off = unexplained(layer, exact, None, EPS, distance=lambda p: ref.distance_within(p, EPS))
            assert not len(off), (name, layer.index, c, off[:3])
        checked += 1
    assert checked >= 0.9 * len(layers)


def test_chosen_layers_keep_every_change_of_faces():
    """Each run of layers crossing the same faces keeps its ends and middle; short runs stay whole."""
    from types import SimpleNamespace

    from pointslice.testing.references import chosen_layers

    layers = [SimpleNamespace(z=z + 0.5) for z in range(20)]
    zranges = np.array([[0.0, 20.0], [3.0, 4.0], [10.0, 19.0]])  # runs: 0-2, 3, 4-9, 10-18, 19
    picked = [int(layer.z) for layer in chosen_layers(layers, zranges)]
    assert picked == [0, 1, 2, 3, 4, 6, 9, 10, 14, 18, 19]


def test_cached_reference_is_occ_own_answer(shared_model, tmp_path):
    """The cache gives back what OpenCascade computed, and a different placement is a new key."""
    from pointslice.evaluation.exact import distance_to_shape, exact_section
    from pointslice.testing.references import ExactReference

    r = slice_model(str(shared_model("occ_bottle.brep")), layer_height=20.0, epsilon=0.2, jobs=1)
    z = r.layers[0].z
    first = ExactReference(r, tmp_path)
    lines = first.section(z)
    again = ExactReference(r, tmp_path)
    cached = again.section(z)
    assert first.computed == 1 and again.computed == 0  # the second read it from the folder
    direct = exact_section(first.shape, z)
    assert len(cached) == len(direct) > 0 and all(np.array_equal(a, b) for a, b in zip(cached, direct))
    assert all(np.array_equal(a, b) for a, b in zip(lines, direct))
    pts = np.array([[0.0, 0.0, z], [100.0, 0.0, z]])
    assert np.array_equal(first.distance(pts), distance_to_shape(pts, first.shape))
    assert np.array_equal(again.distance(pts), distance_to_shape(pts, first.shape)) and again.computed == 0
    # distance_within: OpenCascade's distance to the whole shape wherever that is below tol,
    # and at least tol elsewhere: on the section (0), just off it, and far from every face
    on = np.vstack(direct)[::7]
    near = np.column_stack([on + [0.03, 0.0], np.full(len(on), z)])
    far = np.array([[0.0, 0.0, z], [100.0, 0.0, z], [0.0, 0.0, z + 30.0]])
    pts = np.vstack([np.column_stack([on, np.full(len(on), z)]), near, far])
    whole, within = distance_to_shape(pts, first.shape), first.distance_within(pts, 0.05)
    assert (whole < 0.05).sum() > len(on) and (whole >= 0.05).any()  # both kinds present
    assert np.array_equal(within[whole < 0.05], whole[whole < 0.05]) and (within[whole >= 0.05] >= 0.05).all()
    r2 = slice_model(str(shared_model("occ_bottle.brep")), layer_height=20.0, epsilon=0.2, scale=2.0, jobs=1)
    assert ExactReference(r2, tmp_path).key != first.key


@pytest.mark.parametrize(
    "name, scale",
    [("occ_bottle.brep", 1.0), ("propeller.rle", 0.1), ("screw.step", 1.0)],
)
def test_closed_solids_give_closed_contours(name, scale, sliced):
    r = sliced(name, scale, 1.0)
    opens = [layer.index for layer in r.layers for c in layer.contours if not c.closed]
    assert not opens, f"{name}: open contours in layers {opens}"


def test_open_lens_gives_open_curves(shared_model):
    path = shared_model("sunglasses_lens.igs")
    r = slice_model(str(path), layer_height=1.0, epsilon=EPS, jobs=2)
    contours = [c for layer in r.layers for c in layer.contours]
    assert contours
    assert sum(not c.closed for c in contours) >= 0.9 * len(contours)


def test_face_past_its_period_converts_whole(shared_model):
    """The bottle's thread crest wraps twice around the neck: split at 2 pi, its second turn
    has u in [2 pi, 4 pi), which NurbsConvert folds into a sliver. It must come out whole."""
    from OCP.BRepGProp import BRepGProp
    from OCP.GProp import GProp_GProps

    from pointslice.model.occ import _faces, read_shape, shape_to_surfaces
    from pointslice.model.trims import trim_region

    shape = read_shape(shared_model("occ_bottle.brep"))
    surfaces, notes = shape_to_surfaces(shape)
    assert not notes
    for s in surfaces:
        if s.trims:
            (u0, u1), (v0, v1) = s.domain
            lo, hi = np.min(s.trims[0], axis=0), np.max(s.trims[0], axis=0)
            # the trim loops lie in the surface's domain (no trimmed part outside it)
            assert lo[0] >= u0 - 1e-4 and hi[0] <= u1 + 1e-4 and lo[1] >= v0 - 1e-4 and hi[1] <= v1 + 1e-4, s.name
    # and the area inside the trims matches OpenCascade's face areas in all
    total = 0.0
    for f in _faces(shape):
        p = GProp_GProps()
        BRepGProp.SurfaceProperties_s(f, p)
        total += abs(p.Mass())
    ours = 0.0
    for s in surfaces:
        (u0, u1), (v0, v1) = s.domain
        n = 200
        uu, vv = np.meshgrid(np.linspace(u0, u1, n), np.linspace(v0, v1, n), indexing="ij")
        pts = s.evaluate(uu.ravel(), vv.ravel()).reshape(n, n, 3)
        cell = np.linalg.norm(np.cross(np.diff(pts, axis=0)[:, :-1], np.diff(pts, axis=1)[:-1]), axis=-1)
        if s.trims:
            import shapely

            mid_u, mid_v = 0.5 * (uu[1:, 1:] + uu[:-1, :-1]), 0.5 * (vv[1:, 1:] + vv[:-1, :-1])
            cell = cell * shapely.contains_xy(trim_region(s), mid_u, mid_v)
        ours += cell.sum()
    assert ours == pytest.approx(total, rel=0.01)


def test_trimmed_hole_appears_in_layers():
    """A plate with a round hole trimmed out of one planar face: the hole must be in the layers."""
    from OCP.BRepAlgoAPI import BRepAlgoAPI_Cut
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeBox, BRepPrimAPI_MakeCylinder
    from OCP.gp import gp_Ax2, gp_Dir, gp_Pnt

    from pointslice.model import Model
    from pointslice.model.occ import shape_to_surfaces

    box = BRepPrimAPI_MakeBox(40.0, 30.0, 4.0).Shape()
    cyl = BRepPrimAPI_MakeCylinder(gp_Ax2(gp_Pnt(20, 15, -1), gp_Dir(0, 0, 1)), 6.0, 6.0).Shape()
    plate = BRepAlgoAPI_Cut(box, cyl).Shape()
    surfaces, notes = shape_to_surfaces(plate)
    assert not notes
    assert any(len(s.trims) > 1 for s in surfaces)  # the top and bottom faces carry the hole
    r = slice_model(Model(surfaces, source="plate"), layer_height=1.0, epsilon=EPS, jobs=1)
    for layer in r.layers:
        assert len(layer.contours) == 2, layer.index
        hole = min(layer.contours, key=lambda c: np.ptp(c.control_points[:, 0]))
        p = hole.sample(2000)
        assert np.abs(np.linalg.norm(p - [20, 15], axis=1) - 6).max() < EPS
