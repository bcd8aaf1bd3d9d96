"""Anti-aliased masks: each pixel's grey level is the covered fraction of it, against shapely's
exact intersection areas."""

import numpy as np
import pytest
import shapely

from pointslice import slice_model
from pointslice.export.common import rings
from pointslice.export.formats import ExportOptions, export
from pointslice.export.profiles import Profile
from pointslice.export.raster import coverage_mask
from pointslice.export.regions import layer_polygons

EPS = 0.05


def pixel_areas(region, pixel, origin, shape, rows, cols):
    """Shapely's area of region within pixels (rows, cols); row 0 is the top of the image."""
    x0 = origin[0] + cols * pixel
    y0 = origin[1] + (shape[0] - 1 - rows) * pixel
    boxes = shapely.box(x0, y0, x0 + pixel, y0 + pixel)
    return shapely.area(shapely.intersection(boxes, region))


def check_mask(mask, region, pixel, origin, seed):
    assert mask.sum(dtype=float) / 255 * pixel**2 == pytest.approx(region.area, rel=1e-3)
    rng = np.random.default_rng(seed)
    # random pixels near the boundary, where the grey levels are, and anywhere
    edge = np.argwhere((mask > 0) & (mask < 255))
    assert len(edge) > 0
    pick = np.vstack([edge[rng.integers(0, len(edge), 300)],
                      np.c_[rng.integers(0, mask.shape[0], 100), rng.integers(0, mask.shape[1], 100)]])
    want = 255 * pixel_areas(region, pixel, origin, mask.shape, pick[:, 0], pick[:, 1]) / pixel**2
    assert np.abs(mask[pick[:, 0], pick[:, 1]] - want).max() <= 1.0


def test_coverage_of_a_polygon_with_a_hole():
    th = np.linspace(0, 2 * np.pi, 157, endpoint=False)
    outer = np.c_[5 * np.cos(th) + 0.13, 3 * np.sin(th) - 0.2]  # CCW
    hole = np.c_[1.5 * np.cos(th) + 1, 1.2 * np.sin(th)][::-1]  # CW
    square = np.array([[-4.3, 1.7], [-3.1, 1.7], [-3.1, 2.9], [-4.3, 2.9]])  # CCW, straddles the rim
    region = shapely.union(shapely.Polygon(outer, [hole]), shapely.Polygon(square))
    pixel, origin, shape = 0.3, np.array([-6.05, -4.1]), (32, 42)
    # the overlapping square would count twice: give the union's own rings, outer CCW, hole CW
    region = shapely.geometry.polygon.orient(region, 1.0)
    rings = [np.asarray(region.exterior.coords)[:-1]] + [np.asarray(i.coords)[:-1] for i in region.interiors]
    mask = coverage_mask(rings, pixel, origin, shape)
    check_mask(mask, region, pixel, origin, seed=1)
    assert mask[0, 0] == 0 and mask[16, 21] == 0 and mask[16, 7] == 255  # exterior and hole dark, interior full


def test_coverage_of_a_ring_cut_by_the_image_edge():
    """A ring partly outside the image: the visible part's coverage is still exact."""
    th = np.linspace(0, 2 * np.pi, 90, endpoint=False)
    ring = np.c_[4 * np.cos(th), 4 * np.sin(th)]
    pixel, origin, shape = 0.25, np.array([-2.0, -5.0]), (24, 30)
    mask = coverage_mask([ring], pixel, origin, shape)
    view = shapely.box(origin[0], origin[1], origin[0] + shape[1] * pixel, origin[1] + shape[0] * pixel)
    check_mask(mask, shapely.intersection(shapely.Polygon(ring), view), pixel, origin, seed=2)


