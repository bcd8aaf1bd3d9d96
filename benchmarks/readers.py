"""pointslice's printer files read by other programs (issue 14): G-code through gcodeparser,
a screenshot of PrusaSlicer's G-code viewer under Xvfb, and SL1 masks against PrusaSlicer's
own ``--export-sla`` of the same part.

Usage (each part is skipped, saying so, where its program is missing)::

    python benchmarks/readers.py gcode FILE.gcode [--profile generic-fdm]
    python benchmarks/readers.py view FILE.gcode OUT.png
    python benchmarks/readers.py sl1 WORKDIR        # makes an L prism, slices it both ways

The G-code checks use gcodeparser (``pip install gcodeparser``), a parser written by others,
so a mistake shared by the writer and a parser of ours cannot hide.
"""

from __future__ import annotations

import argparse
import configparser
import io
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np

MIN_TRAVEL = 2.0  # mm: a travel longer than this must be retracted (issue 14)


# ---------------------------------------------------------------------------- G-code


def gcode_moves(path):
    """Walk a G-code file with gcodeparser: (moves, state) where moves is an (n, 7) array of
    x0, y0, x1, y1, z, e, retracted-before-move (arcs by their chords) and state the
    temperatures and fan seen."""
    from gcodeparser import parse_gcode_lines

    x = y = z = 0.0
    relative_e = False
    retracted = False
    rows, temps, fans, bad_e = [], {}, [], 0
    first_z = None
    with open(path) as fh:
        for g in parse_gcode_lines(fh):
            c = g.command_str
            p = g.params
            if c == "M83":
                relative_e = True
            elif c == "M82":
                relative_e = False
            elif c in ("M104", "M109", "M140", "M190") and "S" in p:
                temps.setdefault(c, float(p["S"]))
            elif c == "M106":
                fans.append((z, float(p.get("S", 255)), len(rows)))
            elif c in ("G0", "G1", "G2", "G3"):
                # an arc (G2/G3) counts by its chord: what matters here is where it ends (a
                # travel after it starts there) and its E; its bulge lies within the layer's
                # walls, which tests/test_gcode.py follows arc by arc
                nx, ny, nz = float(p.get("X", x)), float(p.get("Y", y)), float(p.get("Z", z))
                e = float(p.get("E", 0.0))
                if not relative_e and "E" in p:
                    bad_e += 1  # absolute E is not what pointslice writes; counted, not followed
                moved = (nx, ny) != (x, y)
                if not moved and e < 0:
                    retracted = True
                elif not moved and e > 0 and retracted:
                    retracted = False  # the un-retract (prime)
                elif moved:
                    if e > 0 and first_z is None:
                        first_z = nz
                    rows.append((x, y, nx, ny, nz, e, retracted))
                x, y, z = nx, ny, nz
    return np.array(rows, float).reshape(-1, 7), {"temps": temps, "fans": fans, "first_z": first_z, "absolute_e": bad_e}


