"""One large part split by z-range into slab tasks (on Dask workers or local processes).

The slabs follow the single run's own chunks (:func:`pointslice.api.layer_chunks`: consecutive layer
ranges of about ``chunk_points`` points), and each slab task runs exactly the chunks the
single run would, with the same arithmetic (one BLAS thread), so the merged ``layers.json`` is
the single run's, byte for byte. The model and parameters travel as a path (or a built-in's
name) and a frozen :class:`~pointslice.params.SliceParams`; each task reads the model itself.
"""

from __future__ import annotations

import resource
import threading
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from ..errors import ParameterError
from ..params import SliceParams

#: The pipeline keeps a chunk's inputs in one module-level state per process: slab tasks that a
#: many-threaded worker runs at once take turns.
_STATE_LOCK = threading.Lock()


@dataclass(frozen=True)
class SlabJob:
    """What every slab task of one part needs: plain data, picklable.

    Attributes
    ----------
    model : str
        A path the workers can read, or a built-in model's name.
    params : SliceParams
    scale : float
    center : bool
    units : str or None
    """

    model: str
    params: SliceParams
    scale: float = 1.0
    center: bool = False
    units: str | None = None

    def prepare(self):
        from ..api import prepare

        return prepare(self.model, self.params, self.scale, self.center, self.units)


def plan_slabs(job: SlabJob, n_slabs: int):
    """Split the part's chunks into up to ``n_slabs`` consecutive groups of about equal points.

    Returns
    -------
    groups : list of list of (int, int)
        Layer ranges [lo, hi) of the chunks of each slab.
    meta : dict
        ``source``, ``scale``, ``translate`` and ``bbox`` of the placed model, and its
        ``layer_plan`` (for layers.json).
    """
    from ..api import layer_chunks

    if int(n_slabs) < 1:
        raise ParameterError(f"slabs must be 1 or more, got {n_slabs}")
    from ..api import prepare_layers

    model, params, plan, bbox, z, _, layer_plan = prepare_layers(job.model, job.params, job.scale, job.center,
                                                                 job.units)
    spans, per_layer = layer_chunks(plan, z, params.epsilon, params.chunk_points)
    weights = np.array([np.sum(per_layer[a:b]) for a, b in spans], float)
    cum = np.cumsum(weights)
    # cut after the chunk at which each share of the points is reached
    targets = cum[-1] * np.arange(1, int(n_slabs)) / int(n_slabs)
    cuts = np.unique(np.searchsorted(cum, targets) + 1)
    cuts = cuts[(cuts > 0) & (cuts < len(spans))]
    groups = [[spans[i] for i in g] for g in np.split(np.arange(len(spans)), cuts) if len(g)]
    meta = {"source": model.source, "scale": model.scale, "translate": np.asarray(model.translate, float),
            "bbox": np.asarray(bbox, float),
            # adaptive or snapped layers: their slabs, for layers.json (None: uniform)
            "layer_plan": None if params.adaptive is None and not params.snap_flats else layer_plan}
    return groups, meta


def run_slab(job: SlabJob, spans):
    """Slice the layers of some chunks, as the single run's serial path does.

    Returns
    -------
    dict
        ``layers`` (list of Layer), ``n_points``, ``times`` (StageTimes), ``warnings``,
        ``peak_mib`` (the task's process, its whole life).
    """
    from threadpoolctl import threadpool_limits

    from .. import api
    from ..slicing.grid import Grid
    from ..slicing.output import StageTimes

    model, params, plan, bbox, z, warnings = job.prepare()
    grid = Grid.around(bbox, params.epsilon)
    api.warm_up()
    layers, n_points, times = [], 0, StageTimes()
    with _STATE_LOCK:
        api.init_worker(model, plan, params, grid, z)
        try:
            with threadpool_limits(1):  # the serial path's arithmetic, bit for bit
                for span in spans:
                    chunk_layers, _, n, t = api.run_chunk(tuple(span))
                    layers += chunk_layers
                    n_points += n
                    times.add(t)
        finally:
            api.release_worker()
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return {"layers": layers, "n_points": n_points, "times": times, "warnings": warnings, "peak_mib": peak}


