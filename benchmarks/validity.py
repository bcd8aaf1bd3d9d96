"""Valid output on every layer (issue 13, must-show 5): each model sliced whole at lambda 0.1,
eps 0.05, every layer checked with :func:`pointslice.export.regions.validate_layer`.

    PYTHONPATH=. python benchmarks/validity.py [--json FILE] [NAME[:SCALE] ...]

With no names: the built-ins teapot, sphere and torus, and every CAD model in
../shared/models at the scale its README gives.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time
from pathlib import Path

from pointslice import slice_model
from pointslice.export.regions import validate_layer

MODELS = Path(__file__).resolve().parents[1] / ".." / "shared" / "models"
DEFAULT = ["teapot", "sphere", "torus", "sunglasses_lens.igs", "screw.step", "propeller.rle:0.1", "turbine.stp",
           "bearing.iges:1000", "hammer.iges:0.005", "linkrods.step:20", "spring.igs", "occ_bottle.brep",
           "soapbox.stp"]


def check(spec, layer_height=0.1, epsilon=0.05):
    """Counts of each defect over every layer of one model, and the problems themselves."""
    name, _, scale = spec.partition(":")
    path = MODELS / name
    t = time.perf_counter()
    result = slice_model(str(path) if path.exists() else name, layer_height, epsilon, jobs=1,
                         scale=float(scale or 1.0))
    problems = [(layer.index, p.defect.value, list(p.contours), list(p.where), p.detail)
                for layer in result.layers for p in validate_layer(layer, epsilon)]
    return {
        "layers": len(result.layers),
        "contours": sum(len(layer.contours) for layer in result.layers),
        "open": sum(not c.closed for layer in result.layers for c in layer.contours),
        "counts": dict(collections.Counter(p[1] for p in problems)),
        "problems": problems,
        "seconds": time.perf_counter() - t,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="*", default=DEFAULT)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    out = {}
    for spec in args.models:
        out[spec] = check(spec)
        row = out[spec]
        sys.stdout.write(f"{spec}: {row['layers']} layers, {row['contours']} contours ({row['open']} open), "
                         f"problems {row['counts'] or 'none'}, {row['seconds']:.0f} s\n")
        if args.json:
            Path(args.json).write_text(json.dumps(out, indent=1))
    return 0 if not any(r["problems"] for r in out.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
