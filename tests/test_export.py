"""Exporters, each read back by an independent reader (a parser written from the spec, ezdxf,
Pillow, zipfile, a G-code parser here), on shapes with a known answer."""

import re
import struct
import zipfile

import numpy as np
import pytest
import shapely

from pointslice import Model, slice_model
from pointslice.cli import main
from pointslice.export.formats import ExportOptions, export
from pointslice.export.profiles import Profile, load_profile
from pointslice.export.regions import layer_polygons, layer_rings
from pointslice.model import revolve

EPS = 0.05


def tubes(*radii, height=3.0):
    lin = np.array([0, 0, 1, 1], float)
    return Model([revolve([[r, 0], [r, height]], [1, 1], lin, 1, f"r{r}") for r in radii], source="tubes")


@pytest.fixture(scope="module")
def island():
    """Rings of radius 20 (outer), 15 (hole) and 5 (an island inside the hole)."""
    return slice_model(tubes(20, 15, 5), layer_height=1.0, epsilon=EPS, jobs=1)


@pytest.fixture(scope="module")
def torus_coarse():
    return slice_model("torus", layer_height=2.0, epsilon=EPS, jobs=2)


def test_regions_nest_islands(island):
    for layer in island.layers:
        rings = sorted(layer_rings(layer, EPS / 20), key=lambda r: -np.abs(r.points).max())
        assert [r.role for r in rings] == ["outer", "hole", "outer"]
        areas = [0.5 * np.sum(r.points[:, 0] * np.roll(r.points[:, 1], -1) - np.roll(r.points[:, 0], -1) * r.points[:, 1]) for r in rings]
        assert areas[0] > 0 and areas[1] < 0 and areas[2] > 0  # outer CCW, hole CW, island CCW
        poly = layer_polygons(layer, EPS / 20)
        assert abs(poly.area - np.pi * (20**2 - 15**2 + 5**2)) < 2 * np.pi * 40 * EPS


# -- CLI, parsed from the spec (not with the writer's code) ---------------------------------
def parse_cli_ascii(text):
    head, _, geom = text.partition("$$HEADEREND")
    assert "$$ASCII" in head and "$$VERSION/200" in head
    units = float(re.search(r"\$\$UNITS/([0-9.eE+-]+)", head).group(1))
    layers = []
    for line in geom.splitlines():
        if line.startswith("$$LAYER/"):
            layers.append((float(line[8:]) * units, []))
        elif line.startswith("$$POLYLINE/"):
            vals = line[11:].split(",")
            _pid, direction, n = int(vals[0]), int(vals[1]), int(vals[2])
            xy = np.array(vals[3:], float).reshape(n, 2) * units
            layers[-1][1].append((direction, xy))
    nlayers = int(re.search(r"\$\$LAYERS/(\d+)", head).group(1))
    return nlayers, layers


def parse_cli_binary(data):
    end = data.index(b"$$HEADEREND") + len(b"$$HEADEREND")
    pos, layers = end, []
    while pos < len(data):
        (ci,) = struct.unpack_from("<H", data, pos)
        pos += 2
        if ci == 127:
            (z,) = struct.unpack_from("<f", data, pos)
            pos += 4
            layers.append((z, []))
        elif ci == 130:
            _pid, direction, n = struct.unpack_from("<iii", data, pos)
            pos += 12
            xy = np.frombuffer(data, "<f4", 2 * n, pos).reshape(n, 2).astype(float)
            pos += 8 * n
            layers[-1][1].append((direction, xy))
        else:
            raise AssertionError(f"unexpected command {ci}")
    return layers


def polygon_area(xy):
    return 0.5 * np.sum(xy[:-1, 0] * xy[1:, 1] - xy[1:, 0] * xy[:-1, 1])


@pytest.mark.parametrize("fmt", ["cli", "cli-binary"])
def test_cli_round_trip(torus_coarse, tmp_path, fmt):
    (path,) = export(torus_coarse, tmp_path, [fmt], ExportOptions(Profile()))[fmt]
    if fmt == "cli":
        n, layers = parse_cli_ascii(path.read_text())
        assert n == len(torus_coarse.layers)
    else:
        layers = parse_cli_binary(path.read_bytes())
    assert len(layers) == len(torus_coarse.layers)
    for (z, polys), layer in zip(layers, torus_coarse.layers):
        assert abs(z - layer.z) < 1e-5
        region = layer_polygons(layer, EPS / 20)
        perimeter = region.length
        area = sum(polygon_area(xy) for _, xy in polys)  # CCW outers add, CW holes subtract
        assert abs(area - region.area) < EPS * perimeter
        dirs = sorted(d for d, _ in polys)
        assert dirs == [0, 1]  # through the torus's hole: one hole (CW, 0) and one outer (CCW, 1)
        for d, xy in polys:
            assert np.allclose(xy[0], xy[-1], atol=1e-4)  # closed polylines repeat the first point
            assert (polygon_area(xy) > 0) == (d == 1)


