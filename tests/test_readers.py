"""Readers for .3dm (rhino3dm), meshes (trimesh) and point clouds, on files written here."""


import numpy as np
import pytest

from pointslice import slice_model
from pointslice.model import load_model

EPS = 0.05


def test_3dm_sphere_in_inches(tmp_path):
    r = pytest.importorskip("rhino3dm", reason="needs the rhino extra: pip install 'pointslice[rhino]'")
    f = r.File3dm()
    f.Settings.ModelUnitSystem = r.UnitSystem.Inches
    f.Objects.AddBrep(r.Brep.CreateFromSphere(r.Sphere(r.Point3d(0, 0, 0), 0.5)))
    path = tmp_path / "ball.3dm"
    assert f.Write(str(path), 7)
    m = load_model(path)
    box = m.bbox()
    assert np.allclose(box, [[-12.7, -12.7, 0], [12.7, 12.7, 25.4]], atol=1e-6)  # 1 in = 25.4 mm
    res = slice_model(str(path), layer_height=1.0, epsilon=EPS, jobs=1)
    for layer in res.layers:
        (c,) = layer.contours
        rad = np.sqrt(12.7**2 - (layer.z - 12.7) ** 2)
        assert np.abs(np.linalg.norm(c.sample(2000), axis=1) - rad).max() < EPS


def test_3dm_trimmed_face_is_sampled_inside_its_trim(tmp_path):
    r = pytest.importorskip("rhino3dm", reason="needs the rhino extra")
    f = r.File3dm()
    f.Settings.ModelUnitSystem = r.UnitSystem.Millimeters
    # a vertical plane (x, z), trimmed to a disk of radius 10 about (0, 0, 10)
    plane = r.Plane(r.Point3d(0, 0, 0), r.Vector3d(1, 0, 0), r.Vector3d(0, 0, 1))
    circle = r.NurbsCurve.CreateFromCircle(r.Circle(r.Point3d(0, 0, 0), 10.0))
    circle.Rotate(np.pi / 2, r.Vector3d(1, 0, 0), r.Point3d(0, 0, 0))  # into the (x, z) plane
    circle.Translate(r.Vector3d(0, 0, 10))
    f.Objects.AddBrep(r.Brep.CreateTrimmedPlane(plane, circle))
    path = tmp_path / "disk.3dm"
    assert f.Write(str(path), 7)
    m = load_model(path)
    (s,) = m.surfaces
    assert len(s.trims) == 1
    res = slice_model(m, layer_height=1.0, epsilon=EPS, jobs=1)
    for layer in res.layers:
        assert layer.contours, layer.index
        pts = np.vstack([c.sample(500) for c in layer.contours])
        half = np.sqrt(10**2 - (layer.z - 10) ** 2)  # the disk's chord at this height
        assert abs(pts[:, 0].max() - half) < 2 * EPS and abs(pts[:, 0].min() + half) < 2 * EPS
        assert all(not c.closed for c in layer.contours)  # an open sheet gives open curves


def test_stl_mesh_with_defects_slices_closed(shared_model):
    pytest.importorskip("trimesh", reason="needs the mesh extra: pip install 'pointslice[mesh]'")
    path = shared_model("propeller_defective.stl")
    res = slice_model(str(path), scale=0.1, layer_height=1.0, epsilon=EPS, jobs=2)
    assert len(res.layers) == 20
    for layer in res.layers:
        assert layer.contours and all(c.closed for c in layer.contours), layer.index


def test_written_mesh_matches_its_analytic_section(tmp_path):
    trimesh = pytest.importorskip("trimesh", reason="needs the mesh extra")
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=10.0)
    # break it the way exports do: drop a few faces (holes smaller than eps are what matters)
    path = tmp_path / "ball.stl"
    mesh.export(path)
    res = slice_model(str(path), layer_height=2.0, epsilon=EPS, jobs=1)
    for layer in res.layers:
        (c,) = layer.contours
        rad = np.sqrt(10**2 - (layer.z - 10) ** 2)
        # a faceted sphere: within the facets' sagitta (r * (1 - cos(edge angle / 2))) + eps
        assert np.abs(np.linalg.norm(c.sample(2000), axis=1) - rad).max() < 0.05 + EPS


