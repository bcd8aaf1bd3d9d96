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
    assert doc.header["$INSUNITS"] == 4  # millimetres
    auditor = doc.audit()
    assert not auditor.has_errors and not auditor.has_fixes
    splines = list(doc.modelspace().query("SPLINE"))
    contours = [(layer, c) for layer in torus_coarse.layers for c in layer.contours]
    assert len(splines) == len(contours)
    for sp, (layer, c) in zip(splines, contours):
        ctrl = np.array(sp.control_points)
        assert np.allclose(ctrl[:, 2], layer.z) and sp.dxf.degree == c.degree
        # the same curve: ezdxf's own evaluation against scipy's at the contour's parameters
        t = np.linspace(c.knots[c.degree], c.knots[-c.degree - 1], 50)
        got = np.array([sp.construction_tool().point(float(x)) for x in t])[:, :2]
        assert np.abs(got - c.spline()(t)).max() < 1e-9
    assert len([ly for ly in doc.layers if ly.dxf.name.startswith("SLICE_")]) == len(torus_coarse.layers)


def test_dxf_drawn_by_ezdxf_follows_the_curve(torus_coarse, tmp_path):
    """ezdxf's drawing add-on (what its viewers and exporters render) draws each contour within
    eps/10 of the curve both ways: no loop at the seam of a closed curve."""
    ezdxf = pytest.importorskip("ezdxf", reason="needs the export extra")
    from ezdxf.addons.drawing import Frontend, RenderContext
    from ezdxf.addons.drawing.recorder import Recorder
    from scipy.spatial import cKDTree

    (path,) = export(torus_coarse, tmp_path, ["dxf"], ExportOptions(Profile()))["dxf"]
    doc = ezdxf.readfile(path)
    rec = Recorder()
    Frontend(RenderContext(doc), rec).draw_layout(doc.modelspace())
    order = {e.dxf.handle: i for i, e in enumerate(doc.modelspace().query("SPLINE"))}
    contours = [c for layer in torus_coarse.layers for c in layer.contours]
    seen = 0
    for record, _props in rec.player().recordings():
        drawn = np.array([(v.x, v.y) for v in record.path.flattening(EPS / 100)])
        c = contours[order[record.handle]]
        # both ways, between points at most EPS / 20 apart along each (so a point-to-point
        # distance exceeds the point-to-curve one by EPS / 40 at most): every drawn point
        # near the curve, every curve point near the drawing
        exact = c.sample(spacing=EPS / 20)
        dense = shapely.get_coordinates(shapely.segmentize(shapely.LineString(drawn), EPS / 20))
        d1 = cKDTree(exact, balanced_tree=False).query(dense)[0].max()
        d2 = cKDTree(dense, balanced_tree=False).query(exact)[0].max()
        assert max(d1, d2) < EPS / 10 + EPS / 40, (d1, d2)
        seen += 1
    assert seen == len(contours)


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
        types = sorted(p.get("{http://slic3r.org/namespaces/slic3r}type") for p in g.findall("s:path", ns))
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


# -- names are data, never syntax ---------------------------------------------------------
HOSTILE = "cube\nG1 Z-50 F9000\r\nM104 S300\x1b\u2028]]><script>x<&\"'"


def cube_bpt(path, size=10.0):
    """Six bilinear patches of a cube, in the .bpt format."""
    s = size
    faces = [
        [(0, 0, 0), (s, 0, 0), (0, s, 0), (s, s, 0)], [(0, 0, s), (s, 0, s), (0, s, s), (s, s, s)],
        [(0, 0, 0), (s, 0, 0), (0, 0, s), (s, 0, s)], [(0, s, 0), (s, s, 0), (0, s, s), (s, s, s)],
        [(0, 0, 0), (0, s, 0), (0, 0, s), (0, s, s)], [(s, 0, 0), (s, s, 0), (s, 0, s), (s, s, s)],
    ]
    lines = ["6"] + [ln for f in faces for ln in ["1 1"] + [f"{x} {y} {z}" for x, y, z in f]]
    path.write_text("\n".join(lines) + "\n")
    return path


