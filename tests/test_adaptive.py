"""Adaptive layer heights and snapped flats, against exact geometry (pointslice.slicing.adaptive)."""

import json
import re
import zipfile

import numpy as np
import pytest

from pointslice import slice_model
from pointslice.api import plane_heights, slabs
from pointslice.cli import main
from pointslice.errors import ParameterError
from pointslice.export.layers_json import result_to_dict
from pointslice.export.regions import layer_polygons
from pointslice.model import Model, Surface, load_model
from pointslice.params import SliceParams
from pointslice.slicing.adaptive import (
    SNAP_FRACTION,
    _range_max,
    adaptive_plan,
    cloud_quads,
    plan_layers,
    slope_profile,
    triangle_quads,
)

CUSP, THIN, THICK = 0.02, 0.05, 0.3


def rect(a, b, c, d, name):
    """A bilinear patch with corners a (0, 0), b (1, 0), c (0, 1), d (1, 1)."""
    return Surface.bezier(np.array([[a, c], [b, d]], float), name=name)


def box_faces(x0, x1, y0, y1, z0, z1, top=True, bottom=True):
    p = [(x, y, z) for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)]  # bit 0 x, bit 1 y, bit 2 z
    faces = [rect(p[0], p[1], p[4], p[5], "y0"), rect(p[2], p[3], p[6], p[7], "y1"),
             rect(p[0], p[2], p[4], p[6], "x0"), rect(p[1], p[3], p[5], p[7], "x1")]
    if bottom:
        faces.append(rect(p[0], p[1], p[2], p[3], "bottom"))
    if top:
        faces.append(rect(p[4], p[5], p[6], p[7], "top"))
    return faces


def box(h=5.0, half=10.0):
    return load_model(Model(box_faces(-half, half, -half, half, 0.0, h), source="box"))


def stepped(plate=1.0, top=4.0):
    """A 20 x 20 plate ``plate`` mm thick under a 10 x 10 block up to ``top``: a shoulder at z = plate."""
    faces = box_faces(-10, 10, -10, 10, 0, plate, top=False) + box_faces(-5, 5, -5, 5, plate, top, bottom=False)
    z = plate
    ring = [((-10, 5), (10, 10)), ((-10, -10), (10, -5)), ((-10, -5), (-5, 5)), ((5, -5), (10, 5))]
    for (x0, y0), (x1, y1) in ring:
        faces.append(rect((x0, y0, z), (x1, y0, z), (x0, y1, z), (x1, y1, z), "shoulder"))
    return load_model(Model(faces, source="stepped"))


def contiguous(plan, zmin, zmax):
    assert plan.bottom[0] == pytest.approx(zmin, abs=1e-12)
    assert plan.top[-1] == pytest.approx(zmax, abs=1e-9)
    np.testing.assert_allclose(plan.top[:-1], plan.bottom[1:], atol=1e-12)
    assert np.all((plan.bottom <= plan.z) & (plan.z < plan.top))
    assert np.all(np.diff(plan.z) > 0)


# -- the sphere: cusp of every layer from the sphere's own normal ---------------------------------

@pytest.fixture(scope="module")
def sphere_profile():
    return slope_profile(load_model("sphere"), spacing=0.1, step=0.01 / 8)


def sphere_cusp(bottom, top, radius=20.0):
    """t |n_z| at the worst point: on a sphere |n_z| = |z - c| / R, largest at an end of [bottom, top]."""
    c = radius
    worst = np.maximum(np.abs(bottom - c), np.abs(top - c)) / radius
    return (top - bottom) * worst


