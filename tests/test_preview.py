"""preview.html: the data it embeds, and the page itself in headless Chromium.

The browser tests load the page with a layer and a view in the URL hash (the page's documented
view transform: px = (x - cx) scale + w / 2, py = h / 2 - (y - cy) scale), take screenshots and
read the DOM, and skip, saying why, where Chromium cannot be had (.ci/run installs Debian's
``chromium``).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import numpy as np
import pytest
from scipy.spatial import cKDTree

from pointslice import slice_model
from pointslice.cli import main
from pointslice.evaluation.accuracy import paper_statistics, report
from pointslice.export.common import ExportOptions
from pointslice.export.formats import write_outputs
from pointslice.export.html import (
    QUANTA_PER_CELL,
    _contour,
    _cubic,
    decode_segments,
    encode_segments,
    preview_data,
)
from pointslice.export.profiles import load_profile

EPS = 0.2
OUTER = (0x29, 0xB6, 0xF6)  # the page's outer-contour colour
HOLE = (0xFF, 0xA7, 0x26)
WORST = (0xFF, 0x52, 0x52)
HIGHLIGHT = (0xFF, 0x40, 0x33)  # the current layer in the 3-D view
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                  "--disable-background-networking", "--disable-component-update", "--disable-sync",
                  "--force-device-scale-factor=1", "--hide-scrollbars",
                  "--enable-unsafe-swiftshader"]  # software WebGL, opted in (a local file of our own)
WINDOW = (1100, 800)


@pytest.fixture(scope="module")
def torus_dir(tmp_path_factory):
    """A small torus (outers and holes) sliced with --format html, and the paper's accuracy
    report beside it."""
    out = tmp_path_factory.mktemp("preview")
    res = slice_model("torus", layer_height=2.0, epsilon=EPS, jobs=1)
    (out / "accuracy.json").write_text(json.dumps(report(res, paper_statistics(res), None)))
    write_outputs(res, out, ["html"], ExportOptions(load_profile(None)))
    return out


def _layers(folder):
    return json.loads((folder / "layers.json").read_text())


def _bspline_points(d, spacing):
    return _contour(d).sample(spacing=spacing)


def test_bezier_data_is_the_curve_within_the_quantum(torus_dir):
    """Decoded control points are the exact Bezier form rounded to the quantum: every point of
    the decoded curves lies within quantum / 2 (+ the sampling's chord) of the B-spline."""
    data = _layers(torus_dir)
    page = preview_data(data)
    quantum = EPS / QUANTA_PER_CELL
    checked = 0
    for L, P in zip(data["layers"], page["layers"]):
        assert len(L["contours"]) == len(P["c"])
        for d, (role, closed, q) in zip(L["contours"], P["c"]):
            assert role == {"outer": 0, "hole": 1, "open": 2}[d["role"]] and closed == int(d["closed"])
            seg = decode_segments(q, page["origin"], page["quantum"])
            t = np.linspace(0, 1, 9)[:, None, None]
            pts = ((1 - t) ** 3 * seg[:, 0] + 3 * t * (1 - t) ** 2 * seg[:, 1] + 3 * t**2 * (1 - t) * seg[:, 2]
                   + t**3 * seg[:, 3]).reshape(-1, 2)
            dense = _bspline_points(d, EPS / 200)
            dist = cKDTree(dense).query(pts)[0]
            assert dist.max() < quantum / 2 * np.sqrt(2) + EPS / 200, (L["index"], dist.max())
            checked += 1
    assert checked > 10


def test_encoding_round_trip_is_exact_to_the_quantum():
    rng = np.random.default_rng(3)
    seg = rng.uniform(-50, 50, (7, 4, 2))
    seg[1:, 0] = seg[:-1, 3]  # consecutive segments share their ends
    back = decode_segments(encode_segments(seg, np.array([-60.0, -60.0]), 0.01), [-60.0, -60.0], 0.01)
    assert np.abs(back - seg).max() <= 0.005 + 1e-9


def test_degrees_one_and_two_are_raised_exactly():
    from pointslice.fitting.bspline import Contour

    for p in (1, 2):
        ctrl = np.array([[0, 0], [3, 1], [4, 4], [1, 6], [-2, 3]], float)
        knots = np.r_[np.zeros(p + 1), np.linspace(0, 1, len(ctrl) - p + 1)[1:-1], np.ones(p + 1)]
        c = Contour(False, p, knots, ctrl, 0.0, 0)
        seg = _cubic(c, 0.05)
        t = np.linspace(0, 1, 11)[:, None, None]
        pts = ((1 - t) ** 3 * seg[:, 0] + 3 * t * (1 - t) ** 2 * seg[:, 1] + 3 * t**2 * (1 - t) * seg[:, 2]
               + t**3 * seg[:, 3]).reshape(-1, 2)
        assert cKDTree(c.sample(spacing=1e-4)).query(pts)[0].max() < 1e-4


def test_page_is_self_contained(torus_dir):
    text = (torus_dir / "preview.html").read_text()
    assert "<script src" not in text and "<link" not in text and "@import" not in text
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:)?//""", text)
    assert "fetch(" not in text and "XMLHttpRequest" not in text
    manifest = json.loads((torus_dir / "manifest.json").read_text())
    assert "preview.html" in [f["path"] for f in manifest["files"]]


