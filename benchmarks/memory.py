"""Peak memory against model size: spheres of growing radius at a fixed eps.

The cloud grows with the square of the radius; peak memory should stay flat, because points
are sampled and sliced a chunk of layers at a time. Each size runs in a fresh process.

Usage: python benchmarks/memory.py [--radii 5,10,20] [--epsilon 0.05] [--layer-height 0.1]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def one(radius, eps, lam, jobs, chunk=None):
    from pointslice import slice_model
    from pointslice.model import sphere

    t0 = time.perf_counter()
    r = slice_model(sphere(radius), layer_height=lam, epsilon=eps, jobs=jobs, **({"chunk_points": chunk} if chunk else {}))
    wall = time.perf_counter() - t0
    peak = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
    return {"radius": radius, "points": r.n_points, "layers": len(r.layers), "wall_s": wall, "peak_mib": peak / 1024}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radii", default="5,10,20")
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--layer-height", type=float, default=0.1)
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--chunk-points", type=int, default=None, help="points sampled per chunk (default SliceParams')")
    ap.add_argument("--one", type=float, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.one:
        print(json.dumps(one(a.one, a.epsilon, a.layer_height, a.jobs, a.chunk_points)))
        return
    print(f"eps {a.epsilon} mm, lambda {a.layer_height} mm, jobs {a.jobs}, chunk {a.chunk_points or 'default'}")
    print(f"{'radius':>7} {'points':>12} {'layers':>7} {'wall s':>8} {'peak MiB':>9}")
    for rad in (float(x) for x in a.radii.split(",")):
        out = subprocess.run([sys.executable, __file__, "--one", str(rad), "--epsilon", str(a.epsilon),
                              "--layer-height", str(a.layer_height), "--jobs", str(a.jobs)]
                             + (["--chunk-points", str(a.chunk_points)] if a.chunk_points else []),
                             capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        print(f"{r['radius']:>7g} {r['points']:>12,} {r['layers']:>7} {r['wall_s']:>8.2f} {r['peak_mib']:>9.0f}")


if __name__ == "__main__":
    main()
