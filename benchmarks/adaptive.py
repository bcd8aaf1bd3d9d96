"""Adaptive layer heights against uniform layers at the same worst cusp height.

Usage: python benchmarks/adaptive.py [MODEL[@SCALE] ...] [--cusp C] [--min T] [--max T] [--epsilon E]
                                     [--jobs N] [--png FILE]

For each model: the adaptive plan (cusp C, layers between --min and --max), its worst cusp
height measured on a grid of normals at 0.025 mm (the planner's is at twice max(thinnest, eps),
bounded; this one the grid's own values): thickness x the largest |n_z| of
the surface in each layer's z range, flat faces left out (they are layer boundaries); then the
uniform layer height that gives the same worst cusp (worst cusp / the largest |n_z| anywhere),
sliced too. "within cusp" is the share of the height in layers whose cusp is within C (0.1% over
allowed);
"flat off" the largest distance from a flat face to the nearest layer boundary. Prints one
table; ``--png`` draws layer thickness against z beside each model.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

#: Grid spacing (mm) of the normals the cusps are measured with: 4x finer than the planner's at eps 0.05.
MEASURE_SPACING = 0.025
DEFAULT_MODELS = ["teapot", "sphere", "../shared/models/propeller.rle@0.1"]


def flat_error(plan, flats):
    """Largest distance from a flat face to the nearest layer boundary, mm."""
    if not len(flats):
        return 0.0
    edges = np.r_[plan.bottom[:1], plan.top]
    return float(np.abs(np.asarray(flats)[:, None] - edges[None, :]).min(1).max())


def within(plan, cusps, bound):
    """Share of the part's height in layers whose cusp is within ``bound``."""
    t = np.minimum(plan.top, plan.top[-1]) - plan.bottom
    return float(t[cusps <= bound].sum() / t.sum())


def run(model_spec, args):
    from pointslice import slice_model
    from pointslice.model import load_model
    from pointslice.params import SliceParams
    from pointslice.slicing.adaptive import (
        BINS_PER_LAYER,
        layer_cusps,
        plan_layers,
        slope_profile,
        uniform_plan,
    )

    name, _, scale = model_spec.partition("@")
    model = load_model(name, scale=float(scale or 1.0))
    box = model.bbox()
    params = SliceParams(epsilon=args.epsilon, adaptive=args.cusp, min_layer_height=args.min,
                         max_layer_height=args.max, jobs=args.jobs)
    t0 = time.perf_counter()
    plan = plan_layers(model, params, box)
    plan_s = time.perf_counter() - t0
    fine = slope_profile(model, MEASURE_SPACING, args.min / (2 * BINS_PER_LAYER), box, bound=False)
    cusps = layer_cusps(fine, plan)
    worst = float(cusps.max())
    t0 = time.perf_counter()
    adaptive = slice_model(model, params=params)
    adaptive_s = time.perf_counter() - t0
    steepest = float(fine.worst.max())
    lam = float(f"{worst / steepest:.3g}")
    uni_plan = uniform_plan(box[0, 2], box[1, 2], lam)
    t0 = time.perf_counter()
    uniform = slice_model(model, layer_height=lam, epsilon=args.epsilon, jobs=args.jobs)
    uniform_s = time.perf_counter() - t0
    label = model_spec.rsplit("/", 1)[-1]
    uni_cusps = layer_cusps(fine, uni_plan)
    bound = args.cusp * (1 + 1e-3)
    rows = [
        (label, f"adaptive {args.cusp:g}", f"{plan.thickness.min():.3g}-{plan.thickness.max():.3g}",
         len(adaptive.layers), worst, within(plan, cusps, bound), flat_error(plan, fine.flats), plan_s, adaptive_s),
        (label, "uniform", f"{lam:g}", len(uniform.layers), float(uni_cusps.max()), within(uni_plan, uni_cusps, bound),
         flat_error(uni_plan, fine.flats), 0.0, uniform_s),
    ]
    return rows, (label, model, plan)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=DEFAULT_MODELS)
    ap.add_argument("--cusp", type=float, default=0.02)
    ap.add_argument("--min", type=float, default=0.05)
    ap.add_argument("--max", type=float, default=0.3)
    ap.add_argument("--epsilon", type=float, default=0.05)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--png", help="also draw layer thickness against z beside each model")
    args = ap.parse_args()
    head = ("model", "layers", "thickness mm", "count", "worst cusp mm", "within cusp", "flat off mm", "plan s",
            "slice s")
    print(f"cusp {args.cusp:g} mm, layers {args.min:g} to {args.max:g} mm, eps {args.epsilon:g} mm, jobs {args.jobs}; "
          "slice s is the whole slice_model call (with the plan)")
    print(f"{head[0]:<18} {head[1]:<14} {head[2]:>12} {head[3]:>6} {head[4]:>13} {head[5]:>11} {head[6]:>11} "
          f"{head[7]:>7} {head[8]:>8}")
    figures = []
    for spec in args.models:
        rows, fig = run(spec, args)
        figures.append(fig)
        for r in rows:
            print(f"{r[0]:<18} {r[1]:<14} {r[2]:>12} {r[3]:>6} {r[4]:>13.4f} {r[5]:>11.0%} {r[6]:>11.4f} "
                  f"{r[7]:>7.2f} {r[8]:>8.2f}", flush=True)
    if args.png:
        from pointslice.evaluation.figures import layer_height_figure

        print(f"-> {layer_height_figure(figures, args.png)}")


if __name__ == "__main__":
    main()
