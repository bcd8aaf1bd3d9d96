"""Scaling: time, peak memory and throughput against the point count.

Spheres of radius 5, 10, 20, 40, 80 mm (eps 0.05) and the teapot at eps 0.05, 0.025, 0.0125
(lambda 0.1 mm throughout). Each case runs in a fresh process (its peak memory is its own: the
largest resident set of the process or any worker). Throughput per core is the points sampled
per CPU second of the slice (user + system, summed over the process and its workers, the imports
left out); layers per second are over the slice's wall time.

A case whose estimated point count (the sampling plan's bound, from the bounding box alone) is
above ``--max-points`` is not run: the table gives its estimate from the largest measured
case's CPU seconds per point instead, marked "est".

Usage: python benchmarks/scaling.py [--radii 5,10,20,40,80] [--teapot-eps 0.05,0.025,0.0125]
                                    [--jobs 0] [--max-points 1e8]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time


def measure(model, eps, jobs, radius=None):
    from pointslice import slice_model
    from pointslice.model.builtin import sphere

    source = sphere(radius) if radius is not None else model
    before = resource.getrusage(resource.RUSAGE_SELF)  # the imports are not the slice's work
    t0 = time.perf_counter()
    r = slice_model(source, layer_height=0.1, epsilon=eps, jobs=jobs)
    wall = time.perf_counter() - t0
    own, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    cpu = own.ru_utime + own.ru_stime - before.ru_utime - before.ru_stime + kids.ru_utime + kids.ru_stime
    return {"points": r.n_points, "layers": len(r.layers), "wall_s": wall, "cpu_s": cpu,
            "peak_mib": max(own.ru_maxrss, kids.ru_maxrss) / 1024, "stages": r.times}


def estimate_points(model, eps, radius=None):
    from pointslice.api import estimate_work
    from pointslice.model import load_model
    from pointslice.model.builtin import sphere
    from pointslice.params import SliceParams

    m = load_model(sphere(radius) if radius is not None else model)
    est = estimate_work(m, SliceParams(layer_height=0.1, epsilon=eps))
    return est.n_points, est.n_layers


def child(args):
    kind, value, eps, jobs = args
    radius = float(value) if kind == "sphere" else None
    model = None if kind == "sphere" else value
    if jobs == "estimate":
        n, k = estimate_points(model, float(eps), radius)
        return {"est_points": n, "layers": k}
    return measure(model, float(eps), int(jobs), radius)


def run_child(kind, value, eps, jobs):
    cmd = [sys.executable, __file__, "--child", kind, str(value), str(eps), str(jobs)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(f"{kind} {value} eps {eps}: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radii", default="5,10,20,40,80")
    ap.add_argument("--teapot-eps", default="0.05,0.025,0.0125")
    ap.add_argument("--jobs", type=int, default=0)
    ap.add_argument("--max-points", type=float, default=1e8, help="estimate, do not run, cases above this")
    ap.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child)))
        return
    cases = [("sphere", r, 0.05) for r in a.radii.split(",") if r] + \
            [("teapot", "teapot", e) for e in a.teapot_eps.split(",") if e]
    cores = a.jobs or os.cpu_count() or 1
    rows = []
    for kind, value, eps in cases:
        est = run_child(kind, value, eps, "estimate")
        row = {"case": f"sphere r {value}" if kind == "sphere" else f"teapot eps {eps}", "est": est}
        if est["est_points"] <= a.max_points:
            row.update(run_child(kind, value, eps, a.jobs))
        rows.append(row)
    measured = [r for r in rows if "wall_s" in r]
    # CPU s per point and per layer from the largest measured case, for the estimates
    ref = max(measured, key=lambda r: r["points"]) if measured else None
    print(f"lambda 0.1 mm, jobs {a.jobs or 'all'} ({cores} cores); points: sampled (est: the plan's bound); "
          "CPU s summed over workers")
    head = (f"{'case':<20} {'est points':>12} {'points':>12} {'layers':>6} {'wall s':>8} {'CPU s':>8} "
            f"{'peak MiB':>8} {'Mpts/s/core':>11} {'layers/s':>8} {'CPU ns/pt':>9}")
    print(head)
    print("-" * len(head))
    for r in rows:
        e = r["est"]
        if "wall_s" in r:
            tput = r["points"] / r["cpu_s"] / 1e6
            print(f"{r['case']:<20} {e['est_points']:>12,.0f} {r['points']:>12,} {r['layers']:>6} {r['wall_s']:>8.2f} "
                  f"{r['cpu_s']:>8.2f} {r['peak_mib']:>8.0f} {tput:>11.2f} {r['layers'] / r['wall_s']:>8.1f} "
                  f"{1e9 * r['cpu_s'] / r['points']:>9.0f}")
        elif ref is not None:
            # measured points run below the plan's bound: scale by the reference's ratio
            pts = e["est_points"] * ref["points"] / ref["est"]["est_points"]
            cpu = pts * ref["cpu_s"] / ref["points"]
            print(f"{r['case']:<20} {e['est_points']:>12,.0f} {pts:>12,.0f} {e['layers']:>6} "
                  f"{cpu / cores:>8.0f} {cpu:>8.0f} {'':>8} {'':>11} {'':>8} {'':>9}  est (not run)")
    spheres = [r for r in measured if r["case"].startswith("sphere")]
    if len(spheres) > 1:
        lo, hi = min(spheres, key=lambda r: r["points"]), max(spheres, key=lambda r: r["points"])
        print(f"\nfrom {lo['case']} to {hi['case']}: points x{hi['points'] / lo['points']:.1f}, "
              f"CPU s x{hi['cpu_s'] / lo['cpu_s']:.1f}, peak memory {lo['peak_mib']:.0f} -> {hi['peak_mib']:.0f} MiB "
              f"({100 * (hi['peak_mib'] / lo['peak_mib'] - 1):+.0f}%)")


if __name__ == "__main__":
    main()
