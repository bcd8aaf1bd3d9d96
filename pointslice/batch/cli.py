"""The ``pointslice batch`` command: its parser (the ``slice`` options included) and its run."""

from __future__ import annotations

import argparse
import sys

from ..errors import ParameterError
from .manifest import RESERVED, option_table, read_parts
from .runner import BatchSettings, timed_batch
from .worker import Status


def _nonnegative(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not v >= 0:
            raise argparse.ArgumentTypeError(f"{name} must be 0 (none) or more, got {text}")
        return v

    return parse


def add_batch_parser(sub, slice_parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add ``batch`` to the CLI's subcommands; every ``slice`` option applies to each part."""
    b = sub.add_parser("batch", help="slice many parts: a CSV/JSON manifest or a glob, one worker process per part",
                       description="Slice every part of a manifest (CSV or JSON: a 'file' column or key, and any "
                                   "slice option per part, e.g. scale, units, layer_height; also timeout and "
                                   "memory_mib) or a glob, each in its own worker process and folder under ROOT; "
                                   "writes ROOT/summary.csv and ROOT/summary.json. Parts done before with the same "
                                   "file bytes and parameters are skipped.")
    b.add_argument("manifest", help="manifest (.csv, .json) or a glob such as 'models/*.step' (quote it)")
    b.add_argument("-o", "--output", required=True, metavar="ROOT", help="output root: one folder per part")
    b.add_argument("--jobs", type=int, default=1, help="parts at once (default 1)")
    b.add_argument("--part-jobs", type=int, default=1, help="worker processes of each part's slice (default 1)")
    b.add_argument("--timeout", type=_nonnegative("--timeout"), default=0.0, metavar="S",
                   help="seconds per part before it is killed and marked failed (default 0: none)")
    b.add_argument("--memory-mib", type=_nonnegative("--memory-mib"), default=0.0, metavar="M",
                   help="address-space cap of each part's process, MiB (default 0: none)")
    b.add_argument("--no-cache", action="store_true", help="slice every part again, even those already done")
    b.add_argument("--dask", action="store_true", help="run the parts on a local Dask cluster of --jobs workers")
    b.add_argument("--scheduler", metavar="ADDRESS", help="run the parts on this Dask scheduler (tcp://host:8786)")
    b.add_argument("--slabs", type=int, default=1, metavar="K",
                   help="split each part by z-range into K slab tasks over the workers (layers.json only; "
                        "no --timeout or --memory-mib then)")
    g = b.add_argument_group("slice options", "as for 'pointslice slice', for every part (a manifest's own values win)")
    for action in slice_parser._actions:
        if action.option_strings and action.dest not in RESERVED:
            # the same action objects, as argparse's own parents= shares them
            g._add_action(action)
    b.set_defaults(slice_parser=slice_parser)
    return b


def slice_defaults(args) -> dict:
    """``{dest: text or True}`` of the slice options given on the command line."""
    out = {}
    for dest, action in option_table(args.slice_parser).items():
        value = getattr(args, dest, None)
        if value is None or value == action.default or value is False:
            continue
        out[dest] = True if value is True else str(value)
    return out


def run_from_args(args) -> int:
    """``pointslice batch``: 0 when every part succeeded, 1 when some failed."""
    settings = BatchSettings(jobs=args.jobs, part_jobs=args.part_jobs, use_cache=not args.no_cache,
                             dask=args.dask, scheduler=args.scheduler, slabs=args.slabs,
                             progress=not getattr(args, "quiet", False))
    if args.dask and args.scheduler:
        raise ParameterError("give --dask (a local cluster) or --scheduler ADDRESS, not both")
    parts = read_parts(args.manifest, args.slice_parser, slice_defaults(args), args.timeout, args.memory_mib)
    slab_jobs = None
    if settings.slabs > 1:
        from .slabs import job_from_part

        slab_jobs = {p.index: job_from_part(p, args.slice_parser) for p in parts}
    rows, wall = timed_batch(parts, args.output, settings, slab_jobs=slab_jobs)
    ok = [r for r in rows if r["status"] == Status.OK.value]
    cached = sum(bool(r["cached"]) for r in ok)
    for r in rows:
        if r["status"] != Status.OK.value:
            print(f"failed: {r['folder']}: {r['error']}", file=sys.stderr)
    print(f"{len(rows)} parts: {len(ok)} ok ({cached} from the cache), {len(rows) - len(ok)} failed, "
          f"{wall:.1f} s -> {args.output}/summary.csv")
    return 0 if len(ok) == len(rows) else 1