class _Now:
    """A finished future (the executor-less, in-process path)."""

    def __init__(self, fn, *args):
        self._value = fn(*args)

    def result(self):
        return self._value


def slice_by_slabs(job: SlabJob, n_slabs: int, executor=None):
    """Slice one part as slab tasks and merge them into one result.

    Parameters
    ----------
    job : SlabJob
    n_slabs : int
        Slabs wanted (fewer when the part has fewer chunks).
    executor : object with ``submit(fn, *args)``, optional
        A ``dask.distributed.Client`` or a ``concurrent.futures`` pool (spawn or forkserver);
        default: in this process, one slab after another.

    Returns
    -------
    result : SliceResult
        Its ``model`` holds only what layers.json needs (source, scale, translate).
    info : dict
        ``slabs`` (the layer ranges), ``peak_mib`` (largest task process).
    """
    from ..api import SliceResult

    def submit(fn, *args):
        return executor.submit(fn, *args) if executor is not None else _Now(fn, *args)

    groups, meta = submit(plan_slabs, job, n_slabs).result()
    futures = [submit(run_slab, job, g) for g in groups]
    parts = [f.result() for f in futures]
    layers = [layer for p in parts for layer in p["layers"]]
    if [layer.index for layer in layers] != list(range(len(layers))):
        raise RuntimeError("slab tasks returned layers out of order")  # a bug, not bad input
    times = parts[0]["times"]
    for p in parts[1:]:
        times.add(p["times"])
    model = SimpleNamespace(source=meta["source"], scale=meta["scale"], translate=meta["translate"])
    result = SliceResult(job.params, model, meta["bbox"], tuple(layers), sum(p["n_points"] for p in parts),
                         times.as_dict(), {}, parts[0]["warnings"], meta["layer_plan"])
    info = {"slabs": [(g[0][0], g[-1][1]) for g in groups], "peak_mib": max(p["peak_mib"] for p in parts)}
    return result, info


def job_from_part(part, slice_parser) -> SlabJob:
    """A part's slice options (as the ``slice`` command reads them) as a :class:`SlabJob`."""
    ns = slice_parser.parse_args([part.model, *part.args])
    if ns.epsilon == "auto":
        raise ParameterError(f"{part.model}: --slabs needs eps in mm, not auto")
    if ns.format or ns.debug:
        raise ParameterError(f"{part.model}: --slabs writes layers.json only (no --format, no --debug)")
    params = SliceParams(layer_height=ns.layer_height, epsilon=ns.epsilon, density=ns.density, refine=ns.refine,
                         fit_tolerance=ns.fit_tolerance, degree=ns.degree, corner_angle=ns.corner_angle,
                         close_gaps=ns.close_gaps, jobs=1, adaptive=ns.adaptive, min_layer_height=ns.min_layer_height,
                         max_layer_height=ns.max_layer_height, snap_flats=ns.snap_flats)
    return SlabJob(part.model, params, ns.scale, ns.center, ns.units)


def slab_row(part, job: SlabJob, root, n_slabs, executor, use_cache=True) -> dict:
    """Slice one part by slabs into ``root/part.name/layers.json``; its summary row."""
    import time

    from ..errors import PointsliceError
    from ..export import write_layers_json
    from .cache import remember
    from .worker import Status, empty_row, start_part

    folder, key, row = start_part(part, root, use_cache)
    if row is not None:
        return row
    t0 = time.perf_counter()
    try:
        result, info = slice_by_slabs(job, n_slabs, executor)
        write_layers_json(result, folder / "layers.json")
    except PointsliceError as exc:
        return {**empty_row(part, error=str(exc)), "seconds": round(time.perf_counter() - t0, 3), "key": key}
    contours = [c for layer in result.layers for c in layer.contours]
    row = {**empty_row(part, Status.OK), "seconds": round(time.perf_counter() - t0, 3),
           "peak_mib": round(info["peak_mib"], 1), "layers": len(result.layers), "contours": len(contours),
           "open_contours": sum(not c.closed for c in contours), "warnings": len(result.warnings),
           "warning_lines": list(result.warnings), "key": key}
    remember(folder, key, row)
    return row
