"""Defective models side by side: pointslice on the NURBS model, STL slicers on its export.

Each case is a clean model with one defect from :mod:`pointslice.testing.defects`. The
defective surfaces are tessellated face by face by OpenCascade (BRepMesh at a chordal
deflection of eps/10, no sewing: what a CAD system's STL export does with the same faces) and
the STL is sliced at the same layer height by Slic3r (--export-svg), PrusaSlicer (G-code),
CuraEngine (G-code) and trimesh (section_multiplane); pointslice slices the surfaces.

Every tool is scored on the same layers against the clean model's section: the analytic
circles for the sphere cases, OpenCascade's exact section of the clean teapot (the outline of
the union of its bodies) for the teapot. A layer matches when its contours and the reference
are within eps of each other both ways (every point of each near the other). Columns: layers
matching, layers missing (no contour where the reference has one), layers with a different
number of loops (extra, missing or split loops), wall time.

How each output becomes contours: Slic3r's SVG polygons as they are; for G-code, the outer
wall paths moved out by half their extrusion width (in for hole walls), which is where the
slicer put the part's boundary; trimesh's sections as they are; pointslice's fitted curves.
The slicers place the part on their bed: each tool's layers are moved by one translation for
the whole model (the median over layers of the bounding-box centre offset to the reference).

The script installs nothing; a missing tool is reported and skipped:
  apt-get install slic3r prusa-slicer cura-engine cura   (cura for fdmprinter.def.json,
  or set CURA_DEFINITIONS to the folder holding it)

Usage: python benchmarks/defects.py [--cases sphere,teapot] [--score-layers 40]
                                    [--layer-height 0.1] [--epsilon 0.05] [--tools ...]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

R = 10.0  # sphere radius, mm
CURA_DIRS = ["/usr/share/cura/resources/definitions", "/usr/share/cura/resources/definitions/"]
TOOLS = ["pointslice", "slic3r", "prusa", "cura", "trimesh"]


# -- cases --------------------------------------------------------------------------------
def sphere_cases(eps):
    from pointslice.model import Model, sphere
    from pointslice.testing import defects as d

    split = d.split_bezier(sphere(R))
    other = Model([s.transformed(translate=(12.0, 0, 0)) for s in sphere(R).surfaces], source="sphere B")
    return {
        "sphere clean": (split, {}),
        "crack 0.25 eps": (d.crack(split, 1, 0.25 * eps), {}),
        "crack 0.5 eps": (d.crack(split, 1, 0.5 * eps), {}),
        "crack 0.9 eps": (d.crack(split, 1, 0.9 * eps), {}),
        "duplicate patch": (d.duplicate(split, 2), {}),
        "flipped patch": (d.flip(split, 5), {}),
        "fin inside": (d.fin(split, inside=True), {}),
        "fin outside": (d.fin(split, inside=False), {}),
        "two spheres overlap": (d.union(split, d.split_bezier(other)), {"second": (12.0, 0.0)}),
        "missing patch": (d.remove(split, 2), {}),
        "far (1e5 mm)": (d.moved(split, (1e5, 1e5, 0)), {"offset": (1e5, 1e5)}),
    }


def teapot_cases(eps):
    from pointslice.model import load_model
    from pointslice.testing import defects as d

    tea = load_model("teapot")
    return {
        "teapot clean": (tea, {}),
        # patches 4 to 7 are the upper body (z 18 to 48 mm), a surface of revolution
        "teapot crack 0.5 eps": (d.crack(tea, 4, 0.5 * eps), {}),
        "teapot crack 0.9 eps": (d.crack(tea, 4, 0.9 * eps), {}),
        "teapot flipped patch": (d.flip(tea, 5), {}),
        "teapot duplicate patch": (d.duplicate(tea, 6), {}),
        "teapot missing patch": (d.remove(tea, 7), {}),
    }


def sphere_reference(z, info):
    import shapely

    r2 = R**2 - (z - R) ** 2
    if r2 <= 0:
        return []
    r = np.sqrt(r2)
    cx, cy = info.get("offset", (0.0, 0.0))
    disks = [shapely.Point(cx, cy).buffer(r, quad_segs=512)]
    if "second" in info:
        disks.append(shapely.Point(cx + info["second"][0], cy + info["second"][1]).buffer(r, quad_segs=512))
    u = shapely.union_all(disks)
    return [np.asarray(shapely.segmentize(g.exterior, 0.002).coords) for g in getattr(u, "geoms", [u])]


def teapot_reference(shape, z):
    """Loops of the union outline of the clean teapot's exact section."""
    from pointslice.evaluation.exact import exact_section, outline_loops

    return outline_loops(exact_section(shape, z), step=0.002)