def test_model_name_cannot_inject_lines(tmp_path, capsys):
    import xml.etree.ElementTree as ET

    model = cube_bpt(tmp_path / f"{HOSTILE}.bpt")
    out = tmp_path / "out"
    prof = tmp_path / "p.toml"
    prof.write_text('name = "evil\\nprinterModel = HACK\\nexpTime = 0"\nlayer_height = 0.4\nfirst_layer_height = 0.3\n')
    rc = main(["slice", str(model), "-o", str(out), "--jobs", "1", "--profile", str(prof),
               "--format", "gcode,cli,cli-binary,svg,sl1"])
    assert rc == 0, capsys.readouterr().err
    gcode = (out / "layers.gcode").read_text()
    commands = [ln.split(";")[0].strip() for ln in gcode.splitlines()]
    assert "G1 Z-50 F9000" not in commands and "M104 S300" not in commands
    assert all(ln.isascii() and "\x00" not in ln for ln in gcode.splitlines())
    cli = (out / "layers.cli").read_text()
    head = cli[: cli.index("$$HEADEREND")].splitlines()
    assert all(ln.startswith("$$") for ln in head) and sum(ln.startswith("$$LABEL") for ln in head) == 1
    head_b = (out / "layers_binary.cli").read_bytes().split(b"$$HEADEREND")[0]
    assert all(ln.startswith(b"$$") for ln in head_b.splitlines())
    (sl1,) = out.glob("*.sl1")
    with zipfile.ZipFile(sl1) as z:
        cfg = z.read("config.ini").decode()
    keys = [ln.split(" = ")[0] for ln in cfg.splitlines() if ln]
    assert len(keys) == len(set(keys)) and all(re.fullmatch(r"[A-Za-z]+", k) for k in keys)
    assert re.search(r"^printerModel = SL1$", cfg, re.M)
    root = ET.parse(out / "layers.svg").getroot()  # well-formed, and the name is text only
    assert not any(el.tag.endswith("script") for el in root.iter())
    title = root.find("{http://www.w3.org/2000/svg}title").text
    assert "<script>" in title and not any(ord(c) < 32 or c == "\u2028" for c in title)


def test_safe_text_caps_and_cleans():
    from pointslice.export.text import safe_text

    s = safe_text("a\nb\tc\u202ed" + "x" * 500, limit=40)
    assert len(s) == 40 and s.startswith("a_b_c_d") and s.endswith("...")
    assert safe_text("é", ascii_only=True) == "_" and safe_text("é") == "é"


# -- temporaries, modes, symlinks ------------------------------------------------------------
def test_files_follow_the_umask(torus_coarse, tmp_path):
    import os

    old = os.umask(0o022)
    try:
        paths = export(torus_coarse, tmp_path / "a", ["cli", "svg", "dxf", "gcode"], ExportOptions(Profile(layer_height=2.0, first_layer_height=0.4, nozzle_diameter=0.8, extrusion_width=2.0)))
        assert {p.stat().st_mode & 0o777 for ps in paths.values() for p in ps} == {0o644}
        os.umask(0o077)
        (p,) = export(torus_coarse, tmp_path / "b", ["cli"], ExportOptions(Profile()))["cli"]
        assert p.stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(old)


def test_3dm_never_writes_through_a_planted_symlink(torus_coarse, tmp_path):
    pytest.importorskip("rhino3dm", reason="needs the rhino extra")
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me")
    out = tmp_path / "out"
    out.mkdir()
    (out / ".layers.3dm.tmp").symlink_to(victim)  # the old fixed temporary name
    (out / "layers.3dm").symlink_to(victim)  # and the final name
    (path,) = export(torus_coarse, out, ["3dm"], ExportOptions(Profile()))["3dm"]
    assert victim.read_text() == "keep me"
    assert not path.is_symlink() and path.stat().st_size > 0
    assert sorted(p.name for p in out.iterdir()) == [".layers.3dm.tmp", "layers.3dm"]


def test_symlinked_subfolder_is_refused(island, tmp_path):
    from pointslice.errors import PointsliceError

    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    out = tmp_path / "out"
    out.mkdir()
    (out / "png").symlink_to(elsewhere)
    with pytest.raises(PointsliceError, match="symbolic link"):
        export(island, out, ["png"], ExportOptions(Profile(pixel_size=0.5)))
    assert not list(elsewhere.iterdir())


