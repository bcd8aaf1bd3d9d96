"""Every surface model in ../shared/models against its exact section: one markdown table.

    python benchmarks/models.py [--models a,b,...] [--layers 40] [--z Z1,Z2] [--jobs 1] [--json FILE] [--cache DIR]

Each model is sliced at lambda 0.1 mm, eps 0.05 mm on ``--layers`` evenly spread planes
(only those planes: :func:`pointslice.evaluation.planes.slice_planes`) and each layer is
compared with the exact reference built from OpenCascade's face-by-face sections alone
(:mod:`pointslice.evaluation.reference`): the region distance and the curve distance
(:mod:`pointslice.evaluation.distances`). ``--jobs`` models run at once, each in one process.

Building the references is most of a check's time, and they depend on the model alone, so
``--cache DIR`` keeps each plane's reference in DIR, keyed by the model file's bytes, the
placement, z, the join tolerance and the source of the evaluation code that builds them: a
re-run after a change to the slicer re-checks every layer against the same references.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import re
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = ROOT.parent / "shared" / "models"
#: name -> (file or built-in name, scale)
MODELS = {
    "turbine": ("turbine.stp", 1.0),
    "spring": ("spring.igs", 1.0),
    "linkrods": ("linkrods.step", 20.0),
    "soapbox": ("soapbox.stp", 1.0),
    "bearing": ("bearing.iges", 1000.0),
    "hammer": ("hammer.iges", 0.005),
    "teapot": ("teapot", 1.0),
    "propeller": ("propeller.rle", 0.1),
    "bottle": ("occ_bottle.brep", 1.0),
    "screw": ("screw.step", 1.0),
    "lens": ("sunglasses_lens.igs", 1.0),
}
LAYER_HEIGHT, EPSILON = 0.1, 0.05


def _kind(shape):
    """'solid' (every face in a solid), 'shell' or 'faces' (loose faces)."""
    from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID
    from OCP.TopExp import TopExp_Explorer

    def some(kind, avoid=None):
        ex = TopExp_Explorer(shape, kind, avoid) if avoid is not None else TopExp_Explorer(shape, kind)
        return ex.More()

    if some(TopAbs_SOLID) and not some(TopAbs_FACE, TopAbs_SOLID):
        return "solid"
    return "shell" if some(TopAbs_SHELL) else "faces"


class CachedSections:
    """``reference(z, join)`` from a folder of pickles, built by ExactSections on a miss."""

    def __init__(self, folder, shape, path, model):
        self.folder, self.shape = Path(folder), shape
        self.folder.mkdir(parents=True, exist_ok=True)
        h = hashlib.sha1()
        h.update(path.read_bytes() if path.exists() else model.source.encode())
        h.update(repr((float(model.scale), [float(v) for v in model.translate])).encode())
        import pointslice.evaluation as ev

        for f in sorted(Path(ev.__file__).parent.glob("*.py")):
            h.update(f.read_bytes())
        self.key = h.hexdigest()[:16]
        self._sections = None

    def reference(self, z, join):
        f = self.folder / f"{self.key}-{hashlib.sha1(repr((float(z), float(join))).encode()).hexdigest()[:16]}.pkl"
        if f.exists():
            return pickle.loads(f.read_bytes())
        if self._sections is None:
            from pointslice.evaluation.reference import ExactSections

            self._sections = ExactSections(self.shape)
        ref = self._sections.reference(z, join)
        tmp = f.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(pickle.dumps(ref))
        os.replace(tmp, f)
        return ref


def run_model(name, layers, heights=None, cache=None):
    """Slice and check one model; a dict of its row and its per-layer figures."""
    from pointslice.evaluation.accuracy import exact_statistics, placed_file_shape, surfaces_to_shape
    from pointslice.evaluation.planes import slice_planes
    from pointslice.params import SliceParams

    src, scale = MODELS[name]
    path = MODELS_DIR / src
    model = str(path) if path.exists() else src
    t0 = time.perf_counter()
    res = slice_planes(model, SliceParams(LAYER_HEIGHT, EPSILON, jobs=1), count=layers, scale=scale, heights=heights)
    t1 = time.perf_counter()
    shape = placed_file_shape(res) if path.exists() else surfaces_to_shape(res.model)
    sections = CachedSections(cache, shape, path, res.model) if cache else None
    stats = exact_statistics(res, shape, sections=sections)
    t2 = time.perf_counter()
    skipped = sum(int(m.group(1)) for w in res.warnings for m in [re.search(r"skipped (\d+) face", w)] if m)
    return {
        "model": name, "file": src, "scale": scale, "kind": _kind(shape),
        "layers": len(stats.layers) - len(stats.incomplete), "planes": len(res.layers), "skipped_faces": skipped,
        "incomplete": list(stats.incomplete),
        "open_contours": sum(r.open_contours for r in stats.layers),
        "curve": asdict(stats.curve), "region": asdict(stats.region),
        "slice_s": t1 - t0, "check_s": t2 - t1, "warnings": list(res.warnings),
        "per_layer": [asdict(r) for r in stats.layers],
    }


def table(rows):
    eps = EPSILON
    out = ["| model | kind | layers checked (left out) | skipped faces | open contours | region distance worst (eps) "
           "| curve distance 99th pct (eps) | curve distance worst (eps) | layers with curve distance <= eps "
           "| seconds (slice + check) |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        scale = f" x{r['scale']:g}" if r["scale"] != 1 else ""
        n_ok = round(r["curve"]["within_eps"] * r["layers"])
        out.append(
            f"| {r['file']}{scale} | {r['kind']} | {r['layers']}{f' ({len(incomplete)})' if (incomplete := r['incomplete']) else ''} "
            f"| {r['skipped_faces']} | {r['open_contours']} "
            f"| {r['region']['worst'] / eps:.3f} | {r['curve']['p99'] / eps:.3f} | {r['curve']['worst'] / eps:.3f} "
            f"| {n_ok} of {r['layers']} | {r['slice_s']:.0f} + {r['check_s']:.0f} |")
    return "\n".join(out)


def worst_layers(rows, count=3):
    eps = EPSILON
    lines = []
    for r in rows:
        worst = sorted((x for x in r["per_layer"] if not x["reference_incomplete"]),
                       key=lambda x: -max(x["curve"], x["region"]))[:count]
        shown = "; ".join(f"z {x['z']:.2f}: curve {x['curve'] / eps:.2f}, region {x['region'] / eps:.2f}" for x in worst)
        lines.append(f"- {r['file']}: {shown}")
        if r["incomplete"]:
            lines.append(f"  - left out (OpenCascade's section of the solid not closed): z "
                         f"{', '.join(f'{z:.2f}' for z in r['incomplete'])}")
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", default=",".join(MODELS), help=f"comma-separated, of {', '.join(MODELS)}")
    ap.add_argument("--layers", type=int, default=40, help="evenly spread layers per model (default 40)")
    ap.add_argument("--z", help="comma-separated heights (mm): only the planes nearest these (overrides --layers)")
    ap.add_argument("--jobs", type=int, default=1, help="models at once (default 1)")
    ap.add_argument("--json", help="also write every layer's figures here")
    ap.add_argument("--cache", help="keep the exact references in this folder (see above)")
    args = ap.parse_args(argv)
    names = [n.strip() for n in args.models.split(",") if n.strip()]
    bad = [n for n in names if n not in MODELS]
    if bad:
        ap.error(f"unknown model(s) {bad}; known: {', '.join(MODELS)}")
    heights = [float(v) for v in args.z.split(",")] if args.z else None
    rows = []
    if args.jobs <= 1:
        for n in names:
            rows.append(run_model(n, args.layers, heights, args.cache))
            print(f"{n}: {rows[-1]['slice_s'] + rows[-1]['check_s']:.0f} s", file=sys.stderr)
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(run_model, names, [args.layers] * len(names), [heights] * len(names),
                                 [args.cache] * len(names)))
    print(f"lambda {LAYER_HEIGHT} mm, eps {EPSILON} mm, {args.layers} evenly spread layers per model\n")
    print(table(rows))
    print("\nWorst layers (eps):\n")
    print(worst_layers(rows))
    for r in rows:
        for w in r["warnings"]:
            print(f"\nwarning ({r['file']}): {w}")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
