"""Check two layers.json files against each other: byte-identical, or every contour within a
distance of the other's (default eps / 10), both ways.

Usage: python benchmarks/same_layers.py A/layers.json B/layers.json [--tolerance-eps 0.1]

Each contour is sampled every eps / 20 along its B-spline; a layer's distance is the largest
distance from a sample of either file's contours to the nearest sample of the other's (the
nearest segment of the other's polyline, so the sampling itself adds under eps / 800). A
contour's role (outer / hole) and closedness must match as well. Exit status 0 when the files
agree within the tolerance, 1 when they do not.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def polyline(contour, spacing):
    """(k, 2) points along a contour's B-spline, at most about ``spacing`` apart."""
    from scipy.interpolate import BSpline

    t = np.asarray(contour["knots"], float)
    c = np.asarray(contour["control_points"], float)
    k = int(contour["degree"])
    a, b = t[k], t[len(t) - k - 1]
    if not b > a:
        return c[:1]
    coarse = BSpline(t, c, k)(np.linspace(a, b, 64))
    length = np.linalg.norm(np.diff(coarse, axis=0), axis=1).sum()
    n = int(np.clip(length / spacing, 64, 2_000_000))
    return BSpline(t, c, k)(np.linspace(a, b, n))


def one_way(pa, pb):
    """Largest distance from the points ``pa`` to the polyline ``pb`` (by its nearest vertices' segments)."""
    from scipy.spatial import cKDTree

    if not len(pa) or not len(pb):
        return np.inf if len(pa) != len(pb) else 0.0
    _, j = cKDTree(pb).query(pa)
    best = np.linalg.norm(pa - pb[j], axis=1)
    for nb in (j - 1, j + 1):  # the segments either side of the nearest vertex
        ok = (nb >= 0) & (nb < len(pb))
        s, e = pb[j[ok]], pb[nb[ok]]
        d = e - s
        u = np.clip(np.einsum("ij,ij->i", pa[ok] - s, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
        best[ok] = np.minimum(best[ok], np.linalg.norm(pa[ok] - (s + u[:, None] * d), axis=1))
    return float(best.max())


def compare(a, b, tolerance_eps=0.1):
    """(worst distance in eps, layer of the worst, problems): ``a`` and ``b`` as parsed layers.json."""
    eps = float(a["epsilon"])
    problems = []
    if len(a["layers"]) != len(b["layers"]):
        problems.append(f"{len(a['layers'])} layers against {len(b['layers'])}")
    worst, where = 0.0, None
    for la, lb in zip(a["layers"], b["layers"]):
        ca, cb = la["contours"], lb["contours"]
        if len(ca) != len(cb):
            problems.append(f"layer {la['index']}: {len(ca)} contours against {len(cb)}")
        kinds = sorted((c["closed"], c.get("role")) for c in ca), sorted((c["closed"], c.get("role")) for c in cb)
        if kinds[0] != kinds[1]:
            problems.append(f"layer {la['index']}: contour kinds differ ({kinds[0]} against {kinds[1]})")
        pa = [polyline(c, eps / 20) for c in ca]
        pb = [polyline(c, eps / 20) for c in cb]
        d = 0.0
        # each contour against the nearest of the other file's (the union of all would let one
        # contour hide behind another)
        for x, others in ((pa, pb), (pb, pa)):
            for p in x:
                d = max(d, min((one_way(p, q) for q in others), default=np.inf))
        if d / eps > worst:
            worst, where = d / eps, la["index"]
    if worst > tolerance_eps:
        problems.append(f"layer {where}: {worst:.4f} eps apart (tolerance {tolerance_eps:g} eps)")
    return worst, where, problems


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--tolerance-eps", type=float, default=0.1)
    args = ap.parse_args()
    if Path(args.a).read_bytes() == Path(args.b).read_bytes():
        print("byte-identical")
        return 0
    a, b = (json.loads(Path(p).read_text()) for p in (args.a, args.b))
    worst, where, problems = compare(a, b, args.tolerance_eps)
    print(f"not byte-identical; {len(a['layers'])} layers; worst contour distance {worst:.4f} eps (layer {where})")
    for p in problems:
        print(f"  {p}")
    print("within tolerance" if not problems else "DIFFERENT")
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
