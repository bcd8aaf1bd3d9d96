"""``preview.html``: one self-contained page to look at the layers (``pointslice view DIR``,
``--format html``).

The page holds its own script and style (``preview.js``, ``preview.css`` beside this module)
and the data as one JSON object in ``<script type="application/json" id="preview-data">``;
nothing is fetched. The data, built from ``layers.json`` (and an accuracy report found in the
folder):

- ``epsilon``, ``layer_height``, ``bbox``, ``source``;
- ``origin`` (mm) and ``quantum`` (mm per unit, eps / :data:`QUANTA_PER_CELL`): every Bezier
  control point is an integer ``(x - origin) / quantum``, rounded, so a control point is off
  by at most quantum / 2 (eps / 64) and a curve, a convex combination of them, too;
- ``layers``: per layer ``i`` (index), ``z``, ``h`` (thickness: ``layers.json``'s
  ``thickness`` where it has one, else the layer height), ``c`` (contours: ``[role, closed,
  q]`` with role 0 outer, 1 hole, 2 open and ``q`` the control points of the cubic Bezier
  segments, ``x0, y0, dx1, dy1, ...``: the first point, then each next one's difference, so
  segment s is points 3 s to 3 s + 3), ``gaps`` ``[[x, y, width]]``, ``closed_gaps`` (same),
  ``spikes`` ``[[x, y, length, width]]``, ``nc``/``ns`` (counts, for files written before the
  sites were recorded), ``dropped``, ``acc`` (``curve``, ``region``, ``paper``: mm, and
  ``at``/``worst``: the worst point and its distance), or null;
- ``accuracy``: the report's file name and summary, or null (``ignored``: why a report of
  another slicing, another model, eps or layer height, is not shown).

Every B-spline is converted exactly to Bezier segments (:func:`.bezier.bezier_segments`);
degrees 1 and 2 are raised to 3 exactly, a degree above 3 is sampled within eps / 20 and drawn
as straight pieces.
"""

from __future__ import annotations

import html
import json
import re
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import PointsliceError
from .atomic import atomic_write

PREVIEW = "preview.html"
PREVIEW_FORMAT = "pointslice-preview"
#: Quantisation of the control points: this many units per eps cell.
QUANTA_PER_CELL = 32
ROLE_CODE = {"outer": 0, "hole": 1, "open": 2}
#: Files of a folder that are never an accuracy report.
NOT_ACCURACY = {"layers.json", "manifest.json", "summary.json"}


def _cubic(contour, eps):
    """(m, 4, 2) float64: the contour as cubic Bezier segments (exact for degree <= 3)."""
    from .bezier import bezier_segments

    p = int(contour.degree)
    if p > 3:
        pts = contour.sample(spacing=eps / 20)
        a, b = pts[:-1], pts[1:]
        return np.stack([a, a + (b - a) / 3, a + 2 * (b - a) / 3, b], axis=1)
    seg = bezier_segments(contour)
    if p == 3:
        return seg
    if p == 1:
        a, b = seg[:, 0], seg[:, 1]
        return np.stack([a, a + (b - a) / 3, a + 2 * (b - a) / 3, b], axis=1)
    a, c, b = seg[:, 0], seg[:, 1], seg[:, 2]  # degree elevation 2 -> 3
    return np.stack([a, a + 2 * (c - a) / 3, b + 2 * (c - b) / 3, b], axis=1)


def _contour(d):
    from ..fitting.bspline import Contour

    return Contour(bool(d["closed"]), int(d["degree"]), np.asarray(d["knots"], float),
                   np.asarray(d["control_points"], float).reshape(-1, 2), float(d.get("max_error", 0.0)),
                   int(d.get("samples", 0)))


def encode_segments(segments, origin, quantum):
    """Flat ints: the first control point, then differences (see the module's docstring)."""
    pts = np.vstack([segments[:1, 0], segments[:, 1:].reshape(-1, 2)])
    q = np.rint((pts - origin) / quantum).astype(np.int64)
    q[1:] -= q[:-1].copy()
    return q.ravel().tolist()