def test_sphere_cusp_within_bound(sphere_profile):
    # a thinnest layer below the cusp: the bound can hold everywhere, even at the poles
    plan = adaptive_plan(sphere_profile, CUSP, 0.01, THICK)
    contiguous(plan, 0.0, 40.0)
    cusp = sphere_cusp(plan.bottom, plan.top)
    assert cusp.max() <= CUSP * (1 + 1e-9)
    # not needlessly thin: each layer (but the last under the top) is at least 90% of the
    # thickest the sphere allows from its bottom, or the thickest allowed at all
    t = plan.thickness[:-2]
    b = plan.bottom[:-2]
    allowed = np.array([_largest(bb) for bb in b])
    assert np.all((t >= 0.9 * allowed) | (t >= THICK - 1e-12))
    assert np.isclose(plan.thickness[np.argmin(np.abs(plan.z - 20))], THICK)


def _largest(b, radius=20.0, hi=THICK):
    """Analytic: the thickest t in (0, hi] from b with sphere_cusp(b, b + t) <= CUSP (bisection)."""
    lo_t, hi_t = 0.0, hi
    if sphere_cusp(b, b + hi) <= CUSP:
        return hi
    for _ in range(60):
        mid = (lo_t + hi_t) / 2
        lo_t, hi_t = (mid, hi_t) if sphere_cusp(b, b + mid) <= CUSP else (lo_t, mid)
    return lo_t


def test_sphere_cusp_where_the_thinnest_allows(sphere_profile):
    # thinnest 0.05 > cusp: near the poles only the thinnest layer is left
    plan = adaptive_plan(sphere_profile, CUSP, THIN, THICK)
    cusp = sphere_cusp(plan.bottom, plan.top)
    thin = plan.thickness <= THIN + 1e-12
    assert cusp[~thin].max() <= CUSP * (1 + 1e-9)
    assert np.all(plan.thickness[:-2] >= THIN - 1e-12)
    assert len(plan) < len(plane_heights(0.0, 40.0, THIN))  # fewer than uniform layers at the thinnest
    assert len(sphere_profile.flats) == 0  # a sphere has no flat face


# -- the cylinder: vertical walls at the thickest, flat caps as boundaries --------------------------

def test_cylinder_walls_at_max_thickness():
    model = load_model("cylinder")
    prof = slope_profile(model, spacing=0.1, step=THIN / 8)
    np.testing.assert_allclose(prof.flats, [0.0, 20.0], atol=1e-9)
    plan = adaptive_plan(prof, CUSP, THIN, THICK, offset=0.005)
    contiguous(plan, 0.0, 20.0)
    t = plan.thickness
    # 20 mm = 66 x 0.3 + 0.2: every layer the thickest but the last, which the top cap forces
    assert np.all(np.isclose(t[:-1], THICK))
    assert t[-1] == pytest.approx(20.0 - 66 * THICK)
    # the caps are flat: a plane just inside each
    assert plan.z[0] == pytest.approx(0.005)
    assert plan.z[-1] == pytest.approx(20.0 - 0.005)


# -- a box and a shoulder: planes on the flat faces ---------------------------------------------------

def test_box_planes_beside_flat_top_and_bottom():
    model = box(h=5.0)
    params = SliceParams(layer_height=0.1, epsilon=0.05, adaptive=CUSP, min_layer_height=THIN,
                         max_layer_height=THICK, jobs=1)
    plan = plan_layers(model, params)
    np.testing.assert_allclose(plan.flats, [0.0, 5.0], atol=1e-9)
    contiguous(plan, 0.0, 5.0)
    offset = SNAP_FRACTION * min(params.epsilon, THIN)
    assert 0 < plan.z[0] <= offset * (1 + 1e-9)
    assert 0 < 5.0 - plan.z[-1] <= offset * (1 + 1e-9)
    assert np.all(np.isclose(plan.thickness[:-1], THICK))  # vertical walls between


def test_box_top_layer_is_the_whole_top():
    model = box(h=2.0)
    result = slice_model(model, params=SliceParams(epsilon=0.05, adaptive=CUSP, jobs=1))
    assert result.layer_plan is not None and result.layer_plan.variable
    first, last = (layer_polygons(result.layers[i], 0.05 / 20).area for i in (0, -1))
    assert first == pytest.approx(400.0, rel=1e-3)
    assert last == pytest.approx(400.0, rel=1e-3)
    d = result_to_dict(result)
    tops = [layer["top"] for layer in d["layers"]]
    assert tops[-1] == pytest.approx(2.0)
    assert [layer["thickness"] for layer in d["layers"]] == pytest.approx(np.diff(np.r_[0.0, tops]).tolist())