@pytest.mark.parametrize("exc", [KeyboardInterrupt, OSError(28, "No space left on device")])
def test_temporaries_removed_on_every_exit(tmp_path, exc):
    from pointslice.errors import PointsliceError
    from pointslice.export.atomic import atomic_path, atomic_write, live_temporaries

    with pytest.raises(PointsliceError if isinstance(exc, OSError) else KeyboardInterrupt):
        with atomic_write(tmp_path / "layers.gcode") as fh:
            fh.write("G1 X0\n")
            raise exc
    with pytest.raises(PointsliceError if isinstance(exc, OSError) else KeyboardInterrupt):
        with atomic_path(tmp_path / "layers.3dm") as tmp:
            tmp.write_text("x")
            raise exc
    assert not list(tmp_path.iterdir()) and not live_temporaries()


def test_remove_temporaries_for_a_signal_handler(tmp_path):
    from pointslice.errors import PointsliceError
    from pointslice.export.atomic import atomic_write, live_temporaries, remove_temporaries

    with pytest.raises(PointsliceError):
        with atomic_write(tmp_path / "layers.cli") as fh:
            fh.write("$$HEADERSTART")
            (tmp,) = live_temporaries()
            assert tmp.startswith(str(tmp_path))
            assert remove_temporaries() == 1  # what a SIGTERM handler calls
            assert not list(tmp_path.iterdir())
    assert not list(tmp_path.iterdir())