# -- tessellation and tools ---------------------------------------------------------------
def write_stl(model, eps, path):
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.StlAPI import StlAPI_Writer

    from pointslice.evaluation.accuracy import surfaces_to_shape

    shape = surfaces_to_shape(model)
    BRepMesh_IncrementalMesh(shape, eps / 10, False, 0.5, True)
    StlAPI_Writer().Write(shape, str(path))


def timed(cmd, cwd):
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    return time.perf_counter() - t0, proc.returncode, proc.stderr[-300:]


def cura_definitions():
    for d in [os.environ.get("CURA_DEFINITIONS", ""), *CURA_DIRS]:
        if d and (Path(d) / "fdmprinter.def.json").exists():
            return Path(d) / "fdmprinter.def.json"
    return None


def tool_command(tool, stl, out, lam, case_file, eps):
    if tool == "pointslice":
        return [sys.executable, __file__, "--pointslice", case_file, str(out / "ps.npz"), str(lam), str(eps)]
    if tool == "slic3r":
        return ["slic3r", "--no-gui", "--export-svg", "--layer-height", str(lam), "--first-layer-height", str(lam),
                "-o", str(out / "slic3r.svg"), str(stl)]
    if tool == "prusa":
        return ["prusa-slicer", "--export-gcode", "--layer-height", str(lam), "--first-layer-height", str(lam),
                "--bed-shape", "0x0,300x0,300x300,0x300", "--max-print-height", "300", "--skirts", "0", "--center", "150,150", "-o", str(out / "prusa.gcode"), str(stl)]
    if tool == "cura":
        size = "300"
        return ["CuraEngine", "slice", "-j", str(cura_definitions()), "-s", f"layer_height={lam}",
                "-s", f"layer_height_0={lam}", "-s", f"machine_width={size}", "-s", f"machine_depth={size}",
                "-s", f"machine_height={size}", "-s", "adhesion_type=none", "-s", "center_object=true", "-l", str(stl), "-o", str(out / "cura.gcode")]
    if tool == "trimesh":
        return [sys.executable, __file__, "--trimesh", str(stl), str(out / "trimesh.npz"), str(lam)]
    raise ValueError(tool)


def run_pointslice(case_file, out, lam, eps):
    """Child process: rebuild the case's model, slice it, write layers.json and contour points."""
    import pickle

    from pointslice import slice_model
    from pointslice.export import write_layers_json

    with open(case_file, "rb") as fh:
        model = pickle.load(fh)
    res = slice_model(model, layer_height=lam, epsilon=eps)
    write_layers_json(res, Path(out).with_suffix(".json"))
    loops = {}
    for layer in res.layers:
        loops[str(layer.index)] = [(c.sample(spacing=eps / 5), c.closed) for c in layer.contours]
    with open(out, "wb") as fh:
        pickle.dump({"z": [layer.z for layer in res.layers], "loops": loops}, fh)


def run_trimesh(stl, out, lam):
    import pickle

    import trimesh

    m = trimesh.load(stl, force="mesh")
    z = m.bounds[0, 2] + (np.arange(int(np.ceil((m.bounds[1, 2] - m.bounds[0, 2]) / lam - 0.5 - 1e-9))) + 0.5) * lam
    secs = m.section_multiplane([0, 0, 0], [0, 0, 1], list(z))
    loops = {}
    for i, s in enumerate(secs):
        if s is None:
            continue
        loops[str(i)] = [(np.asarray(d), bool(np.allclose(d[0], d[-1]))) for d in s.discrete]
    with open(out, "wb") as fh:
        pickle.dump({"z": list(z), "loops": loops}, fh)


# -- reading the tools' layers ------------------------------------------------------------
def read_pickled(path):
    import pickle

    with open(path, "rb") as fh:
        data = pickle.load(fh)
    return {int(k): v for k, v in data["loops"].items()}


def read_slic3r_svg(path, lam):
    layers = {}
    for g in ET.parse(path).getroot().iter("{http://www.w3.org/2000/svg}g"):
        z = next((float(v) for k, v in g.attrib.items() if k.endswith("}z")), None)
        if z is None:
            continue
        i = int(round(z * 1e6 / lam - 0.5))  # Slic3r writes z in its scaled units (1e-6 mm)
        loops = []
        for poly in g.iter("{http://www.w3.org/2000/svg}polygon"):
            xy = np.array([tuple(map(float, p.split(","))) for p in poly.attrib["points"].split()])
            loops.append((np.vstack([xy, xy[:1]]), True))
        layers[i] = loops
    return layers


