"""A CAD file's whole CLI run by part (OpenCascade reading, conversion, the rest), trees alternated.

    python benchmarks/occ_parts.py [--trees A,B] [--rounds 3] MODEL[@SCALE] ...

For each round, model and tree (a checkout whose ``pointslice`` is put first on PYTHONPATH):
one fresh process times ``import OCP`` with ``occ.read_shape`` ("read": loading OpenCascade's
bindings is most of it) and ``occ.shape_to_surfaces`` ("conversion"), then the whole CLI
(``pointslice slice MODEL --scale S --jobs 1``, wall) runs in another; "rest" is the CLI's wall
less the two. Trees take turns within each round, so that load on a shared machine falls on
both alike. Prints one row per run and the medians.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

PARTS = r"""
import json, sys, time
from pathlib import Path
t0 = time.perf_counter()
import OCP  # noqa: F401  (the bindings load here)
from pointslice.model import occ
shape = occ.read_shape(Path(sys.argv[1]))
t1 = time.perf_counter()
occ.shape_to_surfaces(shape)
print(json.dumps({"read": t1 - t0, "conversion": time.perf_counter() - t1}))
"""


def run_once(tree, path, scale):
    """{"read", "conversion", "cli", "rest"} seconds for one model on one tree."""
    env = dict(os.environ, PYTHONPATH=str(Path(tree).resolve()))
    with tempfile.TemporaryDirectory() as tmp:
        # from a folder of no tree, so that ``-m`` imports the tree on PYTHONPATH
        got = json.loads(subprocess.run([sys.executable, "-c", PARTS, str(path)], env=env, cwd=tmp, check=True,
                                        capture_output=True, text=True).stdout.splitlines()[-1])
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "pointslice", "slice", str(path), "--scale", str(scale), "--jobs", "1",
                        "-o", tmp], env=env, cwd=tmp, check=True, capture_output=True)
        got["cli"] = time.perf_counter() - t0
    got["rest"] = got["cli"] - got["read"] - got["conversion"]
    return got


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+", help="MODEL[@SCALE]")
    ap.add_argument("--trees", default=".", help="comma-separated checkouts to alternate (default: this one)")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    trees = args.trees.split(",")
    runs = {}
    print(f"{'model':<16} {'tree':<16} round  read   conv   rest    cli (s)")
    for r in range(args.rounds):
        for spec in args.models:
            path, _, scale = spec.partition("@")
            for tree in trees:
                got = run_once(tree, Path(path).resolve(), float(scale or 1.0))
                runs.setdefault((Path(path).name, tree), []).append(got)
                print(f"{Path(path).name:<16} {tree[-16:]:<16} {r + 1:>5} {got['read']:6.2f} {got['conversion']:6.2f} "
                      f"{got['rest']:6.2f} {got['cli']:6.2f}", flush=True)
    print("\nmedians")
    for (name, tree), rows in runs.items():
        med = {k: statistics.median(row[k] for row in rows) for k in ("read", "conversion", "rest", "cli")}
        print(f"{name:<16} {tree[-16:]:<16} {'':>5} {med['read']:6.2f} {med['conversion']:6.2f} {med['rest']:6.2f} "
              f"{med['cli']:6.2f}")


if __name__ == "__main__":
    main()