def decode_segments(q, origin, quantum):
    """(m, 4, 2) float64 from :func:`encode_segments`'s ints (what the page draws)."""
    pts = np.cumsum(np.asarray(q, np.int64).reshape(-1, 2), axis=0) * quantum + np.asarray(origin)
    m = (len(pts) - 1) // 3
    idx = np.arange(m)[:, None] * 3 + np.arange(4)
    return pts[idx]


def _r(v, digits=5):
    return round(float(v), digits)


def _sites(rows, keys):
    return [[_r(row[k]) for k in keys] for row in rows]


def find_accuracy(folder):
    """(name, report) of the newest ``accuracy --json`` report in ``folder``, or None.

    A report is a JSON object with ``epsilon`` and ``exact`` or ``paper``.
    """
    best = None
    for p in sorted(Path(folder).glob("*.json")):
        if p.name in NOT_ACCURACY or p.stat().st_size > 256 << 20:
            continue
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and "epsilon" in data and ("exact" in data or "paper" in data):
            if best is None or p.stat().st_mtime > best[0]:
                best = (p.stat().st_mtime, p.name, data)
    return None if best is None else (best[1], best[2])


def _accuracy_by_z(report, eps):
    """{round(z / (eps / 1000)): per-layer entry} from an accuracy report."""
    out = {}
    key = eps / 1000

    def entry(z):
        return out.setdefault(int(round(z / key)), {})

    for r in (report.get("paper") or {}).get("per_layer", []) or []:
        e = entry(r["z"])
        e["paper"] = _r(r["max"], 6)
        if r.get("at") is not None:
            e.setdefault("at", [_r(v) for v in r["at"]])
            e.setdefault("worst", _r(r["max"], 6))
    for r in (report.get("exact") or {}).get("per_layer", []) or []:
        e = entry(r["z"])
        e["curve"] = _r(r["curve"], 6) if np.isfinite(r["curve"]) else None
        e["region"] = _r(r["region"], 6) if np.isfinite(r["region"]) else None
        if r.get("curve_at") is not None and np.isfinite(r["curve"]):
            e["at"], e["worst"] = [_r(v) for v in r["curve_at"]], _r(r["curve"], 6)
    return out