def test_view_command(torus_dir, tmp_path, capsys):
    out = tmp_path / "p.html"
    assert main(["view", str(torus_dir), "-o", str(out)]) == 0
    assert out.read_text() == (torus_dir / "preview.html").read_text()
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no layers.json" in err[0]
    for text in ('{"format": "pointslice-layers"}', "[1, 2]", "{not json", '{"format": "pointslice-layers", '
                 '"epsilon": 0.1, "layer_height": 0.1, "model": {"bbox": [[0, 0, 0], [1, 1, 1]]}, '
                 '"layers": [{"z": 0.5, "contours": [{"closed": true, "degree": 3, "knots": [0, 1]}]}]}'):
        (tmp_path / "layers.json").write_text(text)
        assert main(["view", str(tmp_path)]) == 2, text
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "layers.json" in err[0] and "Traceback" not in err[0], (text, err)
    assert not (tmp_path / "preview.html").exists()


def test_older_layers_json_without_sites_still_reads(torus_dir):
    data = _layers(torus_dir)
    for L in data["layers"]:
        L.pop("closed_gap_sites", None)
        L.pop("spike_sites", None)
        L.pop("thickness", None)
    page = preview_data(data)
    assert all(P["closed_gaps"] == [] and P["h"] == data["layer_height"] for P in page["layers"])


# -- in the browser ------------------------------------------------------------------------


def _chromium():
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    pytest.skip("no Chromium on this machine (apt-get install chromium; .ci/run installs it)")


def _run(tmp_path, page, hash_, *mode):
    """(stdout, console lines) of one headless Chromium run on ``page#hash``."""
    exe = _chromium()
    profile = tmp_path / f"profile{len(list(tmp_path.glob('profile*')))}"
    cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--window-size={WINDOW[0]},{WINDOW[1]}",
           "--enable-logging=stderr", "--v=0", *mode, f"{page.as_uri()}#{hash_}"]
    try:
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=90)
    except subprocess.TimeoutExpired:
        pytest.fail(f"chromium did not finish in 90 s: {' '.join(cmd)}")
    if run.returncode != 0 and "cannot open display" in run.stderr.lower():
        pytest.skip(f"chromium cannot run here: {run.stderr.strip().splitlines()[-1]}")
    # the console's lines; the GPU's own performance notes on a screenshot's read-back of the
    # WebGL canvas ("GL Driver Message ... GPU stall due to ReadPixels") are not the page's
    console = [line for line in run.stderr.splitlines() if ":CONSOLE" in line and "GL Driver Message" not in line]
    return run.stdout, console, run


def _state(tmp_path, page, hash_):
    dom, console, run = _run(tmp_path, page, hash_, "--dump-dom")
    m = re.search(r'<pre id="state">(.*?)</pre>', dom)
    assert m, f"no state in the page (chromium rc {run.returncode}): {run.stderr[-2000:]}"
    errors = re.search(r'<pre id="errors"[^>]*>(.*?)</pre>', dom, re.S).group(1)
    assert 'data-ready="1"' in dom
    return json.loads(m.group(1)), errors, console


def _shot(tmp_path, page, hash_, name):
    from PIL import Image

    path = tmp_path / name
    _, console, run = _run(tmp_path, page, hash_, f"--screenshot={path}")
    assert path.exists(), f"no screenshot (chromium rc {run.returncode}): {run.stderr[-2000:]}"
    return np.asarray(Image.open(path).convert("RGB")).astype(int), console


def _mask(img, rgb, tol=40):
    return (np.abs(img - np.array(rgb)).sum(axis=2) <= tol)