def check_gcode(path, prof):
    """The issue-14 checks as a dict of name -> (ok, detail)."""
    from pointslice.export.gcode import bead_area

    m, st = gcode_moves(path)
    ext = m[m[:, 5] > 0]
    trav = m[m[:, 5] == 0]
    neg = m[m[:, 5] < 0]
    bv = prof.build_volume
    xy = np.vstack([ext[:, 0:2], ext[:, 2:4]])
    lo, hi = xy.min(0), xy.max(0)
    length = np.hypot(ext[:, 2] - ext[:, 0], ext[:, 3] - ext[:, 1])
    tl = np.hypot(trav[:, 2] - trav[:, 0], trav[:, 3] - trav[:, 1])
    long_t = tl > MIN_TRAVEL
    fil = np.pi * (prof.filament_diameter / 2) ** 2
    ratio = ext[:, 5] / np.maximum(length, 1e-12)
    # expected E per mm at the first layer and at the others
    exp_first = bead_area(prof.extrusion_width, prof.first_layer_height) / fil
    first = ext[:, 4] <= st["first_z"] + 1e-6 if st["first_z"] is not None else np.zeros(len(ext), bool)
    out = {
        "moves": (True, f"{len(m)} moves, {len(ext)} extrusions, {len(trav)} travels, mean extrusion {length.mean():.3f} mm"),
        "inside bed": (bool(np.all(lo >= 0) and np.all(hi <= np.asarray(bv[:2]))),
                       f"x {lo[0]:.2f}..{hi[0]:.2f}, y {lo[1]:.2f}..{hi[1]:.2f} on a {bv[0]:g} x {bv[1]:g} bed"),
        "centred": (bool(np.allclose((lo + hi) / 2, prof.bed_centre, atol=1.0)),
                    f"centre ({(lo[0] + hi[0]) / 2:.2f}, {(lo[1] + hi[1]) / 2:.2f}) vs bed centre {prof.bed_centre}"),
        "E monotone": (len(neg) == 0 and st["absolute_e"] == 0,
                       f"{len(neg)} moving negative-E moves, {st['absolute_e']} absolute-E moves"),
        "travels retracted": (bool(np.all(trav[long_t, 6] > 0)),
                              f"{int(long_t.sum())} travels > {MIN_TRAVEL:g} mm, {int((trav[long_t, 6] == 0).sum())} not retracted"),
        "first layer": (st["first_z"] is not None and abs(st["first_z"] - prof.first_layer_height) < 1e-4,
                        f"first extrusion at Z {st['first_z']} (profile {prof.first_layer_height:g})"),
        "E per mm, first layer": (bool(np.allclose(np.median(ratio[first]), exp_first, rtol=0.02)) if first.any() else False,
                                  f"median {np.median(ratio[first]) if first.any() else float('nan'):.5f}, "
                                  f"expected {exp_first:.5f} (bead {prof.extrusion_width:g} x {prof.first_layer_height:g})"),
        "temperatures": (st["temps"].get("M104") == prof.nozzle_temperature and st["temps"].get("M140") == prof.bed_temperature,
                         f"{st['temps']}"),
        "fan": _fan_check(m, st, prof),
    }
    if (~first).any():
        layer_h = np.diff(np.unique(np.round(ext[:, 4], 4)))
        h = float(np.median(layer_h)) if len(layer_h) else prof.layer_height
        exp = bead_area(prof.extrusion_width, h) / fil
        out["E per mm, other layers"] = (bool(np.allclose(np.median(ratio[~first]), exp, rtol=0.02)),
                                         f"median {np.median(ratio[~first]):.5f}, expected {exp:.5f} (layer {h:g})")
    return out


def _fan_check(m, st, prof):
    """The fan comes on after the first ``disable_fan_first_layers`` layers, at the profile's
    speed: every extrusion before the first M106 lies in those layers."""
    if not st["fans"]:
        return prof.fan_speed == 0, "no M106"
    _, s, n = st["fans"][0]
    zs = np.unique(np.round(m[m[:, 5] > 0, 4], 4))
    before = np.unique(np.round(m[:n][m[:n, 5] > 0, 4], 4))
    ok = len(before) == prof.disable_fan_first_layers and abs(s - round(prof.fan_speed * 2.55)) < 1
    return ok, f"M106 S{s:g} after {len(before)} layer(s) (Z {before.max() if len(before) else None}) of {len(zs)}"


# ---------------------------------------------------------------------------- viewer


