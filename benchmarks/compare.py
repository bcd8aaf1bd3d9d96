"""Side-by-side timing: pointslice (CAD to layers.json) against STL slicers on the same model.

Each model is tessellated to STL by OpenCascade (BRepMesh at a chordal deflection of eps/10,
the accuracy class of pointslice's own contours), then sliced at the same layer height by:
Slic3r (--export-svg, the pure slicing job), PrusaSlicer (--export-sla where the part fits
its display, else G-code), CuraEngine (G-code) and trimesh's section_multiplane; pointslice
slices the NURBS model itself. Tools run alternately, ``--runs`` times each; the table gives
the median wall time, the peak resident memory and each peer's time over pointslice's.

The script installs nothing: a tool that is missing is reported and skipped.
  apt-get install slic3r prusa-slicer cura-engine   (Debian)

Usage: python benchmarks/compare.py [teapot sphere20 propeller turbine bearing] [--runs 3] [--jobs 0]
(CURA_DEFINITIONS=folder of fdmprinter.def.json where the cura package is not installed)
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS = {
    "teapot": ("teapot", 1.0),
    "sphere20": ("sphere", 1.0),
    "propeller": (str(ROOT.parent / "shared" / "models" / "propeller.rle"), 0.1),
    "turbine": (str(ROOT.parent / "shared" / "models" / "turbine.stp"), 1.0),
    "bearing": (str(ROOT.parent / "shared" / "models" / "bearing.iges"), 1000.0),
}
#: where Debian's cura package keeps fdmprinter.def.json (CuraEngine needs it; CURA_DEFINITIONS
#: names another folder)
CURA_DIRS = ["/usr/share/cura/resources/definitions"]


def cura_definitions():
    """fdmprinter.def.json from CURA_DEFINITIONS or the cura package, or None."""
    for d in [os.environ.get("CURA_DEFINITIONS", ""), *CURA_DIRS]:
        if d and (Path(d) / "fdmprinter.def.json").exists():
            return Path(d) / "fdmprinter.def.json"
    return None


def tessellate(source, scale, eps, path):
    """STL of the model placed as pointslice places it, at deflection eps / 10."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.gp import gp_Trsf, gp_Vec
    from OCP.StlAPI import StlAPI_Writer

    from pointslice.evaluation.accuracy import surfaces_to_shape
    from pointslice.model import load_model
    from pointslice.model.occ import read_shape

    model = load_model(source, scale=scale)
    if source.endswith((".rle", ".brep", ".step", ".iges", ".igs", ".stp")):
        shape = read_shape(Path(source))
        t = gp_Trsf()
        t.SetScaleFactor(model.scale)
        shape = BRepBuilderAPI_Transform(shape, t, True).Shape()
        t = gp_Trsf()
        t.SetTranslation(gp_Vec(*map(float, model.translate)))
        shape = BRepBuilderAPI_Transform(shape, t, True).Shape()
    else:
        shape = surfaces_to_shape(model)
    BRepMesh_IncrementalMesh(shape, eps / 10, False, 0.5, True)
    StlAPI_Writer().Write(shape, str(path))
    import trimesh

    return len(trimesh.load(str(path), force="mesh").faces)


def timed(cmd, cwd):
    """(wall seconds, peak MiB, return code) of a command, from wait4's rusage."""
    import time

    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, ru = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    return wall, ru.ru_maxrss / 1024, os.waitstatus_to_exitcode(status)


TRIMESH = """
import sys, numpy as np, trimesh
m = trimesh.load(sys.argv[1], force="mesh"); lam = float(sys.argv[2])
z = np.arange(m.bounds[0, 2] + lam / 2, m.bounds[1, 2], lam)
sections = m.section_multiplane([0, 0, 0], [0, 0, 1], list(z))
print(sum(s is not None for s in sections))
"""