def read_gcode_walls(path, lam, outer_tag, layer_re, width):
    """Outer wall paths per layer, as closed polylines moved out to the part's boundary."""
    import shapely

    paths, layer, active, cur, pos = {}, None, False, None, (0.0, 0.0)
    with open(path) as fh:
        for line in fh:
            if line.startswith(";"):
                m = layer_re.match(line)
                if m:
                    layer = m.group(1)
                    active = False
                elif line.startswith(";TYPE:"):
                    active = line.strip() == outer_tag
                    cur = None
                continue
            if not (line.startswith("G1") or line.startswith("G0")):
                continue
            words = dict((w[0], w[1:]) for w in line.split(";")[0].split()[1:] if w)
            x, y = float(words.get("X", pos[0])), float(words.get("Y", pos[1]))
            extruding = line.startswith("G1") and "E" in words and ("X" in words or "Y" in words)
            if active and extruding and layer is not None:
                if cur is None:
                    cur = [pos]
                    paths.setdefault(layer, []).append(cur)
                cur.append((x, y))
            else:
                cur = None
            pos = (x, y)
    by_layer = {}
    for key, ps in paths.items():
        polys = [shapely.Polygon(p) for p in ps if len(p) >= 3]
        polys = [p if p.is_valid else shapely.make_valid(p) for p in polys]
        loops = []
        for k, p in enumerate(polys):
            hole = any(j != k and q.area > p.area and q.contains(p.representative_point()) for j, q in enumerate(polys))
            grown = p.buffer(-width / 2 if hole else width / 2, join_style="mitre", mitre_limit=4)
            for g in getattr(grown, "geoms", [grown]):
                if not g.is_empty and g.geom_type == "Polygon":
                    loops.append((np.asarray(g.exterior.coords), True))
        # Cura numbers its layers; PrusaSlicer gives each layer's print z (top of the layer)
        i = int(key) if layer_re.pattern.startswith(";LAYER:") else int(round(float(key) / lam - 1))
        by_layer[i] = loops
    return by_layer


def extrusion_width(path, pattern, default):
    with open(path) as fh:
        for line in fh:
            m = re.search(pattern, line)
            if m:
                return float(m.group(1))
    return default


# -- scoring ------------------------------------------------------------------------------
def both_ways(loops, ref, eps):
    from scipy.spatial import cKDTree

    from pointslice.evaluation.exact import densify

    got = np.vstack([densify(xy, eps / 10) for xy, _ in loops if len(xy) > 1])
    exact = np.vstack(ref)
    return max(cKDTree(exact).query(got)[0].max(), cKDTree(got).query(exact)[0].max())


def align(layers, refs):
    """One xy translation for the whole model: the median bounding-box centre offset."""
    offs = []
    for i, ref in refs.items():
        loops = layers.get(i)
        if ref and loops:
            got = np.vstack([xy for xy, _ in loops])
            ex = np.vstack(ref)
            offs.append(0.5 * (ex.min(0) + ex.max(0)) - 0.5 * (got.min(0) + got.max(0)))
    return np.median(offs, axis=0) if offs else np.zeros(2)