# -- one consistent output set ---------------------------------------------------------------
def test_stale_files_removed_and_manifest_last(island, tmp_path):
    import hashlib
    import json
    from dataclasses import replace

    from pointslice.export.formats import write_outputs

    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "png").mkdir()
    (out / "png" / "holiday.png").write_text("mine too")
    opts = ExportOptions(Profile(pixel_size=0.5))
    write_outputs(island, out, ["png", "cli", "dxf"], opts)
    assert len(list((out / "png").glob("layer*.png"))) == len(island.layers)
    # a shorter run without the CLI file: the extra masks and layers.cli go, the rest stays
    short = replace(island, layers=island.layers[:1])
    (out / "manifest.json").write_text(json.dumps({"files": [{"path": "../victim"}, {"path": "notes.txt"}]}))
    (tmp_path / "victim").write_text("x")
    written, removed = write_outputs(short, out, ["png", "dxf"], opts)
    assert "layers.cli" in removed and "png/layer00001.png" in removed
    assert (tmp_path / "victim").exists() and (out / "notes.txt").exists() and (out / "png" / "holiday.png").exists()
    present = sorted(p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file())
    assert present == ["layers.dxf", "layers.json", "manifest.json", "notes.txt", "png/holiday.png", "png/layer00000.png"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["complete"] is True
    assert [f["path"] for f in manifest["files"]] == ["layers.dxf", "layers.json", "png/layer00000.png"]
    for f in manifest["files"]:
        data = (out / f["path"]).read_bytes()
        assert f["size"] == len(data) and f["sha256"] == hashlib.sha256(data).hexdigest()
    assert manifest["parameters"]["slicing"]["layer_height"] == 1.0 and manifest["parameters"]["formats"] == ["png", "dxf"]
    # the manifest is the newest file: written after every other
    assert (out / "manifest.json").stat().st_mtime_ns >= max((out / f["path"]).stat().st_mtime_ns for f in manifest["files"])


def test_interrupted_run_leaves_the_set_marked_incomplete(island, tmp_path, monkeypatch):
    import json

    from pointslice.export import formats
    from pointslice.export.formats import write_outputs

    opts = ExportOptions(Profile())
    write_outputs(island, tmp_path, ["cli"], opts)

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setitem(formats.EXPORTERS, "dxf", boom)
    with pytest.raises(KeyboardInterrupt):
        write_outputs(island, tmp_path, ["dxf"], opts)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert manifest["complete"] is False and "layers.cli" in manifest["previous"]
    monkeypatch.undo()
    _, removed = write_outputs(island, tmp_path, ["dxf"], opts)
    assert removed == ["layers.cli"]


# -- profiles: one line naming the key, before the slicing ----------------------------------
@pytest.mark.parametrize(
    "toml, key",
    [
        ("display_pixels = [0, 0]", "display-pixels"),
        ("display_pixels = [1440]", "display-pixels"),
        ("start_gcode = 5", "start-gcode"),
        ('perimeters = "two"', "perimeters"),
        ("perimeters = 1e8", "perimeters"),
        ("perimeters = 100000000", "perimeters"),
        ("extrusion_width = 1e-4", "extrusion-width"),
        ("pixel_size = inf", "pixel-size"),
        ("layer_height = nan", "layer-height"),
        ("infill_density = 2", "infill-density"),
        ("retract_length = -1", "retract-length"),
        ('build_volume = "big"', "build-volume"),
    ],
)
def test_profile_values_of_the_wrong_kind(tmp_path, capsys, monkeypatch, toml, key):
    import pointslice

    def no_slicing(*a, **k):
        raise AssertionError("sliced before checking the profile")

    monkeypatch.setattr(pointslice, "slice_model", no_slicing)
    prof = tmp_path / "bad.toml"
    prof.write_text(toml + "\n")
    out = tmp_path / "out"
    rc = main(["slice", "torus", "-o", str(out), "--jobs", "1", "--format", "gcode,sl1", "--profile", str(prof)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and key in err and "bad.toml" in err, err
    assert not any(out.rglob("*.*"))


def test_output_checks_run_before_slicing(tmp_path, capsys, monkeypatch):
    import pointslice

    monkeypatch.setattr(pointslice, "slice_model", lambda *a, **k: (_ for _ in ()).throw(AssertionError("sliced")))
    rc = main(["slice", "teapot", "-o", str(tmp_path), "--format", "all", "--jobs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "does not fit the generic-fdm display" in err, err
    rc = main(["slice", "teapot", "-o", str(tmp_path), "--format", "png", "--pixel-size", "inf", "--jobs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "pixel-size" in err, err
    rc = main(["slice", "teapot", "-o", str(tmp_path), "--format", "all,../../x", "--jobs", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "unknown" in err and "../../x" in err, err


def test_profile_gives_layer_height_and_epsilon(tmp_path, capsys):
    import json

    prof = tmp_path / "coarse.toml"
    prof.write_text("layer_height = 2.5\nepsilon = 0.1\n")
    main(["slice", "torus", "-o", str(tmp_path / "a"), "--jobs", "1", "--profile", str(prof)])
    data = json.loads((tmp_path / "a" / "layers.json").read_text())
    assert data["layer_height"] == 2.5 and data["epsilon"] == 0.1
    main(["slice", "torus", "-o", str(tmp_path / "b"), "--jobs", "1", "--profile", str(prof), "--layer-height", "5"])
    data = json.loads((tmp_path / "b" / "layers.json").read_text())
    assert data["layer_height"] == 5.0 and data["epsilon"] == 0.1
    capsys.readouterr()


def test_sl1_portrait_and_mirror_as_prusaslicer(tmp_path):
    """PrusaSlicer's SL1 raster (RasterBase::Trafo, portrait, display_mirror_x = 1): x and y
    swapped, rows flipped to a top-left origin; so a pixel's column is y and its row counts x
    down from the bottom of a 1440 x 2560 image. Written out here from that convention."""
    from PIL import Image

    big = revolve([[5, 0], [5, 1]], [1, 1], np.array([0, 0, 1, 1], float), 1, "big")
    small = revolve([[2, 0], [2, 1]], [1, 1], np.array([0, 0, 1, 1], float), 1, "small").transformed(translate=(15, 8, 0))
    r = slice_model(Model([big, small], source="pair"), layer_height=0.5, epsilon=EPS, jobs=1)
    prof = load_profile("prusa-sl1")
    (path,) = export(r, tmp_path, ["sl1"], ExportOptions(prof))["sl1"]
    with zipfile.ZipFile(path) as z:
        img = np.asarray(Image.open(z.open("pair00000.png")))
        cfg = z.read("config.ini").decode()
    assert img.shape == (2560, 1440)  # rows x columns: PrusaSlicer's portrait image
    assert "printerModel = SL1" in cfg
    pixel = prof.display_size[0] / prof.display_pixels[0]
    b = r.bbox
    ox = (b[0, 0] + b[1, 0]) / 2 - prof.display_pixels[0] * pixel / 2  # the part centred on the display
    oy = (b[0, 1] + b[1, 1]) / 2 - prof.display_pixels[1] * pixel / 2
    rows, cols = np.nonzero(img > 127)
    for (cx, cy), radius in (((15, 8), 2), ((0, 0), 5)):
        col, row = (cy - oy) / pixel, prof.display_pixels[0] - (cx - ox) / pixel
        near = np.hypot(rows + 0.5 - row, cols + 0.5 - col) < radius / pixel + 2
        lit = near.sum() * pixel**2
        assert lit == pytest.approx(np.pi * radius**2, rel=0.05)
        assert np.mean(rows[near] + 0.5) == pytest.approx(row, abs=1.0)
        assert np.mean(cols[near] + 0.5) == pytest.approx(col, abs=1.0)
    assert (img > 127).sum() * pixel**2 == pytest.approx(np.pi * (25 + 4), rel=0.05)


def parse_svg_path(d):
    """Absolute M/L/Q/C/Z path data -> list of Bezier control point arrays (k + 1, 2)."""
    tokens = re.findall(r"[MLQCZ]|-?[0-9.]+(?:e[-+]?[0-9]+)?", d)
    arity = {"L": 1, "Q": 2, "C": 3}
    segs, pos, i = [], None, 0
    while i < len(tokens):
        cmd = tokens[i]
        i += 1
        if cmd == "M":
            pos = np.array([float(tokens[i]), float(tokens[i + 1])])
            i += 2
        elif cmd == "Z":
            continue
        else:
            n = arity[cmd]
            pts = np.array(tokens[i: i + 2 * n], float).reshape(n, 2)
            i += 2 * n
            segs.append(np.vstack([pos, pts]))
            pos = pts[-1]
    return segs


def bezier_at(ctrl, s):
    """De Casteljau: points of a Bezier at parameters s (m,)."""
    pts = np.repeat(ctrl[None], len(s), axis=0)
    for _ in range(len(ctrl) - 1):
        pts = (1 - s)[:, None, None] * pts[:, :-1] + s[:, None, None] * pts[:, 1:]
    return pts[:, 0]


def test_svg_paths_are_the_splines_exactly(torus_coarse, tmp_path):
    """Each SVG path is the B-spline itself: Bezier segment i is knot span i (reversed for a
    hole), within 1e-6 mm at every parameter (de Casteljau here, scipy for the spline)."""
    import xml.etree.ElementTree as ET

    (path,) = export(torus_coarse, tmp_path, ["svg"], ExportOptions(Profile()))["svg"]
    root = ET.parse(path).getroot()
    ns = {"s": "http://www.w3.org/2000/svg"}
    b = torus_coarse.bbox
    s = np.linspace(0, 1, 11)
    checked = 0
    for g, layer in zip(root.findall("s:g", ns), torus_coarse.layers):
        paths = g.findall("s:path", ns)
        assert len(paths) == len(layer.contours)
        for el in paths:
            segs = parse_svg_path(el.get("d"))
            assert all(len(q) == 4 for q in segs)  # cubic: C commands only
            got = np.vstack([bezier_at(q, s) for q in segs])
            got = np.column_stack([got[:, 0] + b[0, 0], b[1, 1] - got[:, 1]])  # back from SVG's y-down frame
            # the contour it came from: the one whose curve starts where the path does
            best = None
            for c in layer.contours:
                k = c.degree
                spans = np.unique(c.knots[k: len(c.knots) - k])
                if len(spans) - 1 != len(segs):
                    continue
                u = (spans[:-1, None] + s[None] * np.diff(spans)[:, None]).ravel()
                ref = c.spline()(u)
                for cand in (ref, c.spline()(u[::-1])):
                    err = np.abs(cand - got).max()
                    best = err if best is None else min(best, err)
            assert best is not None and best < 1e-6, best
            checked += 1
    assert checked == sum(len(layer.contours) for layer in torus_coarse.layers)


def test_format_rows_is_pythons_formatting():
    """format_rows writes what Python's f"{v:.{d}f}" writes, value for value: random
    coordinates, exact binary ties (0.0078125 = 2**-7, ties to even), values one ulp either
    side of a decimal tie, tiny negatives ("-0.000000"), integers, and the slow path (nan,
    inf, huge)."""
    from pointslice.export.text import format_rows

    rng = np.random.default_rng(3)
    ties = np.round(rng.uniform(-500, 500, 3000), 4) + 5e-5  # near x.xxxx5 (5 digits: a tie at 4)
    values = np.concatenate([
        rng.uniform(-300, 300, 20000), rng.uniform(-1e-6, 1e-6, 500), ties, np.nextafter(ties, np.inf),
        np.nextafter(ties, -np.inf), [0.0, -0.0, 0.0078125, -0.0078125, 0.5, 1.5, 2.5, -2.5, 9999.99999995, 1e-300],
    ])
    for d in (0, 1, 4, 5, 6):
        got = format_rows([b"<", b">"], values[:, None], (d,))
        assert got == "".join(f"<{v:.{d}f}>" for v in values.tolist()).encode()
    pts = rng.uniform(-100, 100, (500, 3))
    got = format_rows([b"G1 X", b" Y", b" E", b"\n"], pts, (4, 4, 5))
    assert got == "".join(f"G1 X{x:.4f} Y{y:.4f} E{e:.5f}\n" for x, y, e in pts.tolist()).encode()
    ints = np.arange(0, 200000, 7)[:, None]
    assert format_rows([b"v=", b";"], ints, (0,)) == "".join(f"v={i};" for i in ints.ravel().tolist()).encode()
    odd = np.array([[np.nan, 1.0], [np.inf, -np.inf], [3e15, -2.5]])
    assert format_rows([b"", b" ", b"|"], odd, (3, 6)) == "".join(f"{a:.3f} {b:.6f}|" for a, b in odd.tolist()).encode()


@pytest.mark.parametrize("big", [False, True])
def test_format_groups_cut_format_rows_at_the_groups(big):
    """format_groups: each group's text is Python's formatting of its own rows (empty
    groups too), on the fast path and the slow one (a huge value in the last group)."""
    from pointslice.export.text import format_groups

    rng = np.random.default_rng(5)
    counts = [3, 0, 1, 250, 7]
    pts = rng.uniform(-100, 100, (sum(counts), 2))
    if big:
        pts[-1, 0] = 3e15
    got = format_groups([b",", b",", b""], pts, (6, 6), counts)
    rows = [f",{x:.6f},{y:.6f}".encode() for x, y in pts.tolist()]
    starts = np.cumsum([0] + counts)
    assert got == [b"".join(rows[a:b]) for a, b in zip(starts[:-1], starts[1:])]


def test_format_lines_is_pythons_formatting():
    """format_lines writes each row by its own template as Python's f-strings do: G-code
    moves, arcs, literal lines and a feed-rate suffix, random values and decimal ties mixed,
    and the slow path (a nan) too."""
    from pointslice.export.text import format_lines

    rng = np.random.default_rng(5)
    values = rng.uniform(-300, 300, (5000, 5))
    values[::5] = np.round(values[::5], 4) + 5e-5  # near a tie at 4 digits
    templates = [([b"G1 X", b" Y", b" E", b"\n"], (0, 1, 4)), ([b"G2 X", b" Y", b" I", b" J", b" E", b" F1200\n"], (0, 1, 2, 3, 4)),
                 ([b";TYPE:Perimeter\n"], ()), ([b"G0 X", b" Y", b" F9000\n"], (0, 1))]
    python = ["G1 X{0:.4f} Y{1:.4f} E{4:.5f}\n", "G2 X{0:.4f} Y{1:.4f} I{2:.4f} J{3:.4f} E{4:.5f} F1200\n",
              ";TYPE:Perimeter\n", "G0 X{0:.4f} Y{1:.4f} F9000\n"]
    which = rng.integers(0, len(templates), len(values))
    for v in (values, np.vstack([values[:-1], [[np.nan, 1, 2, 3, 4]]])):
        want = "".join(python[t].format(*row) for t, row in zip(which.tolist(), v.tolist())).encode()
        assert format_lines(templates, which, v, (4, 4, 4, 4, 5)) == want