def _expected_pixels(contours, state, spacing):
    c = state["canvas"]
    pts = np.vstack([_bspline_points(d, spacing) for d in contours])
    px = c["left"] + (pts[:, 0] - state["cx"]) * state["scale"] + c["width"] / 2
    py = c["top"] + c["height"] / 2 - (pts[:, 1] - state["cy"]) * state["scale"]
    return np.column_stack([px, py])


def _marks(folder, z, state):
    """Pixels of the worst-error marks of the layer at ``z`` (from accuracy.json)."""
    rep = json.loads((folder / "accuracy.json").read_text())
    at = np.array([r["at"] for r in rep["paper"]["per_layer"] if abs(r["z"] - z) < 1e-9]).reshape(-1, 2)
    c = state["canvas"]
    return np.column_stack([c["left"] + (at[:, 0] - state["cx"]) * state["scale"] + c["width"] / 2,
                            c["top"] + c["height"] / 2 - (at[:, 1] - state["cy"]) * state["scale"]])


@pytest.fixture(scope="module")
def browser_dir(torus_dir, tmp_path_factory):
    _chromium()
    return torus_dir, tmp_path_factory.mktemp("chromium")


def _view(layer, data, w=700, h=700, extra=""):
    b = np.asarray(data["model"]["bbox"])
    cx, cy = (b[0, :2] + b[1, :2]) / 2
    scale = 0.9 * min(w, h) / (b[1, :2] - b[0, :2]).max()
    return f"layer={layer}&w={w}&h={h}&cx={cx:.6f}&cy={cy:.6f}&scale={scale:.6f}{extra}"


@pytest.mark.parametrize("picks", [(2, 5)])
def test_two_layers_in_chromium(browser_dir, picks):
    """Two layers: different pictures, each contour's pixels where layers.json puts the curve
    (within 2 px both ways), no error on the console or in the page."""
    folder, tmp = browser_dir
    page = folder / "preview.html"
    data = _layers(folder)
    shots, boxes = [], []
    for k in picks:
        state, errors, console = _state(tmp, page, _view(k, data))
        assert state["layer"] == k and errors.strip() == "" and state["errors"] == 0
        img, console2 = _shot(tmp, page, _view(k, data), f"layer{k}.png")
        assert console == [] and console2 == [], console + console2
        c = state["canvas"]
        assert img.shape[1] >= c["left"] + c["width"] and img.shape[0] >= c["top"] + c["height"]
        contours = data["layers"][k]["contours"]
        for role, rgb in (("outer", OUTER), ("hole", HOLE)):
            mine = [d for d in contours if d["role"] == role]
            assert mine, (k, role)
            expected = _expected_pixels(mine, state, 0.2 / state["scale"])
            ys, xs = np.nonzero(_mask(img, rgb))
            inside = (xs >= c["left"]) & (xs < c["left"] + c["width"]) & (ys >= c["top"]) & (ys < c["top"] + c["height"])
            drawn = np.column_stack([xs[inside], ys[inside]]) + 0.5  # pixel centres
            assert len(drawn) > 100, (k, role, len(drawn))
            # every drawn pixel of the colour near the curve, and the curve covered by them
            far = cKDTree(expected).query(drawn)[0]
            assert far.max() <= 2.0, (k, role, far.max())
            # (where the worst-error cross is drawn over the curve, it hides it)
            at = _marks(folder, data["layers"][k]["z"], state)
            if len(at):
                expected = expected[cKDTree(at).query(expected)[0] > 10]
            gap = cKDTree(drawn).query(expected)[0]
            assert gap.max() <= 2.0, (k, role, gap.max())
        shots.append(img)
        # the 3-D stack (WebGL, software here) with the current layer in red
        assert state["webgl"]
        s = state["stack"]
        boxes.append((int(s["top"]), int(s["top"] + s["height"]), int(s["left"]), int(s["left"] + s["width"])))
        t, b, lft, rgt = boxes[-1]
        box = img[t:b, lft:rgt]
        reddish = (box[..., 0] - np.maximum(box[..., 1], box[..., 2])) > 60  # anti-aliased HIGHLIGHT lines
        assert reddish.sum() > 200, reddish.sum()
    diff = (np.abs(shots[0] - shots[1]).sum(axis=2) > 30).sum()
    assert diff > 1000, diff
    t, b, lft, rgt = boxes[0]
    moved = (np.abs(shots[0][t:b, lft:rgt] - shots[1][t:b, lft:rgt]).sum(axis=2) > 30).sum()
    assert moved > 200, moved  # the highlighted layer moved in the 3-D view