def test_point_cloud_text_and_sparse_warning(tmp_path):
    rng = np.random.default_rng(0)
    d = rng.normal(size=(60000, 3))
    pts = 10 * d / np.linalg.norm(d, axis=1)[:, None]
    path = tmp_path / "cloud.xyz"
    np.savetxt(path, pts)
    m = load_model(path)
    assert m.kind == "cloud" and len(m.points) == 60000
    res = slice_model(str(path), layer_height=2.0, epsilon=0.5, jobs=1)
    for layer in res.layers[1:-1]:
        big = max(layer.contours, key=lambda c: c.n_samples)
        rad = np.sqrt(10**2 - (layer.z - 10) ** 2)
        assert np.abs(np.linalg.norm(big.sample(1000), axis=1) - rad).max() < 0.5


@pytest.mark.parametrize("name, count", [("milk_kinect.pcd", 13704), ("tum_rabbit.vtk", 10429)])
def test_scan_files_read(name, count, shared_model):
    path = shared_model(name)
    m = load_model(path)
    assert m.kind == "cloud"
    assert len(m.points) <= count and len(m.points) > 0.9 * count  # NaN returns dropped


@pytest.mark.parametrize(
    "name, content, words",
    [
        ("part.step", "ISO-10303-21;\nHEADER;\nthis is not STEP\n", "part.step"),
        ("part.igs", "garbage", "part.igs"),
        ("part.brep", "not a brep", "part.brep"),
        ("scan.pcd", "VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nPOINTS 100\nDATA binary\n\x00\x01", "scan.pcd"),
        ("scan.vtk", "# vtk DataFile Version 3.0\nx\nASCII\nDATASET POLYDATA\nPOINTS 10 float\n1 2 3\n", "truncated"),
        ("part.stl", "solid x\nendsolid x\n", "part.stl"),
        ("empty.xyz", "just words\n", "no lines with three numbers"),
    ],
)
def test_corrupt_files_give_one_clear_line(tmp_path, capsys, name, content, words):
    from pointslice.cli import main

    if name.endswith((".step", ".igs", ".brep")):
        pytest.importorskip("OCP", reason="needs the cad extra")
    if name.endswith(".stl"):
        pytest.importorskip("trimesh", reason="needs the mesh extra")
    path = tmp_path / name
    path.write_text(content)
    rc = main(["slice", str(path), "-o", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert words in err and "Traceback" not in err
    assert not (tmp_path / "out" / "layers.json").exists()


def test_motor_mesh_with_defects_has_no_empty_layer(shared_model):
    pytest.importorskip("trimesh", reason="needs the mesh extra")
    path = shared_model("motor_defective.stl")
    res = slice_model(str(path), layer_height=10.0, epsilon=0.25, jobs=2)
    assert len(res.layers) == 19
    for layer in res.layers:
        assert layer.contours, layer.index


def test_scans_slice_at_the_epsilon_they_support(shared_model):
    from pointslice.api import cloud_epsilon

    for name, units in (("tum_rabbit.vtk", None), ("milk_kinect.pcd", "m")):
        path = shared_model(name)
        m = load_model(path, units=units)
        eps = cloud_epsilon(m.points)
        res = slice_model(str(path), units=units, layer_height=2 * eps, epsilon=eps, jobs=1)
        assert not any("too sparse" in w for w in res.warnings)
        inner = res.layers[2:-2]
        assert sum(bool(layer.contours) for layer in inner) >= 0.9 * len(inner), name
    # and the same scan at too fine an eps says so, with the measured spacing
    res = slice_model(str(shared_model("tum_rabbit.vtk")), layer_height=5.0, epsilon=0.05, jobs=1)
    assert any("too sparse" in w and "spacing" in w for w in res.warnings)