def test_shoulder_planes_either_side():
    model = stepped(plate=1.0, top=3.0)
    result = slice_model(model, params=SliceParams(epsilon=0.05, adaptive=CUSP, jobs=1))
    plan = result.layer_plan
    np.testing.assert_allclose(plan.flats, [0.0, 1.0, 3.0], atol=1e-9)
    k = int(np.searchsorted(plan.top, 1.0 - 1e-9))  # the layer ending at the shoulder
    assert plan.top[k] == pytest.approx(1.0)
    offset = SNAP_FRACTION * 0.05
    assert plan.z[k] == pytest.approx(1.0 - offset)
    assert plan.z[k + 1] == pytest.approx(1.0 + offset)
    below, above = (layer_polygons(result.layers[i], 0.05 / 20).area for i in (k, k + 1))
    assert below == pytest.approx(400.0, rel=1e-3)  # the plate, up to its top
    assert above == pytest.approx(100.0, rel=1e-3)  # the block


def test_snap_flats_uniform_keeps_a_thin_flange():
    # layers of 0.3 mm: the plate's top (0.5) lies in the layer [0.3, 0.6], whose plane (0.45)
    # is below it; the block's top (1.85) in [1.8, 2.1], which has no plane (its middle is over
    # the part): without snapping the block's last 0.05 mm is lost
    model = stepped(plate=0.5, top=1.85)
    plain = SliceParams(layer_height=0.3, epsilon=0.05, jobs=1)
    snapped = SliceParams(layer_height=0.3, epsilon=0.05, jobs=1, snap_flats=True)
    p0, p1 = plan_layers(model, plain), plan_layers(model, snapped)
    assert not p1.variable
    np.testing.assert_allclose(p1.thickness, 0.3)
    np.testing.assert_allclose(p0.bottom, p1.bottom[: len(p0)])
    offset = SNAP_FRACTION * 0.05
    assert p1.z[1] == pytest.approx(0.5 - offset)  # the plate's top, in layer [0.3, 0.6]
    assert p0.z[1] == pytest.approx(0.45)
    assert p1.z[-1] == pytest.approx(1.85 - offset)  # the block's top: [1.8, 2.1] gets a plane
    assert len(p1) == len(p0) + 1
    result = slice_model(model, params=snapped)
    assert layer_polygons(result.layers[1], 0.05 / 20).area == pytest.approx(400.0, rel=1e-3)
    assert layer_polygons(result.layers[-1], 0.05 / 20).area == pytest.approx(100.0, rel=1e-3)


# -- uniform mode unchanged, writers ---------------------------------------------------------------

def test_uniform_mode_unchanged():
    model = box(h=1.0)
    result = slice_model(model, layer_height=0.1, epsilon=0.05, jobs=1)
    assert result.layer_plan is None
    np.testing.assert_array_equal([layer.z for layer in result.layers], plane_heights(0.0, 1.0, 0.1))
    d = result_to_dict(result)
    assert "layer_plan" not in d and all("thickness" not in layer for layer in d["layers"])


def test_general_slab_kernel_matches_the_uniform_one():
    rng = np.random.default_rng(3)
    pts = rng.uniform(0, 10, (20000, 3))
    planes = plane_heights(0.0, 10.0, 0.1)
    for eps in (0.03, 0.05, 0.12):
        a = slabs(pts, planes, 0.1, eps, 1.0, 9.0)
        b = slabs(pts, planes, 0.1, eps, 1.0, 9.0, uniform=False)
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)


