"""Every exporter's time on one sliced model against the slice's (issue 14, item 8).

The model is sliced once in-process (``slice_model``, the profile's layer height and eps,
``--jobs`` workers, timed) and the result pickled to ``--cache`` (a later run with the same
cache loads it, with the slice time it recorded). Each exporter in ``EXPORTERS`` then runs
in a forked child on that result (all of them warmed up first on two layers, so numba's
cache loading and the imports are not timed): its wall seconds, its share of the slice
time, its CPU seconds (every thread; steadier than the wall time on a loaded
machine), and its peak memory (the child's peak resident set above its resident set at the
start, MiB). ``json`` is ``layers.json``. The rings sampled within eps / 20, which the
CLI, SVG, PNG and SL1 writers share (one cache per run), are made first in the parent, as
their own row, so each child starts with them as a whole run's later formats do. The SL1 is left out unless asked for (the teapot
does not fit generic-fdm's display).

Usage: python benchmarks/exporters.py [MODEL] [--profile generic-fdm] [--formats a,b]
       [--cache /tmp/pointslice-teapot.pkl] [--jobs 1] [--profile-out DIR]
"""

from __future__ import annotations

import argparse
import os
import pickle
import resource
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

DEFAULT_FORMATS = "json,cli,cli-binary,svg,dxf,png,gcode,3dm,3mf"


def sliced(model, profile, jobs, cache):
    """(SliceResult, slice seconds), from the cache where it holds this model's."""
    from pointslice import slice_model

    key = (model, profile.layer_height, profile.epsilon)
    if cache and Path(cache).exists():
        with open(cache, "rb") as fh:
            saved = pickle.load(fh)
        if saved["key"] == key:
            return saved["result"], saved["seconds"], saved["jobs"]
    t = time.perf_counter()
    result = slice_model(model, layer_height=profile.layer_height, epsilon=profile.epsilon, jobs=jobs)
    seconds = time.perf_counter() - t
    if cache:
        with open(cache, "wb") as fh:
            pickle.dump({"key": key, "result": result, "seconds": seconds, "jobs": jobs}, fh, pickle.HIGHEST_PROTOCOL)
    return result, seconds, jobs


def run_one(name, result, options, outdir):
    """Write one format into ``outdir``: the files."""
    from pointslice.export.formats import EXPORTERS
    from pointslice.export.layers_json import write_layers_json

    if name == "json":
        return [write_layers_json(result, Path(outdir) / "layers.json")]
    return EXPORTERS[name](result, outdir, options)


def _rss_mib():
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _cpu_s():
    """CPU seconds of this process, every thread (user + system): on a loaded machine a
    steadier measure than the wall time."""
    use = resource.getrusage(resource.RUSAGE_SELF)
    return use.ru_utime + use.ru_stime


def timed_child(name, result, options, profile_out):
    """(wall seconds, CPU seconds, peak MiB above the start) of one format, in a forked child."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: time, measure, report through the pipe, leave
        os.close(read)
        code = 0
        try:
            start = _rss_mib()
            with tempfile.TemporaryDirectory() as tmp:
                prof = None
                if profile_out:
                    import cProfile

                    prof = cProfile.Profile()
                    prof.enable()
                t, c = time.perf_counter(), _cpu_s()
                run_one(name, result, options, tmp)
                seconds, cpu = time.perf_counter() - t, _cpu_s() - c
                if prof is not None:
                    prof.disable()
                    prof.dump_stats(str(Path(profile_out) / f"{name}.prof"))
            peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024 - start
            os.write(write, f"{seconds} {cpu} {peak}".encode())
        except BaseException as exc:  # noqa: BLE001 (reported by the parent)
            os.write(write, f"error {exc!r}".encode())
            code = 1
        finally:
            os._exit(code)
    os.close(write)
    with os.fdopen(read) as fh:
        text = fh.read()
    os.waitpid(pid, 0)
    if text.startswith("error"):
        raise RuntimeError(f"{name}: {text}")
    seconds, cpu, peak = map(float, text.split())
    return seconds, cpu, peak


def shared_rings(result, slice_s):
    """Make the rings every polyline format shares, as a table row; their seconds."""
    from threadpoolctl import threadpool_limits

    from pointslice.export.common import rings

    start = _rss_mib()
    t, c = time.perf_counter(), _cpu_s()
    with threadpool_limits(1):  # as the exporters run
        for layer in result.layers:
            rings(result, layer)
    seconds, cpu = time.perf_counter() - t, _cpu_s() - c
    print(f"{'rings':<12} {seconds:8.2f} {100 * seconds / slice_s:7.1f}% {cpu:8.2f} {_rss_mib() - start:9.0f}", flush=True)
    return seconds, cpu


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default="teapot")
    ap.add_argument("--profile", default="generic-fdm")
    ap.add_argument("--formats", default=DEFAULT_FORMATS)
    ap.add_argument("--cache", default="/tmp/pointslice-teapot.pkl", help="pickled slice ('' for none)")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--profile-out", default=None, help="folder for a cProfile dump per format")
    args = ap.parse_args(argv)

    from pointslice.export.formats import ExportOptions
    from pointslice.export.profiles import BUILTIN

    profile = BUILTIN[args.profile]
    options = ExportOptions(profile)
    names = [n.strip() for n in args.formats.split(",") if n.strip()]
    result, slice_s, jobs = sliced(args.model, profile, args.jobs, args.cache)
    if args.profile_out:
        Path(args.profile_out).mkdir(parents=True, exist_ok=True)
    warm = replace(result, layers=result.layers[len(result.layers) // 2:][:2])
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            run_one(name, warm, options, tmp)
    print(f"{args.model}: {len(result.layers)} layers, {args.profile}, slice {slice_s:.2f} s (--jobs {jobs}), "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"{'exporter':<12} {'s':>8} {'% slice':>8} {'cpu s':>8} {'peak MiB':>9}")
    total, total_cpu = shared_rings(result, slice_s)
    for name in names:
        seconds, cpu, peak = timed_child(name, result, options, args.profile_out)
        total, total_cpu = total + seconds, total_cpu + cpu
        print(f"{name:<12} {seconds:8.2f} {100 * seconds / slice_s:7.1f}% {cpu:8.2f} {peak:9.0f}", flush=True)
    print(f"{'total':<12} {total:8.2f} {100 * total / slice_s:7.1f}% {total_cpu:8.2f}")
    print(f"load {os.getloadavg()[0]:.1f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