def viewer_screenshot(gcode, png, wait=40, keys=""):
    """Open ``gcode`` in PrusaSlicer's G-code viewer under Xvfb and save the screen, after
    pressing ``keys`` (xdotool names: ``1`` is the top view, ``z`` zooms to the bed)."""
    exe = shutil.which("prusa-gcodeviewer") or shutil.which("prusa-slicer")
    if exe is None or shutil.which("xvfb-run") is None:
        return "skipped: needs prusa-slicer and xvfb"
    # imagemagick's import where present, else Pillow's ImageGrab (on $DISPLAY)
    grab = (f"import -window root '{png}'" if shutil.which("import") else
            f"'{sys.executable}' -c \"from PIL import ImageGrab; ImageGrab.grab(xdisplay=None).save('{png}')\"")
    args = f'"{exe}" "{gcode}"' if exe.endswith("gcodeviewer") else f'"{exe}" --gcodeviewer "{gcode}"'
    # without a window manager the window opens small at the corner: xdotool (where present)
    # fills the screen with it; the screen is saved as it is, dialogs included
    fit = ("w=$(xdotool search --onlyvisible --name 'G-code' | tail -1); "
           "[ -n \"$w\" ] && xdotool windowmove $w 0 0 windowsize $w 1600 1000; sleep 8; "
           + (f"xdotool mousemove 700 500 click 1 key --delay 500 {keys}; sleep 5; " if keys else "")
           if shutil.which("xdotool") else "")
    script = f"{args} & pid=$!; sleep {wait}; {fit}{grab}; kill $pid; wait $pid 2>/dev/null; true"
    # else a 'language en failed' dialog; where the system lacks the locale, one built by
    # `localedef -i en_US -f UTF-8 DIR/en_US.UTF-8` is found with LOCPATH=DIR
    env = {**os.environ, "LANG": "en_US.UTF-8", "LC_ALL": "en_US.UTF-8"}
    subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1600x1000x24", "sh", "-c", script],
                   timeout=wait + 120, check=False, capture_output=True, env=env)
    return str(png) if Path(png).exists() else "no screenshot"


# ---------------------------------------------------------------------------- SL1


def l_prism(workdir):
    """An L-shaped prism (30 x 20 mm foot, arms 8 mm, 5 mm tall) as STEP (for pointslice) and
    STL (for PrusaSlicer): asymmetric in x and in y, so a mirror or a swap shows."""
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace, BRepBuilderAPI_MakePolygon
    from OCP.BRepMesh import BRepMesh_IncrementalMesh
    from OCP.BRepPrimAPI import BRepPrimAPI_MakePrism
    from OCP.gp import gp_Pnt, gp_Vec
    from OCP.STEPControl import STEPControl_AsIs, STEPControl_Writer
    from OCP.StlAPI import StlAPI_Writer

    pts = [(0, 0), (30, 0), (30, 8), (8, 8), (8, 20), (0, 20)]
    poly = BRepBuilderAPI_MakePolygon()
    for x, y in pts:
        poly.Add(gp_Pnt(x, y, 0))
    poly.Close()
    solid = BRepPrimAPI_MakePrism(BRepBuilderAPI_MakeFace(poly.Wire()).Face(), gp_Vec(0, 0, 5)).Shape()
    step, stl = Path(workdir) / "lprism.step", Path(workdir) / "lprism.stl"
    w = STEPControl_Writer()
    w.Transfer(solid, STEPControl_AsIs)
    w.Write(str(step))
    BRepMesh_IncrementalMesh(solid, 0.01, False, 0.5, True)
    StlAPI_Writer().Write(solid, str(stl))
    return step, stl


def read_sl1(path):
    """(config dict, list of (h, w) uint8 masks in layer order) of an SL1 archive."""
    from PIL import Image

    with zipfile.ZipFile(path) as z:
        cfg = configparser.ConfigParser()
        cfg.read_string("[x]\n" + z.read("config.ini").decode())
        names = sorted(n for n in z.namelist() if n.endswith(".png") and "/" not in n)
        masks = [np.asarray(Image.open(io.BytesIO(z.read(n))).convert("L")) for n in names]
    return dict(cfg["x"]), masks


def mask_stats(mask):
    """(lit pixels, centroid row, centroid column, second moments) of a mask (grey > 127)."""
    r, c = np.nonzero(mask > 127)
    if len(r) == 0:
        return 0, np.nan, np.nan
    return len(r), r.mean(), c.mean()


def iou(a, b):
    a, b = a > 127, b > 127
    return (a & b).sum() / max((a | b).sum(), 1)