def test_range_max_against_brute_force():
    rng = np.random.default_rng(7)
    n = 300
    lo = rng.integers(0, n, 500)
    hi = np.minimum(lo + rng.integers(0, 40, 500), n - 1)
    val = rng.uniform(0, 1, 500)
    want = np.zeros(n)
    for a, b, v in zip(lo, hi, val):
        want[a : b + 1] = np.maximum(want[a : b + 1], v)
    np.testing.assert_array_equal(_range_max(lo, hi, val, n), want)


def test_mesh_and_cloud_normals():
    # a box as 12 triangles: walls |n_z| = 0, top and bottom flat
    p = np.array([(x, y, z) for z in (0, 3) for y in (0, 4) for x in (0, 5)], float)
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    tri = np.array([[p[a], p[b], p[c]] for a, b, c, d in quads] + [[p[a], p[c], p[d]] for a, b, c, d in quads])
    lo, hi, nz, _ = triangle_quads(tri)
    assert sorted(np.round(nz, 12).tolist()) == [0.0] * 8 + [1.0] * 4
    prof = slope_profile(Model(triangles=tri, source="mesh"), spacing=0.1, step=0.01)
    np.testing.assert_allclose(prof.flats, [0.0, 3.0])
    assert prof.worst.max() == 0.0
    # the same box as a seeded random cloud on its faces
    rng = np.random.default_rng(11)
    pts = []
    for a, b, _, d in quads:
        s, t = rng.uniform(0, 1, (2, 4000))
        pts.append(p[a] + s[:, None] * (p[b] - p[a]) + t[:, None] * (p[d] - p[a]))
    cloud = np.vstack(pts)
    lo, hi, nz = cloud_quads(cloud)
    wall = (cloud[:, 2] > 0.5) & (cloud[:, 2] < 2.5)
    assert np.median(nz[wall]) < 0.05
    prof = slope_profile(Model(points=cloud, source="cloud"), spacing=0.1, step=0.01)
    np.testing.assert_allclose(prof.flats, [0.0, 3.0], atol=1e-9)


def test_parameters_checked():
    with pytest.raises(ParameterError, match="min-layer-height"):
        SliceParams(adaptive=0.02, min_layer_height=0.4, max_layer_height=0.3)
    with pytest.raises(ParameterError, match="adaptive"):
        SliceParams(adaptive=-1)


def box_file(path, half=10.0, h=1.5):
    faces = box_faces(-half, half, -half, half, 0, h)
    path.write_text(f"{len(faces)}\n" + "".join(
        "1 1\n" + "".join(f"{x} {y} {z}\n" for x, y, z in f.control.reshape(-1, 3)) for f in faces))
    return path


def test_slabs_carry_the_plan(tmp_path):
    from pointslice.batch.slabs import SlabJob, slice_by_slabs
    from pointslice.export import write_layers_json

    path = box_file(tmp_path / "box.bpt", half=5.0, h=1.5)
    job = SlabJob(str(path), SliceParams(epsilon=0.05, adaptive=CUSP, chunk_points=2_000, jobs=1))
    result, info = slice_by_slabs(job, 3)
    assert len(info["slabs"]) >= 2
    write_layers_json(result, tmp_path / "slabs.json")
    write_layers_json(slice_model(job.model, params=job.params), tmp_path / "single.json")
    assert (tmp_path / "slabs.json").read_bytes() == (tmp_path / "single.json").read_bytes()
    assert "thickness" in json.loads((tmp_path / "slabs.json").read_text())["layers"][0]