def score(layers, refs, eps, shift=True):
    t = align(layers, refs) if shift else np.zeros(2)
    match = missing = count = n = 0
    for i, ref in refs.items():
        loops = [(xy + t, c) for xy, c in layers.get(i, []) if len(xy) > 1]
        if not ref:
            continue
        n += 1
        if not loops:
            missing += 1
            continue
        if len(loops) != len(ref) or not all(c for _, c in loops):
            count += 1
        if both_ways(loops, ref, eps) < eps:
            match += 1
    return match, missing, count, n, t


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="sphere,teapot")
    ap.add_argument("--tools", default=",".join(TOOLS))
    ap.add_argument("--score-layers", type=int, default=40, help="layers scored per case, evenly spaced")
    ap.add_argument("--layer-height", type=float, default=0.1)
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--pointslice", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--trimesh", nargs=3, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.pointslice:
        run_pointslice(a.pointslice[0], a.pointslice[1], float(a.pointslice[2]), float(a.pointslice[3]))
        return
    if a.trimesh:
        run_trimesh(a.trimesh[0], a.trimesh[1], float(a.trimesh[2]))
        return
    import pickle

    lam, eps = a.layer_height, a.epsilon
    tools = a.tools.split(",")
    binaries = {"slic3r": "slic3r", "prusa": "prusa-slicer", "cura": "CuraEngine"}
    for t, b in binaries.items():
        if t in tools and not shutil.which(b):
            print(f"note: {b} not found; {t} skipped (apt-get install slic3r prusa-slicer cura-engine)")
            tools.remove(t)
    if "cura" in tools and cura_definitions() is None:
        print("note: fdmprinter.def.json not found (apt-get install cura, or set CURA_DEFINITIONS); cura skipped")
        tools.remove("cura")
    try:
        import trimesh  # noqa: F401
    except ImportError:
        if "trimesh" in tools:
            print("note: trimesh not installed (pip install 'pointslice[mesh]'); skipped")
            tools.remove("trimesh")
    cases = {}
    if "sphere" in a.cases:
        cases.update({k: (m, info, "sphere") for k, (m, info) in sphere_cases(eps).items()})
    if "teapot" in a.cases:
        cases.update({k: (m, info, "teapot") for k, (m, info) in teapot_cases(eps).items()})
    teapot_shape = None
    ref_cache = {}
    rows = []
    for name, (model, info, family) in cases.items():
        from pointslice.api import plane_heights

        clean_box = (model.bbox() if family == "teapot" else np.array([[0, 0, 0], [0, 0, 2 * R]]))
        z = plane_heights(0.0, clean_box[1, 2] - clean_box[0, 2] if family == "teapot" else 2 * R, lam)
        pick = np.unique(np.linspace(0, len(z) - 1, min(a.score_layers, len(z))).round().astype(int))
        if family == "sphere":
            refs = {int(i): sphere_reference(z[i], info) for i in pick}
        else:
            if teapot_shape is None:
                from pointslice.evaluation.accuracy import surfaces_to_shape
                from pointslice.model import load_model

                teapot_shape = surfaces_to_shape(load_model("teapot"))
            if "teapot" not in ref_cache:
                ref_cache["teapot"] = {int(i): teapot_reference(teapot_shape, z[i]) for i in pick}
            refs = ref_cache["teapot"]
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            stl = tmp / "model.stl"
            write_stl(model, eps, stl)
            case_file = tmp / "case.pkl"
            with open(case_file, "wb") as fh:
                pickle.dump(model, fh)
            for tool in tools:
                wall, rc, err = timed(tool_command(tool, stl, tmp, lam, str(case_file), eps), tmp)
                if rc != 0:
                    rows.append((name, tool, None, None, None, wall, f"exit {rc}: {err.strip().splitlines()[-1] if err.strip() else ''}"))
                    continue
                if tool == "pointslice":
                    layers = read_pickled(tmp / "ps.npz")
                elif tool == "trimesh":
                    layers = read_pickled(tmp / "trimesh.npz")
                elif tool == "slic3r":
                    layers = read_slic3r_svg(tmp / "slic3r.svg", lam)
                elif tool == "prusa":
                    w = extrusion_width(tmp / "prusa.gcode", r"external perimeters extrusion width = ([\d.]+)mm", 0.45)
                    layers = read_gcode_walls(tmp / "prusa.gcode", lam, ";TYPE:External perimeter",
                                              re.compile(r";Z:([\d.]+)"), w)
                else:
                    w = extrusion_width(tmp / "cura.gcode", r"wall_line_width_0\W+([\d.]+)", 0.4)
                    layers = read_gcode_walls(tmp / "cura.gcode", lam, ";TYPE:WALL-OUTER", re.compile(r";LAYER:(-?\d+)"), w)
                m, miss, cnt, n, t = score(layers, refs, eps)
                rows.append((name, tool, f"{m}/{n}", miss, cnt, wall, f"moved {t[0]:+.2f},{t[1]:+.2f}" if tool in binaries else ""))
        print(f"{name}: done", file=sys.stderr)
    n_scored = a.score_layers
    print(f"\nlambda {lam} mm, eps {eps} mm; STL by OpenCascade at deflection {eps / 10:g} mm, face by face; "
          f"{n_scored} layers scored per case against the clean model's section")
    print(f"{'case':<24} {'tool':<11} {'match':>7} {'missing':>8} {'loops off':>10} {'wall s':>7}  note")
    for name, tool, m, miss, cnt, wall, note in rows:
        if m is None:
            print(f"{name:<24} {tool:<11} {'-':>7} {'-':>8} {'-':>10} {wall:>7.2f}  {note}")
            continue
        print(f"{name:<24} {tool:<11} {m:>7} {miss:>8} {cnt:>10} {wall:>7.2f}  {note}")
    if os.environ.get("DEFECTS_JSON"):
        Path(os.environ["DEFECTS_JSON"]).write_text(json.dumps(rows, default=str, indent=1))


if __name__ == "__main__":
    main()
