"""G2/G3 walls from the exact curves against an STL slicer's G-code (issue 14).

For each model: pointslice slices it (lambda 0.1, eps 0.05) and writes G-code with arcs and
without (generic-fdm profile); OpenCascade tessellates it to STL at a deflection of eps/10
(as ``benchmarks/compare.py``) and PrusaSlicer 2.5 slices the STL with the same layers,
widths, bed and centre. Every file is read back by gcodeparser (arcs recomputed from their
I/J centres); on every ``--every``-th layer each external-perimeter move is sampled every
0.01 mm and its distance to the layer's exact region boundary (the B-splines sampled every
0.002 mm and at their corners, nested and united as the layer's region) is
compared with the wall's offset (the median of those distances over the file: w/2 for
pointslice, PrusaSlicer's own external perimeter spacing for it). The table gives the file
size, the moves (G0/G1/G2/G3 with X or Y), the arcs, and the deviation |distance - offset|
(99.9th percentile and maximum).

PrusaSlicer 2.5 has no arc fitting (``arc_fitting`` came with 2.6; ``prusa-slicer
--help-fff`` lists no arc option), and Slic3r 1.3's ``--gcode-arcs`` stops with "Arc fitting
is not available (incomplete feature)", so no STL slicer with arcs is in the table.

Usage: python benchmarks/arcs.py [teapot propeller] [--every 10] [--workdir DIR]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
MODELS = {
    "teapot": ("teapot", 1.0),
    "propeller": (str(ROOT.parent / "shared" / "models" / "propeller.rle"), 0.1),
    "cylinder": ("cylinder", 1.0),
}
LAM, EPS = 0.1, 0.05


def read_walls(path, kind="External perimeter"):
    """(moves, arcs, {z: list of (k, 2) point arrays along the ``kind`` moves}) of a G-code
    file, by gcodeparser; arcs sampled from their I/J centres every 0.01 mm."""
    from gcodeparser import parse_gcode_lines

    x = y = z = 0.0
    cur = None
    moves = arcs = 0
    walls = {}
    with open(path) as fh:
        for g in parse_gcode_lines(fh, include_comments=True):
            c = g.command_str
            if g.command[0] == ";":
                if g.comment and g.comment.startswith("TYPE:"):
                    cur = g.comment[5:].strip()
                continue
            if c not in ("G0", "G1", "G2", "G3"):
                continue
            p = g.params
            nx, ny, nz = float(p.get("X", x)), float(p.get("Y", y)), float(p.get("Z", z))
            if "X" in p or "Y" in p:
                moves += 1
            e = float(p.get("E", 0.0))
            if c in ("G2", "G3"):
                arcs += 1
                cx, cy = x + float(p.get("I", 0)), y + float(p.get("J", 0))
                r = np.hypot(x - cx, y - cy)
                a0 = np.arctan2(y - cy, x - cx)
                turn = np.mod(np.arctan2(ny - cy, nx - cx) - a0, 2 * np.pi)
                if c == "G2":
                    turn -= 2 * np.pi
                n = max(int(np.ceil(abs(turn) * r / 0.01)), 1)
                t = a0 + turn * np.linspace(0, 1, n + 1)
                pts = np.column_stack([cx + r * np.cos(t), cy + r * np.sin(t)])
            else:
                n = max(int(np.ceil(np.hypot(nx - x, ny - y) / 0.01)), 1)
                pts = np.column_stack([np.linspace(x, nx, n + 1), np.linspace(y, ny, n + 1)])
            if e > 0 and cur == kind and (nx, ny) != (x, y):
                walls.setdefault(round(nz, 4), []).append(pts)
            x, y, z = nx, ny, nz
    return moves, arcs, walls


def exact_distances(result, plan, shift, walls, every):
    """Distances from the wall samples to the exact contours of the slices printed at the
    walls' heights (every ``every``-th printed layer)."""
    import shapely
    from scipy.spatial import cKDTree

    from pointslice.export.regions import flat_rings, layer_polygons

    out = []
    for i, (k, ztop, _) in enumerate(plan):
        if i % every or round(ztop, 4) not in walls:
            continue
        # the region's boundary (contours nested and united: where two crossing contours
        # meet, the parts of one inside the other are no boundary), every 0.002 mm and at the
        # curves' corners (knots of full multiplicity)
        layer = result.layers[k]
        region = layer_polygons(layer, 2.5e-6, rings=flat_rings(layer, 2.5e-6))
        curve = shapely.get_coordinates(shapely.segmentize(region.boundary, 0.002)) + shift[:2]
        pts = np.vstack(walls[round(ztop, 4)])
        d, _ = cKDTree(curve).query(pts)
        out.append(d)
    return np.concatenate(out) if out else np.zeros(0)