def commands(tool, source, scale, stl, lam, eps, out, jobs):
    if tool == "pointslice":
        return [sys.executable, "-m", "pointslice.cli", "slice", source, "--scale", str(scale), "-o", str(out / "ps"),
                "--layer-height", str(lam), "--epsilon", str(eps), "--jobs", str(jobs)]
    if tool == "slic3r":
        return ["slic3r", "--no-gui", "--export-svg", "--layer-height", str(lam), "--first-layer-height", str(lam),
                "-o", str(out / "slic3r.svg"), str(stl)]
    if tool == "prusa-sla":
        return ["prusa-slicer", "--export-sla", "--layer-height", str(lam), "--initial-layer-height", str(lam),
                "--no-supports-enable", "--no-pad-enable", "-o", str(out / "p.sl1"), str(stl)]
    if tool == "prusa-gcode":
        return ["prusa-slicer", "--export-gcode", "--layer-height", str(lam), "--first-layer-height", str(lam),
                "--bed-shape", "0x0,300x0,300x300,0x300", "--max-print-height", "300", "--center", "150,150",
                "-o", str(out / "p.gcode"), str(stl)]
    if tool == "cura":
        size = "300"
        return ["CuraEngine", "slice", "-j", str(cura_definitions()), "-s", f"layer_height={lam}",
                "-s", f"layer_height_0={lam}", "-s", f"machine_width={size}", "-s", f"machine_depth={size}",
                "-s", f"machine_height={size}", "-s", "adhesion_type=none", "-s", "center_object=true",
                "-l", str(stl), "-o", str(out / "cura.gcode")]
    if tool == "trimesh":
        return [sys.executable, "-c", TRIMESH, str(stl), str(lam)]
    raise ValueError(tool)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=list(MODELS))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--layer-height", type=float, default=0.1)
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--tessellate", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.tessellate:
        src, sc, eps, path = a.tessellate
        print(tessellate(src, float(sc), float(eps), Path(path)))
        return
    have = {t: shutil.which(b) for t, b in (("slic3r", "slic3r"), ("prusa", "prusa-slicer"), ("cura", "CuraEngine"))}
    for t, b in have.items():
        if not b:
            print(f"note: {t} not found; skipped (apt-get install slic3r prusa-slicer cura-engine)")
    if have["cura"] and cura_definitions() is None:
        print("note: fdmprinter.def.json not found (apt-get install cura, or set CURA_DEFINITIONS); cura skipped")
        have["cura"] = None
    rows = []
    for name in a.models:
        source, scale = MODELS[name]
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            stl = tmp / f"{name}.stl"
            # in a child process: the parent stays small, so that the tools' peak memory
            # (from wait4, counted from the fork) is their own
            out = subprocess.run([sys.executable, __file__, "--tessellate", source, str(scale), str(a.epsilon), str(stl)],
                                 capture_output=True, text=True, check=True)
            tris = int(out.stdout.strip().splitlines()[-1])
            tools = ["pointslice", "trimesh"]
            if have["slic3r"]:
                tools.append("slic3r")
            if have["prusa"]:
                _, _, rc = timed(commands("prusa-sla", source, scale, stl, a.layer_height, a.epsilon, tmp, a.jobs), tmp)
                tools.append("prusa-sla" if rc == 0 else "prusa-gcode")
            if have["cura"]:
                tools.append("cura")
            times = {t: [] for t in tools}
            mems = {t: [] for t in tools}
            fails = {}
            for _ in range(a.runs):
                for t in tools:  # alternately, so that drift hits every tool alike
                    w, m, rc = timed(commands(t, source, scale, stl, a.layer_height, a.epsilon, tmp, a.jobs), tmp)
                    if rc:
                        fails[t] = rc
                    times[t].append(w)
                    mems[t].append(m)
            base = statistics.median(times["pointslice"])
            for t in tools:
                med = statistics.median(times[t])
                rows.append((name, tris, t, med, max(mems[t]), med / base, fails.get(t)))
    print(f"\nlambda {a.layer_height} mm; STL by OpenCascade at deflection {a.epsilon / 10:g} mm; median of {a.runs} runs")
    print(f"{'model':<10} {'triangles':>9} {'tool':<12} {'median s':>9} {'peak MiB':>9} {'peer/pointslice':>16}")
    for name, tris, t, med, mem, ratio, fail in rows:
        note = f"  (exit {fail})" if fail else ""
        print(f"{name:<10} {tris:>9,} {t:<12} {med:>9.2f} {mem:>9.0f} {ratio:>16.2f}{note}")
    print("\npointslice's time over the fastest peer's (the issue asks for at most 0.5)")
    for name in dict.fromkeys(r[0] for r in rows):
        mine = [r for r in rows if r[0] == name]
        ps = next(r[3] for r in mine if r[2] == "pointslice")
        peers = [r for r in mine if r[2] != "pointslice" and not r[6]]
        if peers:
            best = min(peers, key=lambda r: r[3])
            print(f"{name:<10} {ps / best[3]:>6.2f}  (fastest peer {best[2]}, {best[3]:.2f} s)")


if __name__ == "__main__":
    main()