def test_dxf_splines_read_back_by_ezdxf(torus_coarse, tmp_path):
    ezdxf = pytest.importorskip("ezdxf", reason="needs the export extra")
    (path,) = export(torus_coarse, tmp_path, ["dxf"], ExportOptions(Profile()))["dxf"]
    doc = ezdxf.readfile(path)
    splines = list(doc.modelspace().query("SPLINE"))
    contours = [(layer, c) for layer in torus_coarse.layers for c in layer.contours]
    assert len(splines) == len(contours)
    for sp, (layer, c) in zip(splines, contours):
        ctrl = np.array(sp.control_points)
        assert np.allclose(ctrl[:, :2], c.control_points) and np.allclose(ctrl[:, 2], layer.z)
        assert np.allclose(sp.knots, c.knots) and sp.dxf.degree == c.degree
        assert sp.closed == c.closed
    assert len([ly for ly in doc.layers if ly.dxf.name.startswith("SLICE_")]) == len(torus_coarse.layers)


def test_png_mask_area(island, tmp_path):
    from PIL import Image

    prof = Profile(pixel_size=0.1)
    paths = export(island, tmp_path, ["png"], ExportOptions(prof))["png"]
    assert len(paths) == len(island.layers)
    for path, layer in zip(paths, island.layers):
        img = np.asarray(Image.open(path))
        lit = (img > 127).sum() * 0.1**2
        region = layer_polygons(layer, EPS / 20)
        assert abs(lit - region.area) < 0.1 * region.length  # one pixel row per unit perimeter
        # the island is lit and the hole between it and the ring is dark (even-odd)
        h, w = img.shape
        cy, cx = h // 2, w // 2
        assert img[cy, cx] == 255 and img[cy, cx + int(10 / 0.1)] == 0 and img[cy, cx + int(17.5 / 0.1)] == 255


def test_sl1_archive(island, tmp_path):
    prof = load_profile("prusa-sl1")
    prof = Profile(**{**prof.__dict__, "display_size": (120.96, 68.04)})
    (path,) = export(island, tmp_path, ["sl1"], ExportOptions(prof))["sl1"]
    with zipfile.ZipFile(path) as z:
        names = set(z.namelist())
        cfg = z.read("config.ini").decode()
        ini = z.read("prusaslicer.ini").decode()
    job = re.search(r"jobDir = (\S+)", cfg).group(1)
    assert {f"{job}{k:05d}.png" for k in range(len(island.layers))} <= names
    assert any(n.startswith("thumbnail/") for n in names)
    for key in ("jobDir", "layerHeight", "expTime", "expTimeFirst", "numFade", "numSlow", "numFast", "printTime", "usedMaterial"):
        assert re.search(rf"^{key} = ", cfg, re.M), key
    for key in ("display_pixels_x", "display_pixels_y", "display_width", "display_height"):
        assert re.search(rf"^{key} = ", ini, re.M), key


def parse_gcode(text):
    """Layers of extruding moves: {z: [(type, x0, y0, x1, y1)]}, from G0/G1 and ;TYPE comments."""
    layers, z, kind, x, y = {}, None, None, 0.0, 0.0
    for line in text.splitlines():
        if line.startswith(";Z:"):
            z = float(line[3:])
            layers[z] = []
        elif line.startswith(";TYPE:"):
            kind = line[6:]
        elif line.startswith(("G0", "G1")):
            words = dict((w[0], float(w[1:])) for w in line.split(";")[0].split()[1:])
            nx, ny = words.get("X", x), words.get("Y", y)
            if "E" in words and words["E"] > 0 and z is not None:
                layers[z].append((kind, x, y, nx, ny))
            x, y = nx, ny
    return layers


