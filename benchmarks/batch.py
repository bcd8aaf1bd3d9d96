"""Benchmark ``pointslice batch``: all of shared/models as one batch, locally and on Dask.

Usage: python benchmarks/batch.py [--configs local1,local2,dask2] [--layer-height L] [--epsilon E]
                                  [--root DIR] [--models DIR] [--cores 64 --parts 10000]
       python benchmarks/batch.py --slabs MODEL [--slab-epsilon 0.0125] [--slab-configs dask1,dask2]

For each configuration the whole batch runs from scratch (``--no-cache``) through the CLI; the
table gives wall time, parts per minute and the overhead per part: a part's wall time in its
worker process minus the time its slice itself reports (interpreter start, imports, reading
the model's file, writing layers.json). The last lines project the time for PARTS parts like
these on CORES cores from the measured per-part times.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import subprocess
import sys
import time
from pathlib import Path

#: Scales from shared/models/README.md (files in metres, inches or oversized).
SCALES = {"bearing.iges": 1000, "hammer.iges": 0.005, "propeller.rle": 0.1, "linkrods.step": 20,
          "propeller_defective.stl": 0.1, "milk_kinect.pcd": 1000}  # the scan is in metres
CLOUDS = (".pcd", ".vtk", ".xyz", ".pts", ".las", ".laz")
_OWN_TIME = re.compile(r" points, ([0-9.]+) s -> ")


def write_manifest(models: Path, path: Path):
    rows = []
    for f in sorted(models.iterdir()):
        if f.suffix.lower() in (".md",) or not f.is_file():
            continue
        row = {"file": str(f.resolve()), "scale": SCALES.get(f.name, ""),
               "epsilon": "auto" if f.suffix.lower() in CLOUDS else ""}
        rows.append(row)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, ["file", "scale", "epsilon"])
        w.writeheader()
        w.writerows(rows)
    return len(rows)


def own_seconds(log: Path):
    """The slice's own elapsed time, from its summary line."""
    m = _OWN_TIME.search(log.read_text(errors="replace")) if log.exists() else None
    return float(m.group(1)) if m else None


def run_config(name, manifest, root, slice_opts):
    workers = int(re.sub(r"\D", "", name) or 1)
    cmd = [sys.executable, "-m", "pointslice.cli", "batch", str(manifest), "-o", str(root / name),
           "--jobs", str(workers), "--no-cache", *slice_opts]
    if name.startswith("dask"):
        cmd.append("--dask")
    t0 = time.perf_counter()
    subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    rows = json.loads((root / name / "summary.json").read_text())["parts"]
    own = [own_seconds(root / name / r["folder"] / "slice.log") for r in rows]
    over = [r["seconds"] - o for r, o in zip(rows, own) if o is not None]
    return {"config": name, "workers": workers, "wall": wall, "rows": rows,
            "ok": sum(r["status"] == "ok" for r in rows), "part_s": sum(r["seconds"] for r in rows),
            "overhead": sum(over) / max(len(over), 1), "peak": max(r["peak_mib"] for r in rows)}


def slab_bench(model, eps, configs, root: Path, n_slabs=2):
    """One model by slabs on Dask against the single run: wall times and whether the files match."""
    import filecmp

    opts = ["--layer-height", "0.1", "--epsilon", str(eps)]
    single = root / "slab-single"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pointslice.cli", "slice", model, "-o", str(single), "--jobs", "1", *opts],
                   check=True, stdout=subprocess.DEVNULL)
    print(f"{model} at eps {eps}, lambda 0.1, {n_slabs} slabs")
    print("| run | workers | wall s | layers.json equal to the single run's |")
    print("|---|---|---|---|")
    print(f"| slice --jobs 1 | 1 | {time.perf_counter() - t0:.1f} | |")
    manifest = root / "slab.json"
    manifest.write_text(json.dumps([model]))
    for name in configs.split(","):
        workers = int(re.sub(r"\D", "", name) or 1)
        out = root / f"slab-{name}"
        cmd = [sys.executable, "-m", "pointslice.cli", "batch", str(manifest), "-o", str(out), "--jobs", str(workers),
               "--no-cache", "--slabs", str(n_slabs), *opts] + (["--dask"] if name.startswith("dask") else [])
        t0 = time.perf_counter()
        subprocess.run(cmd, check=False, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        (folder,) = [p for p in out.iterdir() if p.is_dir()]
        same = filecmp.cmp(folder / "layers.json", single / "layers.json", shallow=False)
        print(f"| batch --slabs {n_slabs} {'--dask ' if name.startswith('dask') else ''}--jobs {workers} | {workers} | "
              f"{wall:.1f} | {'yes' if same else 'NO'} |")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--configs", default="local1,local2,dask2")
    ap.add_argument("--layer-height", default="0.5")
    ap.add_argument("--epsilon", default="0.2")
    ap.add_argument("--root", default="/tmp/pointslice-batch-bench")
    ap.add_argument("--models", default="../shared/models")
    ap.add_argument("--cores", type=int, default=64)
    ap.add_argument("--parts", type=int, default=10_000)
    ap.add_argument("--slabs", metavar="MODEL", help="time slab splitting of this model instead")
    ap.add_argument("--slab-epsilon", type=float, default=0.0125)
    ap.add_argument("--slab-configs", default="dask1,dask2")
    args = ap.parse_args(argv)
    root = Path(args.root)
    root.mkdir(parents=True, exist_ok=True)
    if args.slabs:
        return slab_bench(args.slabs, args.slab_epsilon, args.slab_configs, root)
    manifest = root / "all_models.csv"
    n = write_manifest(Path(args.models), manifest)
    opts = ["--layer-height", args.layer_height, "--epsilon", args.epsilon]
    print(f"{n} parts from {args.models}, lambda {args.layer_height} mm, eps {args.epsilon} mm "
          f"(clouds: auto), each part --jobs 1")
    results = [run_config(c, manifest, root, opts) for c in args.configs.split(",")]
    print("| run | workers | parts ok | wall s | parts/min | sum of part s | overhead/part s | largest peak MiB |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        print(f"| {r['config']} | {r['workers']} | {r['ok']}/{n} | {r['wall']:.1f} | {60 * n / r['wall']:.1f} | "
              f"{r['part_s']:.1f} | {r['overhead']:.2f} | {r['peak']:.0f} |")
    print("\nper part (first run):")
    print("| part | status | s | peak MiB | layers | contours | open | warnings | error |")
    print("|---|---|---|---|---|---|---|---|---|")
    for row in results[0]["rows"]:
        print(f"| {row['folder']} | {row['status']} | {row['seconds']:.1f} | {row['peak_mib']:.0f} | {row['layers']} | "
              f"{row['contours']} | {row['open_contours']} | {row['warnings']} | {row['error'][:80]} |")
    base = results[0]
    mean = base["part_s"] / n
    print(f"\non paper: {args.parts:,} parts like these on {args.cores} cores, one part per core: "
          f"{args.parts * mean / args.cores / 60:.1f} min ({mean:.2f} s per part from {base['config']}); "
          f"memory {args.cores} x {base['peak']:.0f} MiB = {args.cores * base['peak'] / 1024:.0f} GiB at worst")


if __name__ == "__main__":
    main()