def compare_sl1(workdir):
    """Slice the L prism with PrusaSlicer and pointslice; a table of the differences."""
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    if shutil.which("prusa-slicer") is None:
        return "skipped: prusa-slicer is not installed"
    from pointslice.export.profiles import BUILTIN

    prof = BUILTIN["prusa-sl1"]
    step, stl = l_prism(workdir)
    ps = workdir / "ps.sl1"
    subprocess.run(["prusa-slicer", "--export-sla", "--layer-height", "0.1", "--initial-layer-height", "0.1",
                    "--no-supports-enable", "--no-pad-enable",
                    # the prusa-sl1 profile's display (PrusaSlicer's default is 120 x 68 mm)
                    "--display-width", f"{prof.display_size[0]:g}", "--display-height", f"{prof.display_size[1]:g}",
                    "--display-pixels-x", str(prof.display_pixels[0]), "--display-pixels-y", str(prof.display_pixels[1]),
                    "--bed-shape", f"0x0,{prof.display_size[0]:g}x0,{prof.display_size[0]:g}x{prof.display_size[1]:g},0x{prof.display_size[1]:g}",
                    "--display-orientation", prof.display_orientation,
                    "--display-mirror-x" if prof.display_mirror_x else "--no-display-mirror-x",
                    "--display-mirror-y" if prof.display_mirror_y else "--no-display-mirror-y",
                    "-o", str(ps), str(stl)],
                   check=True, capture_output=True, timeout=300)
    subprocess.run([sys.executable, "-m", "pointslice.cli", "slice", str(step), "-o", str(workdir / "pt"),
                    "--format", "sl1", "--profile", "prusa-sl1", "--layer-height", "0.1", "--jobs", "1"],
                   check=True, capture_output=True, timeout=600)
    pt = next((workdir / "pt").glob("*.sl1"))
    cfg_a, ma = read_sl1(ps)
    cfg_b, mb = read_sl1(pt)
    rows = [("layers", len(ma), len(mb)), ("image (rows x cols)", ma[0].shape, mb[0].shape)]
    k = len(ma) // 2
    kb = min(len(mb) - 1, k)
    sa, sb = mask_stats(ma[k]), mask_stats(mb[kb])
    rows += [("lit pixels, middle layer", sa[0], sb[0]),
             ("centroid row", f"{sa[1]:.1f}", f"{sb[1]:.1f}"), ("centroid column", f"{sa[2]:.1f}", f"{sb[2]:.1f}")]
    same = ma[k].shape == mb[kb].shape
    if same:
        # IoU as written, and after each mirror: the best one says which convention differs
        cand = {"as written": mb[kb], "rows flipped": mb[kb][::-1], "columns flipped": mb[kb][:, ::-1],
                "both flipped": mb[kb][::-1, ::-1]}
        for name, m in cand.items():
            rows.append((f"IoU {name}", "", f"{iou(ma[k], m):.4f}"))
        # shift the part's centroid onto PrusaSlicer's (both centre the part, within a pixel)
        dr, dc = int(round(sa[1] - sb[1])), int(round(sa[2] - sb[2]))
        rows.append(("IoU after centroid shift", f"({dr}, {dc}) px", f"{iou(ma[k], np.roll(mb[kb], (dr, dc), (0, 1))):.4f}"))
    for key in sorted(set(cfg_a) | set(cfg_b)):
        a, b = cfg_a.get(key, "-"), cfg_b.get(key, "-")
        if key in ("filecreationtimestamp",):
            continue
        rows.append((f"config.ini {key}", a, b))
    return rows


def _table(rows, head=("", "PrusaSlicer", "pointslice")):
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="what", required=True)
    g = sub.add_parser("gcode")
    g.add_argument("file")
    g.add_argument("--profile", default=None)
    v = sub.add_parser("view")
    v.add_argument("file")
    v.add_argument("png")
    v.add_argument("--wait", type=int, default=40)
    v.add_argument("--keys", default="", help="keys to press first, e.g. '1 z' (top view, zoom to the bed)")
    s = sub.add_parser("sl1")
    s.add_argument("workdir")
    a = ap.parse_args(argv)
    if a.what == "gcode":
        from pointslice.export.profiles import load_profile

        res = check_gcode(a.file, load_profile(a.profile))
        print(_table([(k, "ok" if ok else "FAIL", d) for k, (ok, d) in res.items()], ("check", "result", "detail")))
        return 0 if all(ok for ok, _ in res.values()) else 1
    if a.what == "view":
        print(viewer_screenshot(a.file, a.png, a.wait, a.keys))
        return 0
    rows = compare_sl1(a.workdir)
    print(rows if isinstance(rows, str) else _table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