def test_gcode_perimeters_and_infill(island, tmp_path):
    # 1 mm slices: a 1.2 mm bead from a 0.8 mm nozzle, and a first layer as thick as the others
    prof = Profile(nozzle_diameter=0.8, extrusion_width=1.2, first_layer_height=1.0, perimeters=2,
                   infill_density=0.3, bottom_solid_layers=0, top_solid_layers=0)
    (path,) = export(island, tmp_path, ["gcode"], ExportOptions(prof))["gcode"]
    text = path.read_text()
    assert ";LAYER_CHANGE" in text and ";TYPE:External perimeter" in text
    layers = parse_gcode(text)
    assert len(layers) == len(island.layers)
    # the part's box centre moves to the bed centre
    b = island.bbox
    shift = np.array(prof.bed_centre) - (b[0, :2] + b[1, :2]) / 2
    for (z, moves), layer in zip(layers.items(), island.layers):
        assert abs(z - (layer.z + 0.5)) < 1e-4  # the nozzle at the top of the slice's slab
        region = shapely.affinity.translate(layer_polygons(layer, EPS / 20), *shift)
        inset = region.buffer(-1.2 / 2)
        ext = np.array([(m[3], m[4]) for m in moves if m[0] == "External perimeter"])
        d = shapely.distance(inset.boundary, shapely.points(ext))
        assert d.max() < 3 * EPS / 10  # the outer wall runs along the contour inset by half a width
        ends = shapely.points(np.array([(m[3], m[4]) for m in moves]))
        assert shapely.contains(region.buffer(1e-6), ends).all()  # no extrusion outside the layer
        assert any(m[0] == "Internal infill" for m in moves)


def test_3dm_curves(torus_coarse, tmp_path):
    r = pytest.importorskip("rhino3dm", reason="needs the rhino extra")
    (path,) = export(torus_coarse, tmp_path, ["3dm"], ExportOptions(Profile()))["3dm"]
    f = r.File3dm.Read(str(path))
    curves = [o.Geometry for o in f.Objects]
    contours = [(layer, c) for layer in torus_coarse.layers for c in layer.contours]
    assert len(curves) == len(contours)
    for cv, (layer, c) in zip(curves, contours):
        t = np.linspace(c.knots[c.degree], c.knots[-c.degree - 1], 7)
        ref = c.spline()(t)
        got = np.array([[p.X, p.Y, p.Z] for p in (cv.PointAt(float(x)) for x in t)])
        assert np.allclose(got[:, :2], ref, atol=1e-6) and np.allclose(got[:, 2], layer.z)


def test_svg_stack(torus_coarse, tmp_path):
    import xml.etree.ElementTree as ET

    paths = export(torus_coarse, tmp_path, ["svg"], ExportOptions(Profile(), per_layer_svg=True))["svg"]
    assert len(paths) == 1 + len(torus_coarse.layers)
    root = ET.parse(paths[0]).getroot()
    ns = {"s": "http://www.w3.org/2000/svg", "slic3r": "http://slic3r.org/namespaces/slic3r"}
    groups = root.findall("s:g", ns)
    assert len(groups) == len(torus_coarse.layers)
    for g, layer in zip(groups, torus_coarse.layers):
        assert abs(float(g.get("{http://slic3r.org/namespaces/slic3r}z")) - layer.z) < 1e-5
        types = sorted(p.get("{http://slic3r.org/namespaces/slic3r}type") for p in g.findall("s:polygon", ns))
        assert types == ["contour", "hole"]


@pytest.mark.parametrize(
    "args, words",
    [
        (["--format", "cli,stlx"], "valid: json, cli"),
        (["--format", "png", "--pixel-size", "0"], "pixel-size must be positive"),
        (["--format", "gcode", "--extrusion-width", "-1"], "extrusion-width must be positive"),
        (["--format", "sl1", "--profile", "prusa-sl1"], "does not fit"),
        (["--format", "gcode", "--profile", "nope"], "neither a file nor a built-in"),
    ],
)
def test_export_errors_write_nothing(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    rc = main(["slice", "torus", "--layer-height", "5", "-o", str(out), "--jobs", "1"] + args)
    err = capsys.readouterr().err
    assert rc == 2 and words in err, err
    assert not any(out.rglob("*.*")), list(out.rglob("*"))


def test_gcode_build_volume_says_by_how_much(tmp_path, capsys):
    prof = tmp_path / "tiny.toml"
    prof.write_text('build_volume = [50.0, 50.0, 50.0]\nextrusion_width = 0.4\n')
    rc = main(["slice", "torus", "--layer-height", "5", "-o", str(tmp_path / "o"), "--format", "gcode", "--profile", str(prof), "--jobs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "exceeds" in err and "by 30.0 x 30.0 x 0.0 mm" in err