def prusa_gcode(stl, out, prof):
    cx, cy = prof.bed_centre
    bx, by = prof.build_volume[:2]
    w = prof.extrusion_width
    cmd = ["prusa-slicer", "--export-gcode", "--layer-height", str(LAM), "--first-layer-height", str(prof.first_layer_height),
           "--bed-shape", f"0x0,{bx:g}x0,{bx:g}x{by:g},0x{by:g}", "--center", f"{cx:g},{cy:g}", "--skirts", "0",
           "--perimeters", str(prof.perimeters), "--extrusion-width", f"{w:g}",
           "--external-perimeter-extrusion-width", f"{w:g}", "--perimeter-extrusion-width", f"{w:g}",
           "--top-solid-layers", str(prof.top_solid_layers), "--bottom-solid-layers", str(prof.bottom_solid_layers),
           "--fill-density", f"{prof.infill_density:.0%}", "--nozzle-diameter", f"{prof.nozzle_diameter:g}",
           "--filament-diameter", f"{prof.filament_diameter:g}", "-o", str(out), str(stl)]
    t = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, timeout=1200)
    return time.perf_counter() - t


def measure(name, workdir, every):
    from compare import tessellate

    from pointslice import slice_model
    from pointslice.export.gcode import gcode_lines, placement, print_layers
    from pointslice.export.profiles import BUILTIN
    from pointslice.model import load_model

    source, scale = MODELS[name]
    prof = BUILTIN["generic-fdm"]
    result = slice_model(load_model(source, scale=scale), layer_height=LAM, epsilon=EPS)
    plan = print_layers(result, prof.first_layer_height)
    shift = placement(result.bbox, prof)
    files = {}
    for arcs in (True, False):
        t = time.perf_counter()
        lines, _ = gcode_lines(result, replace(prof, arcs=arcs))
        path = workdir / f"{name}-pointslice-{'arcs' if arcs else 'lines'}.gcode"
        path.write_text("\n".join(lines) + "\n")
        files[f"pointslice, {'arcs' if arcs else 'lines only'}"] = (path, time.perf_counter() - t)
    if shutil.which("prusa-slicer"):
        stl = workdir / f"{name}.stl"
        tessellate(source, scale, EPS, stl)
        path = workdir / f"{name}-prusaslicer.gcode"
        files["PrusaSlicer 2.5 (STL, no arc fitting)"] = (path, prusa_gcode(stl, path, prof))
    rows = []
    for tool, (path, secs) in files.items():
        moves, arcs, walls = read_walls(path)
        d = exact_distances(result, plan, shift, walls, every)
        off = float(np.median(d)) if len(d) else float("nan")
        dev = np.abs(d - off)
        rows.append((name, tool, f"{path.stat().st_size / 1e6:.2f}", f"{moves:,}", f"{arcs:,}", f"{off:.4f}",
                     f"{np.percentile(dev, 99.9):.4f}" if len(d) else "-", f"{dev.max():.4f}" if len(d) else "-",
                     f"{len(d):,}", f"{secs:.1f}"))
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=["teapot", "propeller"], choices=list(MODELS))
    ap.add_argument("--every", type=int, default=10, help="measure every n-th printed layer")
    ap.add_argument("--workdir", default=None)
    a = ap.parse_args(argv)
    workdir = Path(a.workdir or tempfile.mkdtemp(prefix="arcs-"))
    workdir.mkdir(parents=True, exist_ok=True)
    head = ("model", "G-code", "MB", "moves", "G2/G3", "wall offset mm", "dev p99.9 mm", "dev max mm",
            "samples", "export s")
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    for name in a.models:
        for r in measure(name, workdir, a.every):
            print("| " + " | ".join(r) + " |", flush=True)
    print(f"\nexternal perimeters of every {a.every}th layer against the exact contours; files in {workdir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
