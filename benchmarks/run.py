"""Benchmark the pipeline: points, layers, contours, control points, time per stage, peak memory.

Usage: python benchmarks/run.py [MODEL[@SCALE] ...] [--jobs N] [--layer-height L] [--epsilon E]
       python benchmarks/run.py --startup [MODEL[@SCALE]]   (fixed costs, by part; default the propeller x0.1)

MODEL is a built-in name or a file; ``@SCALE`` scales it (``../shared/models/propeller.rle@0.1``).

Each model runs in a fresh subprocess so that its peak memory (the largest resident set of
the process and its workers) is its own.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

DEFAULT_MODELS = ["teapot", "sphere"]


def measure(model, jobs, layer_height, epsilon, refine):
    import numpy as np

    from pointslice import slice_model

    name, _, scale = model.partition("@")
    t0 = time.perf_counter()
    r = slice_model(name, layer_height=layer_height, epsilon=epsilon, jobs=jobs, refine=refine,
                    scale=float(scale or 1.0))
    wall = time.perf_counter() - t0
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    per_layer = [len(layer.contours) for layer in r.layers]
    contours = [c for layer in r.layers for c in layer.contours]
    return {
        "model": model.rsplit("/", 1)[-1],
        "points": r.n_points,
        "layers": len(r.layers),
        "contours": len(contours),
        "open": sum(not c.closed for c in contours),
        "empty_layers": sum(n == 0 for n in per_layer),
        "samples": sum(c.n_samples for c in contours),
        "control_points": sum(c.n_control for c in contours),
        "wall_s": wall,
        "ms_per_layer": 1000 * wall / max(len(r.layers), 1),
        "stages": r.times,
        "peak_mib": max(own, kids) / 1024,
        "contours_per_layer": np.bincount(per_layer).tolist(),
    }


STARTUP_MODEL = "../shared/models/propeller.rle@0.1"

#: One fresh process, timing each start-up step in the order the CLI takes them.
STARTUP_PARTS = r"""
import sys, time, json
t = [time.perf_counter()]
marks = {}
def mark(name):
    t.append(time.perf_counter()); marks[name] = t[-1] - t[-2]
import numpy, numba, scipy, shapely  # noqa
mark("import numpy, numba, scipy, shapely")
import pointslice.api, pointslice.cli  # noqa
mark("import pointslice")
from pathlib import Path
name, scale = sys.argv[1], float(sys.argv[2])
shape = None
if Path(name).suffix.lower() in (".step", ".stp", ".iges", ".igs", ".brep", ".rle"):
    from pointslice.model import occ
    mark("import OpenCascade (OCP)")
    shape = occ.read_shape(Path(name))
    mark("OpenCascade reading")
    surfaces, _ = occ.shape_to_surfaces(shape, name, [])
    mark("conversion to NURBS")