def preview_data(layers: dict, accuracy=None, progress=None) -> dict:
    """The page's data (module docstring) from a ``layers.json`` object.

    Parameters
    ----------
    layers : dict
        ``layers.json`` as read (or :func:`.layers_json.result_to_dict`).
    accuracy : (name, dict), optional
        An accuracy report and its file name.
    progress : callable(done, total), optional
        Called as layers are converted.
    """
    if not isinstance(layers, dict) or layers.get("format") != "pointslice-layers":
        raise PointsliceError("not a pointslice layers.json (no \"format\": \"pointslice-layers\")")
    eps = float(layers["epsilon"])
    lam = float(layers["layer_height"])
    bbox = np.asarray(layers["model"]["bbox"], float)
    origin = bbox[0, :2] - 2 * eps  # the slicing grid's origin (pointslice.slicing.grid.Grid)
    quantum = eps / QUANTA_PER_CELL
    stale = None
    if accuracy:
        rep = accuracy[1]
        same = (np.isclose(float(rep.get("epsilon", -1)), eps) and np.isclose(float(rep.get("layer_height", -1)), lam)
                and str(rep.get("model", "")) == str(layers["model"].get("source", "")))
        if not same:  # a report of another slicing: its layers are not these
            stale = (f"{accuracy[0]} is for {rep.get('model')}, eps {rep.get('epsilon')}, layer height "
                     f"{rep.get('layer_height')}: not shown")
    acc = _accuracy_by_z(accuracy[1], eps) if accuracy and stale is None else {}
    out = []
    for k, L in enumerate(layers["layers"]):
        if progress is not None and k % 16 == 0:
            progress(k, len(layers["layers"]))
        cs = []
        for d in L.get("contours", []):
            c = _contour(d)
            if len(c.control_points) < 2:
                continue
            cs.append([ROLE_CODE.get(d.get("role"), 2), int(bool(d["closed"])),
                       encode_segments(_cubic(c, eps), origin, quantum)])
        z = float(L["z"])
        row = {"i": int(L.get("index", k)), "z": _r(z, 6), "h": _r(L.get("thickness", lam), 6), "c": cs,
               "gaps": _sites(L.get("gaps", []), ("x", "y", "width")),
               "closed_gaps": _sites(L.get("closed_gap_sites", []), ("x", "y", "width")),
               "spikes": _sites(L.get("spike_sites", []), ("x", "y", "length", "width")),
               "nc": int(L.get("closed_gaps", 0)), "ns": int(L.get("spikes_removed", 0)),
               "dropped": int(L.get("dropped_inside", 0)),
               "acc": acc.get(int(round(z / (eps / 1000))))}
        out.append(row)
    summary = None
    if stale:
        summary = {"file": accuracy[0], "ignored": stale}
    elif accuracy:
        rep = accuracy[1]
        summary = {"file": accuracy[0]}
        if "exact" in rep:
            summary["curve"] = rep["exact"].get("curve")
            summary["region"] = rep["exact"].get("region")
        if "paper" in rep:
            summary["paper_max"] = rep["paper"].get("max_error")
    return {"format": PREVIEW_FORMAT, "version": 1, "source": str(layers["model"].get("source", "")),
            "epsilon": eps, "layer_height": lam, "bbox": bbox.tolist(), "origin": [float(v) for v in origin],
            "quantum": quantum, "layers": out, "accuracy": summary}


def _asset(name):
    return resources.files(__package__).joinpath(name).read_text(encoding="utf-8")


def render_page(data: dict) -> str:
    """The whole page: template, style, script and data, as one string."""
    blob = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("<", "\\u003c")
    title = html.escape(f"{Path(data['source']).name or 'part'}: {len(data['layers'])} layers")
    parts = {"TITLE": title, "STYLE": _asset("preview.css"), "DATA": blob,
             "SCRIPT": _asset("preview.js").replace("</", "<\\/")}
    # one pass: a value holding "{{...}}" (a file name, say) is never substituted again
    return re.sub(r"\{\{(TITLE|STYLE|DATA|SCRIPT)\}\}", lambda m: parts[m.group(1)], _asset("preview.html"))


def write_preview(layers: dict, path, accuracy=None, progress=None) -> Path:
    """Write the page atomically; returns its path."""
    path = Path(path)
    text = render_page(preview_data(layers, accuracy, progress))
    with atomic_write(path) as fh:
        fh.write(text)
    return path


def view_folder(folder, output=None, progress=None) -> Path:
    """``pointslice view``: ``folder/preview.html`` (or ``output``) from ``folder/layers.json``
    and the newest accuracy report beside it."""
    folder = Path(folder)
    src = folder / "layers.json"
    if not src.is_file():
        raise PointsliceError(f"{folder}: no layers.json here (slice into it first: pointslice slice -o {folder})")
    try:
        layers = json.loads(src.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise PointsliceError(f"{src}: cannot read it ({exc})") from None
    try:
        return write_preview(layers, output or folder / PREVIEW, find_accuracy(folder), progress)
    except (KeyError, TypeError, ValueError) as exc:
        raise PointsliceError(f"{src}: not a layers.json this version reads ({type(exc).__name__}: {exc})") from None


def write_html(result, outdir, options):
    """The ``html`` exporter (``--format html``): ``preview.html`` beside ``layers.json``."""
    from .layers_json import result_to_dict

    return [write_preview(result_to_dict(result), Path(outdir) / PREVIEW, find_accuracy(outdir))]
