"""--debug and figures pictures: a window of cells around a point of interest, in PNG and SVG."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pointslice import slice_model
from pointslice.cli import main
from pointslice.evaluation.debug import PIXELS_PER_CELL, WINDOW, focus_point, worst_fit, write_layer_figures
from pointslice.slicing.output import Layer

EPS = 0.2


@pytest.fixture(scope="module")
def sliced():
    return slice_model("sphere", layer_height=1.0, epsilon=EPS, jobs=1, debug_layers=(20,))


def _grid_period(png):
    """Pixels between the window's cell-grid lines along a row of the picture's middle."""
    from PIL import Image

    img = np.asarray(Image.open(png).convert("L")).astype(int)
    row = img[img.shape[0] // 2]
    # the grid's grey lines on white (black cells and the axes' frame are darker)
    grey = np.nonzero((row < 250) & (row > 120))[0]
    starts = grey[np.r_[True, np.diff(grey) > 1]]
    return np.diff(starts)


def test_focus_prefers_a_given_point_then_gaps():
    layer = Layer(0, 0.0, (), gaps=((1.0, 2.0, 0.3), (3.0, 4.0, 0.5)), closed_gap_sites=((5.0, 6.0, 0.2),))
    f = focus_point(layer, None, at=(7.0, 8.0))
    assert (f.x, f.y) == (7.0, 8.0)
    f = focus_point(layer, None)
    assert (f.x, f.y) == (3.0, 4.0) and "gap" in f.why  # the widest
    f = focus_point(Layer(0, 0.0, (), closed_gap_sites=((5.0, 6.0, 0.2),)), None)
    assert (f.x, f.y) == (5.0, 6.0)
    f = focus_point(Layer(0, 0.0, (), spike_sites=((1.5, 2.5, 3.0, 0.01),)), None)
    assert (f.x, f.y) == (1.5, 2.5) and "spike" in f.why


def test_window_around_the_worst_fit_error(sliced, tmp_path):
    layer, dbg = sliced.layers[20], sliced.debug[20]
    x, y, d = worst_fit(layer, dbg)
    # the worst sample's distance to its curve, checked against a dense sampling independently
    dense = layer.contours[0].sample(spacing=EPS / 1000)
    assert np.linalg.norm(dense - [x, y], axis=1).min() == pytest.approx(d, abs=EPS / 500)
    r = 20.0 * np.sqrt(1 - ((layer.z - 20.0) / 20.0) ** 2)
    assert abs(np.hypot(x, y) - r) < EPS  # a boundary sample, on the circle
    paths = write_layer_figures(layer, dbg, tmp_path, formats=("png", "svg"))
    names = sorted(p.name for p in paths)
    assert "layer00020_0_overview.png" in names and "layer00020_1_cells.svg" in names
    assert len(names) == 10
    for p in paths:
        if p.suffix == ".svg":
            root = ET.parse(p).getroot()
            assert root.tag.endswith("svg")
    period = _grid_period(tmp_path / "layer00020_1_cells.png")
    assert len(period) >= WINDOW // 2  # a line at every cell across the window
    assert np.median(period) >= PIXELS_PER_CELL
    # evenly, one line per cell (a black cell over a line, the frame and ticks aside)
    assert (np.abs(period - np.median(period)) <= 1).mean() > 0.85, period


def test_debug_at_on_the_command_line(tmp_path, capsys):
    out, dbg = tmp_path / "out", tmp_path / "dbg"
    assert main(["slice", "sphere", "--layer-height", "1", "--epsilon", str(EPS), "--jobs", "1", "-o", str(out),
                 "--debug", str(dbg), "--debug-layers", "20", "--debug-at", "0,20", "--debug-format", "svg"]) == 0
    svgs = sorted(dbg.glob("*.svg"))
    assert len(svgs) == 5 and not list(dbg.glob("*.png"))
    text = (dbg / "layer00020_1_cells.svg").read_text()
    assert "around (0.000, 20.000)" in text.replace("&#x2009;", " ") or "around (0.000, 20.000)" in text
    assert main(["slice", "sphere", "-o", str(out), "--debug-at", "1;2"]) == 2
    assert "--debug-at" in capsys.readouterr().err
