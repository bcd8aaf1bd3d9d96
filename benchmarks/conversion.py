"""Time the NURBS conversion of CAD files, and write what it gives for a byte comparison.

    python benchmarks/conversion.py [--dump FILE] MODEL...

Reads each file with OpenCascade, then times ``occ.shape_to_surfaces`` alone (in this
process, so numba's first call is paid by the first model). ``--dump`` pickles every surface's
degrees, knots, control net, weights and trim loops (as bytes), the routes and the notes: two
dumps made before and after a change compare with ``cmp``.
"""

import argparse
import pickle
import time
from pathlib import Path

from pointslice.model import occ


def convert(path):
    """(seconds, what the conversion gave) for one file."""
    shape = occ.read_shape(Path(path))
    routes, issues = [], []
    t0 = time.perf_counter()
    surfaces, notes = occ.shape_to_surfaces(shape, str(path), issues, routes)
    seconds = time.perf_counter() - t0
    faces = [(s.name, s.degree, s.knots_u.tobytes(), s.knots_v.tobytes(), s.control.tobytes(), s.weights.tobytes(),
              [loop.tobytes() for loop in s.trims]) for s in surfaces]
    return seconds, (str(path), faces, [r.value for r in routes], notes, [(i.index, i.reason) for i in issues])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("models", nargs="+")
    ap.add_argument("--dump", help="pickle what the conversion gave here")
    args = ap.parse_args()
    out = []
    for path in args.models:
        seconds, got = convert(path)
        print(f"{path:<40} {len(got[1]):>4} faces {seconds:7.3f} s")
        out.append(got)
    if args.dump:
        with open(args.dump, "wb") as fh:
            pickle.dump(out, fh)


if __name__ == "__main__":
    main()