from pointslice.api import prepare, warm_up
from pointslice.params import SliceParams
params = SliceParams()
model, params, plan, bbox, z, _ = prepare(name, params, scale)
mark("load again, place and plan the sampling")
warm_up()
mark("numba kernels from the cache")
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
pool = ProcessPoolExecutor(params.workers, mp_context=mp.get_context("fork"))
list(pool.map(abs, range(params.workers)))
pool.shutdown()
mark(f"process pool ({params.workers} workers) start and stop")
print(json.dumps(marks))
"""


def _wall(cmd, env=None, cwd=None):
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, env=env, cwd=cwd)
    return time.perf_counter() - t0


def startup(model, runs=3):
    """Print the fixed costs of the CLI on ``model``: the interpreter, the imports, OpenCascade's
    reading and the conversion, the numba kernels, the pool; then the whole CLI warm, and on a
    first run (an empty numba cache, as after pip install)."""
    import os
    import statistics
    import tempfile

    name, _, scale = model.partition("@")
    scale = scale or "1"
    parts = {}
    for _ in range(runs):
        out = subprocess.run([sys.executable, "-c", STARTUP_PARTS, name, scale], check=True, capture_output=True,
                             text=True)
        for k, v in json.loads(out.stdout.strip().splitlines()[-1]).items():
            parts.setdefault(k, []).append(v)
    interp = statistics.median(_wall([sys.executable, "-S", "-c", "pass"]) for _ in range(runs))
    site = statistics.median(_wall([sys.executable, "-c", "pass"]) for _ in range(runs))
    helps = statistics.median(_wall([sys.executable, "-m", "pointslice", "--help"]) for _ in range(runs))
    print(f"start-up of the CLI on {model} (median of {runs} fresh processes, wall s)")
    print(f"{'part':<46} {'s':>7}")
    print(f"{'interpreter (python -S -c pass)':<46} {interp:>7.3f}")
    print(f"{'site and the editable install (python -c pass)':<46} {site - interp:>7.3f}")
    for k, v in parts.items():
        print(f"{k:<46} {statistics.median(v):>7.3f}")
    print(f"{'pointslice --help (whole process)':<46} {helps:>7.3f}")
    with tempfile.TemporaryDirectory() as tmp:
        cli = [sys.executable, "-m", "pointslice", "slice", name, "--scale", scale, "-o", str(Path(tmp) / "out")]
        env = {**os.environ, "NUMBA_CACHE_DIR": str(Path(tmp) / "numba")}
        first = _wall(cli, env)  # an empty numba cache: every kernel compiles, as after pip install
        warm_own = statistics.median(_wall(cli, env) for _ in range(runs))
        warm = statistics.median(_wall(cli) for _ in range(runs))
    print(f"{'whole slice, warm':<46} {warm:>7.3f}")
    print(f"{'whole slice, first run (empty numba cache)':<46} {first:>7.3f}  ({first / warm_own:.2f} x its warm "
          f"run, {warm_own:.3f} s)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=DEFAULT_MODELS)
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--layer-height", type=float, default=0.1)
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--refine", default="plane")
    ap.add_argument("--json", help="also write the rows to this file")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    ap.add_argument("--startup", action="store_true", help="fixed costs of the CLI by part (on the first MODEL)")
    args = ap.parse_args()
    if args.startup:
        startup(args.models[0] if args.models != DEFAULT_MODELS else STARTUP_MODEL)
        return
    if args.one:
        print(json.dumps(measure(args.one, args.jobs, args.layer_height, args.epsilon, args.refine)))
        return
    rows = []
    for m in args.models:
        cmd = [sys.executable, __file__, "--one", m, "--jobs", str(args.jobs), "--layer-height",
               str(args.layer_height), "--epsilon", str(args.epsilon), "--refine", args.refine]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode:
            print(f"{m}: failed: {proc.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
            continue
        rows.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    head = (f"{'model':<20} {'points':>11} {'layers':>6} {'contours':>8} {'open':>4} {'empty':>5} "
            f"{'samples':>9} {'ctrl pts':>8} {'sampling':>8} {'layers':>7} {'curves':>7} "
            f"{'boundary':>8} {'fit':>6} {'wall s':>7} {'ms/layer':>8} {'peak MiB':>8}")
    print(f"lambda {args.layer_height} mm, eps {args.epsilon} mm, refine {args.refine}, jobs {args.jobs or 'all'}"
          " (stage times are CPU seconds summed over workers)")
    print(head)
    print("-" * len(head))
    for r in rows:
        s = r["stages"]
        print(f"{r['model']:<20} {r['points']:>11,} {r['layers']:>6} {r['contours']:>8} {r['open']:>4} "
              f"{r['empty_layers']:>5} {r['samples']:>9,} {r['control_points']:>8,} {s['sampling']:>8.2f} "
              f"{s['layers']:>7.2f} {s['curves']:>7.2f} {s['boundary']:>8.2f} {s['fit']:>6.2f} "
              f"{r['wall_s']:>7.2f} {r['ms_per_layer']:>8.2f} {r['peak_mib']:>8.0f}")
    print()
    for r in rows:
        hist = ", ".join(f"{n} contours: {c} layers" for n, c in enumerate(r["contours_per_layer"]) if c)
        print(f"{r['model']}: {hist}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