def test_arrow_keys_move_the_slider(browser_dir):
    folder, tmp = browser_dir
    data = _layers(folder)
    state, errors, console = _state(tmp, folder / "preview.html",
                                    _view(3, data, extra="&press=ArrowRight,ArrowRight,ArrowUp,ArrowLeft"))
    assert state["layer"] == 5 and errors.strip() == "" and console == []
    state, _, _ = _state(tmp, folder / "preview.html", _view(3, data, extra="&press=End"))
    assert state["layer"] == len(data["layers"]) - 1


def test_worst_point_marked_and_zoom_to_a_cell(browser_dir):
    """At 40 px per eps cell around the worst point of a layer (accuracy.json), the red cross
    is drawn there, and the cell grid is visible."""
    folder, tmp = browser_dir
    rep = json.loads((folder / "accuracy.json").read_text())
    row = max(rep["paper"]["per_layer"], key=lambda r: r["max"])
    k = [L["z"] for L in _layers(folder)["layers"]].index(row["z"])
    x, y = row["at"]
    scale = 40 / EPS
    hash_ = f"layer={k}&w=600&h=600&cx={x}&cy={y}&scale={scale}"
    state, errors, console = _state(tmp, folder / "preview.html", hash_)
    assert errors.strip() == "" and console == []
    img, _ = _shot(tmp, folder / "preview.html", hash_, "worst.png")
    c = state["canvas"]
    cx, cy = c["left"] + 300, c["top"] + 300
    red = _mask(img, WORST, 60)[cy - 12: cy + 13, cx - 12: cx + 13]
    assert red.sum() > 20, red.sum()  # the cross's two strokes through the middle
    assert red[12, 12] or red[11:14, 11:14].any()
    # cell lines every 40 px: a column of the faint grid colour repeats with that period
    row_px = img[c["top"] + 20, c["left"]: c["left"] + 600].sum(axis=1)
    lines = np.nonzero(row_px > np.median(row_px) + 15)[0]
    steps = np.diff(lines)
    assert len(lines) >= 10 and np.median(steps[steps > 2]) == pytest.approx(40, abs=1.5), lines


def test_accuracy_report_reaches_the_page(torus_dir):
    """Each layer of the page carries the report's distance to the surfaces and its worst
    point; the worst point lies on that layer's torus section (|rho - 30| = sqrt(10^2 - z^2))."""
    from pointslice.export.html import find_accuracy

    data = _layers(torus_dir)
    name, rep = find_accuracy(torus_dir)
    assert name == "accuracy.json"
    page = preview_data(data, (name, rep))
    assert page["accuracy"]["file"] == "accuracy.json"
    box = np.asarray(data["model"]["bbox"])
    zc = (box[0, 2] + box[1, 2]) / 2
    for L, P in zip(data["layers"], page["layers"]):
        acc = P["acc"]
        assert acc is not None and acc["paper"] < EPS / 2, L["index"]
        x, y = acc["at"]
        cx, cy = (box[0, :2] + box[1, :2]) / 2
        rho = np.hypot(x - cx, y - cy)
        half = np.sqrt(max(100 - (L["z"] - zc) ** 2, 0))
        assert min(abs(rho - 30 - half), abs(rho - 30 + half)) < EPS, (L["index"], rho, half)


def test_exact_check_says_where_the_curve_distance_is():
    pytest.importorskip("OCP")
    from pointslice.evaluation.accuracy import exact_statistics, surfaces_to_shape

    res = slice_model("sphere", layer_height=4.0, epsilon=EPS, jobs=1)
    exact = exact_statistics(res, surfaces_to_shape(res.model), [2, 5])
    for row in exact.layers:
        r = np.sqrt(20.0**2 - (row.z - 20.0) ** 2)
        x, y = row.curve_at
        # the point's own distance from the exact circle is the layer's curve distance (within
        # the reference polyline's chords and the sampling)
        assert abs(abs(np.hypot(x, y) - r) - row.curve) < EPS / 100, row


def test_a_report_of_another_slicing_is_not_shown(torus_dir):
    data = _layers(torus_dir)
    rep = json.loads((torus_dir / "accuracy.json").read_text())
    rep["epsilon"] = 2 * rep["epsilon"]
    page = preview_data(data, ("old.json", rep))
    assert "not shown" in page["accuracy"]["ignored"] and all(P["acc"] is None for P in page["layers"])
