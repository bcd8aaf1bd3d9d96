"""Benchmark the pipeline: points, layers, contours, control points, time per stage, peak memory.

Usage: python benchmarks/run.py [MODEL[@SCALE] ...] [--jobs N] [--layer-height L] [--epsilon E]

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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=DEFAULT_MODELS)
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--layer-height", type=float, default=0.1)
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--refine", default="plane")
    ap.add_argument("--json", help="also write the rows to this file")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    args = ap.parse_args()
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