@pytest.mark.parametrize("model", ["torus", "sphere"])
def test_png_masks_are_covered_fractions(model, tmp_path):
    from PIL import Image

    r = slice_model(model, layer_height=4.0, epsilon=EPS, jobs=1)
    pixel = 0.2
    paths = export(r, tmp_path, ["png"], ExportOptions(Profile(pixel_size=pixel)))["png"]
    b, pad = r.bbox, 2 * pixel  # write_png's frame: the bbox padded by two pixels
    origin = (b[0, 0] - pad, b[0, 1] - pad)
    picked = [k for k in range(len(r.layers)) if layer_polygons(r.layers[k], EPS / 20).area > 1.0][::2][:3]
    assert picked
    for k in picked:
        mask = np.asarray(Image.open(paths[k]))
        # against the polygons of the rings the PNG drew (within eps / 20 of the curves both
        # ways, tests/test_arcs.py): against other samples of the curve a chord's sagitta
        # moves an edge pixel by a few of 255 levels (3.9 on the torus), more than the
        # rasteriser's own error that this checks
        region = layer_polygons(r.layers[k], EPS / 20, rings=rings(r, r.layers[k]))
        check_mask(mask, region, pixel, origin, seed=k)


def test_sl1_masks_are_grey_and_material_exact(tmp_path):
    """The SL1 masks carry the same coverage: grey edge pixels, and usedMaterial (the lit
    volume) matches the regions' shapely areas x layer height to 0.1%."""
    import re
    import zipfile

    from PIL import Image

    from pointslice.export.profiles import load_profile

    r = slice_model("sphere", layer_height=4.0, epsilon=EPS, jobs=1)
    (path,) = export(r, tmp_path, ["sl1"], ExportOptions(load_profile("prusa-sl1")))["sl1"]
    with zipfile.ZipFile(path) as z:
        cfg = z.read("config.ini").decode()
        pngs = sorted(n for n in z.namelist() if n.endswith(".png") and not n.startswith("thumbnail/"))
        grey = [np.asarray(Image.open(z.open(n))) for n in pngs]
    assert len(grey) == len(r.layers)
    assert all(((g > 0) & (g < 255)).any() for g in grey if g.any())
    want = sum(layer_polygons(L, EPS / 20).area for L in r.layers) * 4.0 / 1000
    used = float(re.search(r"usedMaterial = (\S+)", cfg).group(1))
    assert used == pytest.approx(want, rel=1e-3)


def test_binary_masks_on_request(tmp_path):
    """antialias = false in a profile: masks only 0 or 255, lit where the pixel's centre is inside
    (to a pixel at the edge)."""
    from PIL import Image

    from pointslice.cli import main

    prof = tmp_path / "binary.toml"
    prof.write_text("name = 'binary'\npixel_size = 0.2\nantialias = false\n")
    main(["slice", "sphere", "-o", str(tmp_path / "out"), "--jobs", "1", "--layer-height", "4",
          "--format", "png", "--profile", str(prof)])
    r = slice_model("sphere", layer_height=4.0, epsilon=EPS, jobs=1)
    b, pixel = r.bbox, 0.2
    origin = (b[0, 0] - 2 * pixel, b[0, 1] - 2 * pixel)
    for k, layer in enumerate(r.layers):
        mask = np.asarray(Image.open(tmp_path / "out" / "png" / f"layer{k:05d}.png"))
        assert set(np.unique(mask)) <= {0, 255}
        rows, cols = np.indices(mask.shape)
        cx = origin[0] + (cols + 0.5) * pixel
        cy = origin[1] + (mask.shape[0] - rows - 0.5) * pixel
        region = layer_polygons(layer, EPS / 20)
        wrong = (mask == 255) != shapely.contains_xy(region, cx, cy)
        # Pillow's fill rounds the edge to whole pixels: a centre it gets wrong is within a pixel
        d = shapely.distance(region.boundary, shapely.points(cx[wrong], cy[wrong]))
        assert np.all(d < pixel)

def test_antialias_must_be_a_bool(tmp_path, capsys):
    from pointslice.cli import main

    prof = tmp_path / "bad.toml"
    prof.write_text("antialias = 3\n")
    assert main(["slice", "sphere", "-o", str(tmp_path / "bad"), "--jobs", "1", "--profile", str(prof)]) == 2
    assert "antialias must be true or false" in capsys.readouterr().err