def test_cli_writers_carry_the_heights(tmp_path, capsys):
    path = box_file(tmp_path / "box.bpt")
    out = tmp_path / "out"
    assert main(["slice", str(path), "-o", str(out), "--adaptive", "0.02", "--format", "gcode,3mf",
                 "--jobs", "1"]) == 0
    d = json.loads((out / "layers.json").read_text())
    tops = np.array([layer["top"] for layer in d["layers"]])
    assert d["layer_plan"]["mode"] == "adaptive" and tops[-1] == pytest.approx(1.5)
    # G-code: each ;Z is the last plus ;HEIGHT, and ends at the part's top
    lines = (out / "layers.gcode").read_text().splitlines()
    zs = [float(s[3:]) for s in lines if s.startswith(";Z:")]
    hs = [float(s[8:]) for s in lines if s.startswith(";HEIGHT:")]
    np.testing.assert_allclose(np.diff(zs), hs[1:], atol=2e-4)
    assert zs[-1] == pytest.approx(1.5, abs=1e-4)
    assert set(np.round(zs[1:], 4)) <= set(np.round(tops, 4))
    text = zipfile.ZipFile(out / "layers.3mf").read("3D/3dmodel.model").decode()
    ztop = [float(v) for v in re.findall(r'ztop="([0-9.]+)"', text)]
    np.testing.assert_allclose(ztop, tops, atol=1e-6)
    capsys.readouterr()
    assert main(["slice", str(path), "-o", str(tmp_path / "sl1"), "--adaptive", "0.02", "--format", "sl1"]) == 2
    err = capsys.readouterr().err
    assert "--format sl1" in err and "--adaptive" in err and len(err.strip().splitlines()) == 1


def test_layer_from_a_bin_edge():
    # a layer bottom that rounds onto a bin's top edge (the mesh propeller hit it)
    from pointslice.slicing.adaptive import SlopeProfile, _thickest

    step = 0.05 / 8
    rng = np.random.default_rng(5)
    prof = SlopeProfile(0.1, 20.1, step, rng.uniform(0, 1, 3202), np.zeros(0))
    for k in range(0, 3200, 7):
        for z in (0.1 + k * step, np.nextafter(0.1 + k * step, 0), np.nextafter(0.1 + k * step, 1)):
            t = _thickest(prof, z, CUSP, THIN, THICK)
            assert THIN <= t <= THICK


def test_coarse_bound_covers_the_fine_normals():
    # the teapot's knob turns fast: at a 0.1 mm grid its corners' normals alone missed 10% of the
    # largest |n_z| a 0.025 mm grid finds; the bounded coarse profile must cover it in every bin
    teapot = load_model("teapot")
    knob = Model(teapot.surfaces[20:24], source="knob")
    box = teapot.bbox()
    coarse = slope_profile(knob, 0.1, 0.01, box)
    fine = slope_profile(knob, 0.025, 0.01, box, bound=False)
    assert fine.worst.max() > 0.3
    assert np.all(coarse.worst >= fine.worst - 1e-9)
    unbounded = slope_profile(knob, 0.1, 0.01, box, bound=False)
    assert np.any(unbounded.worst < fine.worst - 0.01)  # what the bound is for


def test_horizontal_tangents_are_not_flats():
    # on a fine grid the quads at a curved surface's horizontal tangents (the teapot's knob top,
    # the lid's rim) have almost no z extent: only faces whose normals are all vertical are flat
    teapot = load_model("teapot")
    lid = Model(teapot.surfaces[16:28], source="lid")
    prof = slope_profile(lid, 0.025, 0.01, teapot.bbox(), bound=False)
    assert len(prof.flats) == 0


def test_figures_draw_the_layer_heights(tmp_path):
    """``figures --adaptive`` adds the thickness-against-z picture; uniform figures do not."""
    from PIL import Image

    out = tmp_path / "fig"
    assert main(["figures", "sphere", "--adaptive", "0.05", "--epsilon", "0.2", "--layers", "3", "-q", "-o", str(out)]) == 0
    with Image.open(out / "layer_heights.png") as im:
        assert im.size[0] > 400 and im.size[1] > 200
    plain = tmp_path / "plain"
    assert main(["figures", "sphere", "--epsilon", "0.2", "--layer-height", "0.5", "--layers", "3", "-q", "-o", str(plain)]) == 0
    assert not (plain / "layer_heights.png").exists()
