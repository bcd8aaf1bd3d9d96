"""The Python API: ``slice_model`` runs the whole pipeline and returns frozen results."""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import MemoryEstimateError, ParameterError, PointsliceError
from .model import Model, load_model
from .params import Refine, SliceParams
from .sampling import SamplingPlan, plan_sampling, sample
from .slicing.bodies import body_index, slice_bodies
from .slicing.grid import Grid
from .slicing.output import Layer, LayerDebug, StageTimes

#: Working bytes per slab point while a layer is processed (points, cells, sort, moments).
BYTES_PER_SLAB_POINT = 200
#: Most layers in one run (the planes, the results and the files grow with the count).
MAX_LAYERS = 1_000_000
#: Most eps cells across the model: grid keys iy * width + ix must stay far inside int64.
MAX_CELLS_PER_SIDE = 1e8
#: Most slabs one point may fall in (2 eps / lambda): below this the work grows with no gain.
MAX_OVERLAP = 20
#: Most points sampled over a whole model.
MAX_POINTS = 1e11
#: Rough CPU cost per point visit and per layer, measured on the teapot (lambda 0.1, eps 0.05,
#: 4.5e7 estimated points, 630 layers, 13 CPU s), for the estimate printed before a long run.
SECONDS_PER_VISIT = 2.5e-7
SECONDS_PER_LAYER = 2e-3


class Cancelled(PointsliceError):
    """The caller's cancel callback asked to stop."""


@dataclass(frozen=True, eq=False)
class SliceResult:
    """A sliced model.

    Attributes
    ----------
    params : SliceParams
    model : Model
        As sliced (placed on the build plate); ``model.scale`` and ``model.translate`` map the
        source coordinates to these.
    bbox : (2, 3) float64
    layers : tuple of Layer
    n_points : int
        Points sampled (summed over chunks; a point near a chunk edge may count twice).
    times : dict
        Seconds per stage, summed over workers.
    debug : dict
        Layer index -> LayerDebug, for the layers asked for.
    warnings : tuple of str
        What the user should know: faces skipped, a cloud too sparse for eps, ...
    layer_plan : LayerPlan or None
        Each layer's plane and slab (:mod:`pointslice.slicing.adaptive`); None: uniform
        layers of ``params.layer_height``, each plane in the middle of its slab.
    """

    params: SliceParams
    model: Model
    bbox: np.ndarray
    layers: tuple
    n_points: int
    times: dict
    debug: dict
    warnings: tuple = ()
    layer_plan: object = None


def plane_heights(zmin, zmax, layer_height):
    """(k,) float64: z0 + (i + 1/2) lambda for every plane below the model's top."""
    # a plane through the very top (a flat top face) would cut nothing: keep below it
    k = int(np.ceil((zmax - zmin) / layer_height - 0.5 - 1e-9))
    return zmin + (np.arange(max(k, 0)) + 0.5) * layer_height


def available_memory():
    """Bytes of memory available now (MemAvailable), or None where it cannot be read."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def layer_chunks(plan: SamplingPlan, z, eps, budget):
    """Consecutive layer ranges whose slabs hold about ``budget`` points each."""
    edges = np.r_[z - eps, z[-1] + eps]
    per_layer = plan.points_in_z(edges)
    out, start, acc = [], 0, 0.0
    for i, n in enumerate(per_layer):
        if i > start and acc + n > budget:
            out.append((start, i))
            start, acc = i, 0.0
        acc += n
    out.append((start, len(z)))
    return out, per_layer


# Worker state, set once per process (fork shares it copy-on-write).
_STATE: dict = {}


def init_worker(model, plan, params, grid, z, single_thread=False, parent_pid=None):
    """Set this process up to slice chunks (:func:`run_chunk`): in a pool worker (its
    initializer) or, with :func:`release_worker` after, in the calling process."""
    if parent_pid is not None:
        # a worker dies with the run, even when the run is killed with SIGKILL
        from .faults import worker_setup

        worker_setup(parent_pid)
        _STATE["parent"] = parent_pid
    if single_thread:
        # one BLAS thread per worker: the workers already fill the cores, and a forked copy of
        # the parent's BLAS thread pool made the fit's small solves 5x slower
        from threadpoolctl import threadpool_limits

        _STATE["limits"] = threadpool_limits(1)
    _STATE.update(model=model, plan=plan, params=params, grid=grid, z=z, bodies=body_index(model))



def release_worker():
    """Forget the state :func:`init_worker` set in this process (the model, plan and grid)."""
    _STATE.clear()


@njit(cache=True)
def _slab_kernel_sorted(z, lo, hi, zmin, zmax):
    # as _slab_kernel, for planes at any increasing heights: a point's slabs are the run of
    # planes j with lo[j] <= z < hi[j], found by bisection
    k = len(lo)
    counts = np.zeros(k + 1, np.int64)
    n_in = 0
    first = np.searchsorted(hi, z, side="right")
    last = np.searchsorted(lo, z, side="right")
    for p in range(len(z)):
        zp = z[p]
        if zp >= zmin and zp <= zmax:
            n_in += 1
        for j in range(first[p], last[p]):
            counts[j + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    index = np.empty(starts[-1], np.int64)
    for p in range(len(z)):
        for j in range(first[p], last[p]):
            index[fill[j]] = p
            fill[j] += 1
    return index, starts, n_in


@njit(cache=True)
def _slab_kernel(z, lo, hi, base, lam, reach, zmin, zmax):
    # a counting sort: count each slab's points, then scatter them (in sampling order)
    k = len(lo)
    counts = np.zeros(k + 1, np.int64)
    n_in = 0
    for p in range(len(z)):
        zp = z[p]
        if zp >= zmin and zp <= zmax:
            n_in += 1
        c = int(np.floor((zp - base) / lam))
        for j in range(max(c - reach, 0), min(c + reach + 1, k)):
            if zp >= lo[j] and zp < hi[j]:
                counts[j + 1] += 1
    starts = np.cumsum(counts)
    fill = starts[:-1].copy()
    index = np.empty(starts[-1], np.int64)
    for p in range(len(z)):
        zp = z[p]
        c = int(np.floor((zp - base) / lam))
        for j in range(max(c - reach, 0), min(c + reach + 1, k)):
            if zp >= lo[j] and zp < hi[j]:
                index[fill[j]] = p
                fill[j] += 1
    return index, starts, n_in


def slabs(pts, planes, lam, eps, zmin=-np.inf, zmax=np.inf, ids=None, uniform=True):
    """Each plane's slab of points, [z_i - eps, z_i + eps), grouped plane by plane.

    A point in two slabs (eps > lambda / 2) is in both groups; within a group the points keep
    their sampling order. The slab test is the same comparison a mask would make, so rounding
    at a slab's edge cannot move a point. ``uniform``: the planes are ``lam`` apart (bucketed);
    otherwise at any increasing heights (bisected).

    Returns
    -------
    grouped : (m, 3) float64
    starts : (k + 1,) int64
        Plane i's points are ``grouped[starts[i]:starts[i + 1]]``.
    n_in : int
        Points within [zmin, zmax].
    """
    lo, hi = planes - eps, planes + eps
    z = np.ascontiguousarray(pts[:, 2])
    if uniform:
        # planes a point's nearest bucket can reach, with one to spare for rounding
        reach = int(np.ceil(eps / lam - 1e-9)) + 1
        index, starts, n_in = _slab_kernel(z, lo, hi, planes[0] - lam / 2, lam, reach, zmin, zmax)
    else:
        index, starts, n_in = _slab_kernel_sorted(z, lo, hi, zmin, zmax)
    # the rows gathered in one compiled pass (numpy's fancy indexing of rows took 4x as long)
    grouped, gids = _gather_rows(np.ascontiguousarray(pts, np.float64),
                                 np.zeros(0, np.int32) if ids is None else np.ascontiguousarray(ids), index)
    if ids is not None:
        return grouped, starts, int(n_in), gids
    return grouped, starts, int(n_in)


@njit(cache=True)
def _gather_rows(pts, ids, index):
    out = np.empty((len(index), pts.shape[1]))
    out_ids = np.empty(len(index) if len(ids) else 0, ids.dtype)
    for k in range(len(index)):
        p = index[k]
        for c in range(pts.shape[1]):
            out[k, c] = pts[p, c]
        if len(ids):
            out_ids[k] = ids[p]
    return out, out_ids


def run_chunk(span):
    """Slice the layers [lo, hi) of ``span`` in a process set up by :func:`init_worker`:
    (layers, debug, points in the slabs, StageTimes)."""
    st = _STATE
    if "parent" in st:
        from .faults import check_parent

        check_parent(st["parent"])
    params: SliceParams = st["params"]
    z = st["z"]
    eps = params.epsilon
    times = StageTimes()
    lo, hi = span
    t0 = time.perf_counter()
    zlo, zhi = z[lo] - eps, z[hi - 1] + eps
    # only the points within the chunk's slabs' reach: the slabs see the same points, and
    # those of the sub-patches across the chunk's edges outside it are never copied
    pts, ids = sample(st["model"], st["plan"], zlo, zhi, sort=False, with_ids=True)
    uniform = params.adaptive is None and not params.snap_flats
    pts, starts, n_in, ids = slabs(pts, z[lo:hi], params.layer_height, eps, zlo, zhi, ids, uniform)
    times.sampling += time.perf_counter() - t0
    layers, debug = [], {}
    for i in range(lo, hi):
        a, b = starts[i - lo], starts[i - lo + 1]
        layer, dbg = slice_bodies(
            pts[a:b], z[i], i, st["grid"], surface_ids=ids[a:b], bodies=st["bodies"], refine_mode=params.refine.value,
            tolerance=params.tolerance, degree=params.degree, corner_angle=params.corner_angle, close_gaps=params.close_gaps, times=times,
            debug=i in params.debug_layers,
        )
        layers.append(layer)
        if dbg is not None:
            debug[i] = dbg
    return layers, debug, n_in, times


def warm_up():
    """Compile (or load from cache) the numba kernels, and import what the workers use, before
    they fork (or each worker would do it again): each module warms up its own."""
    from .fitting import bspline
    from .model import surface
    from .sampling import density
    from .slicing import boundary, cells, corners, layer, refine

    for module in (surface, density, boundary, refine, cells, corners, layer, bspline):
        module.warm_up()
    slabs(np.zeros((1, 3)), np.array([0.0]), 1.0, 0.5)
    slabs(np.zeros((1, 3)), np.array([0.0]), 1.0, 0.5, uniform=False)
    slabs(np.zeros((1, 3)), np.array([0.0]), 1.0, 0.5, ids=np.zeros(1, np.int32))


def cloud_epsilon(points):
    """The smallest eps a point cloud supports: 1.5 x its 95th-percentile point spacing."""
    from .model.mesh import cloud_spacing

    return 1.5 * cloud_spacing(points)[1]


@dataclass(frozen=True)
class WorkEstimate:
    """What a slice will cost, from the bounding box and the sampling bounds alone.

    Attributes
    ----------
    n_layers : int
    n_points : float
        Points sampled over the whole model (an upper bound).
    slab_points : float
        Most points in one layer's slab (what one worker holds at once).
    visits : float
        Point visits over all layers: a point lies in about 2 eps / lambda slabs.
    memory : float
        Peak working bytes of one layer.
    seconds : float
        Rough CPU seconds (summed over workers).
    """

    n_layers: int
    n_points: float
    slab_points: float
    visits: float
    memory: float
    seconds: float

    def describe(self):
        return (f"{self.n_layers:,} layers, about {self.n_points:.3g} points "
                f"({self.visits:.3g} point visits, {self.memory / 2**30:.3g} GiB per layer, "
                f"~{self.seconds / 60:.3g} CPU minutes)")


def _refuse_size(model, params, size):
    """Refuse, from the box alone, sizes whose planes or grid keys could not even be allocated."""
    lam, eps = params.thinnest, params.epsilon
    option = "min-layer-height" if params.adaptive is not None else "layer-height"
    name = model.source or "this model"
    n_layers = size[2] / lam
    if n_layers > MAX_LAYERS:
        raise MemoryEstimateError(
            f"{option} {lam:g} mm gives {n_layers:.3g} layers over {name}'s height of {size[2]:.3g} mm "
            f"(at most {MAX_LAYERS:,}; the planes alone {n_layers * 8 / 2**30:.3g} GiB): use a larger "
            f"layer height, or check --scale and --units"
        )
    cells = max(size[0], size[1]) / eps
    if cells > MAX_CELLS_PER_SIDE:
        raise MemoryEstimateError(
            f"{name} is {max(size[0], size[1]):.3g} mm across, {cells:.3g} cells of epsilon {eps:g} mm "
            f"(at most {MAX_CELLS_PER_SIDE:.0e}): use a larger epsilon, or check --scale and --units"
        )
    overlap = 2 * eps / lam
    if overlap > MAX_OVERLAP:
        raise ParameterError(
            f"{option} {lam:g} mm is below epsilon/{MAX_OVERLAP // 2} ({eps:g} mm): every point would "
            f"be processed in {overlap:.0f} overlapping slabs over {int(n_layers):,} layers; use "
            f"--{option} {2 * eps / MAX_OVERLAP:g} or more, or a smaller epsilon"
        )
    if model.triangles is not None:
        # the mesh plan splits large triangles: refuse before the split when it could not be held
        tri = model.triangles
        area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum()
        n = 2 * area / params.spacing**2
        avail = available_memory()
        if n > MAX_POINTS or (avail is not None and n / 2048 * 96 * 2 > avail / 4):
            raise MemoryEstimateError(
                f"epsilon {eps:g} mm needs about {n:.3g} points for {name} ({area:.3g} mm^2 of triangles): "
                f"use a larger epsilon"
            )


def estimate_work(model, params: SliceParams, bbox=None) -> WorkEstimate:
    """Check that the slice fits in memory and will end, before anything large is allocated.

    Raises
    ------
    MemoryEstimateError, ParameterError
        With the estimate in the message.
    """
    bbox = model.bbox() if bbox is None else bbox
    size = bbox[1] - bbox[0]
    lam, eps = params.thinnest, params.epsilon  # adaptive: at most this many layers
    _refuse_size(model, params, size)
    estimate = plan_sampling(model, params.spacing, estimate_only=True)
    n_points = estimate.n_points
    z = plane_heights(bbox[0, 2], bbox[1, 2], lam)
    slab = float(estimate.points_in_z(np.r_[z - eps, z[-1] + eps]).max()) if len(z) else 0.0
    visits = n_points * max(1.0, 2 * eps / lam)
    est = WorkEstimate(len(z), n_points, slab, visits, slab * BYTES_PER_SLAB_POINT,
                       visits * SECONDS_PER_VISIT + len(z) * SECONDS_PER_LAYER)
    avail = available_memory()
    if not np.isfinite(n_points) or n_points > MAX_POINTS or (avail is not None and est.memory > avail / 2):
        shown = f"{avail / 2**30:.3g} GiB" if avail is not None else "unknown memory"
        raise MemoryEstimateError(
            f"epsilon {eps:g} mm needs about {n_points:.3g} points "
            f"({n_points * 24 / 2**30:.3g} GiB as a cloud; up to {slab:.3g} points, "
            f"{est.memory / 2**30:.3g} GiB, in one layer) for {model.source or 'this model'}, "
            f"with {shown} available: use a larger epsilon"
        )
    return est


def prepare(model=None, params: SliceParams | None = None, scale=1.0, center=False, units=None):
    """Load and place the model, check the parameters against it, and plan the sampling.

    Returns
    -------
    model, params, plan, bbox, z, warnings
        ``z``: the planes (uniform, snapped or adaptive, :func:`prepare_layers` gives the
        whole layer plan).
    """
    return prepare_layers(model, params, scale, center, units)[:6]


def prepare_layers(model=None, params: SliceParams | None = None, scale=1.0, center=False, units=None):
    """As :func:`prepare`, with the :class:`~pointslice.slicing.adaptive.LayerPlan` last.

    Returns
    -------
    model, params, plan, bbox, z, warnings, layer_plan
    """
    params = params or SliceParams()
    model = load_model(model, scale=scale, center=center, units=units)
    warnings = list(model.notes)
    bbox = model.bbox()
    size = bbox[1] - bbox[0]
    name = model.source or "the model"
    if params.epsilon > max(size[0], size[1]):
        raise ParameterError(
            f"epsilon {params.epsilon:g} mm is larger than the model, {name} ({size[0]:.3g} x {size[1]:.3g} mm)"
        )
    if model.points is not None:
        from .model.mesh import cloud_spacing

        median, p95 = cloud_spacing(model.points)
        if p95 * 1.5 > params.epsilon:
            warnings.append(
                f"{model.source}: the cloud's point spacing is {median:.3g} mm (95% of points within "
                f"{p95:.3g} mm of a neighbour), too sparse for epsilon {params.epsilon:g} mm: layers "
                f"may break up; use --epsilon {1.5 * p95:.3g} or more (or --epsilon auto)"
            )
    # refused from the sizes alone, before the planes, the grid or any sample is allocated
    estimate_work(model, params, bbox)
    from .slicing.adaptive import plan_layers

    layer_plan = plan_layers(model, params, bbox)
    z = layer_plan.z
    if model.face_issues:  # faces of a CAD file skipped or approximate, with the layers they touch
        from .model.occ_faces import face_warnings

        warnings += face_warnings(model, z)
    if len(z) == 0:
        raise ParameterError(
            f"layer-height {params.layer_height:g} mm is larger than the height of {name}, "
            f"{size[2]:.3g} mm: no layer to slice"
        )
    plan = plan_sampling(model, params.spacing)
    return model, params, plan, bbox, z, tuple(warnings), layer_plan


def slice_model(model=None, layer_height=0.1, epsilon=0.05, *, params: SliceParams | None = None,
                scale=1.0, center=False, units=None, progress=None, cancel=None, **options) -> SliceResult:
    """Slice a model into layers of fitted B-spline contours.

    Parameters
    ----------
    model : str, Path, Model or None
        Built-in name, file path or model; default the built-in teapot.
    layer_height, epsilon : float
        lambda and eps, mm.
    params : SliceParams, optional
        All parameters at once (then ``layer_height``, ``epsilon`` and ``options`` are ignored).
    scale, center, units :
        Placement of a model read from a name or file (see :func:`pointslice.load_model`).
    progress : callable(done, total), optional
        Called as layers complete.
    cancel : callable() -> bool, optional
        Polled between chunks; True stops the work with :class:`Cancelled`.
    **options :
        Other :class:`SliceParams` fields (refine, density, fit_tolerance, degree, jobs, ...).

    Returns
    -------
    SliceResult
    """
    if params is None:
        params = SliceParams(layer_height=layer_height, epsilon=epsilon, **options)
    model, params, plan, bbox, z, warnings, layer_plan = prepare_layers(model, params, scale, center, units)
    grid = Grid.around(bbox, params.epsilon)
    spans, _ = layer_chunks(plan, z, params.epsilon, params.chunk_points)
    warm_up()
    times = StageTimes()
    results = {}
    debug: dict[int, LayerDebug] = {}
    n_points = 0
    done = 0
    jobs = min(params.workers, len(spans))

    def collect(res):
        nonlocal n_points, done
        layers, dbg, n, t = res
        for layer in layers:
            results[layer.index] = layer
        debug.update(dbg)
        n_points += n
        times.add(t)
        done += len(layers)
        if progress is not None:
            progress(done, len(z))
        if cancel is not None and cancel():
            raise Cancelled("cancelled")

    if jobs <= 1:
        from threadpoolctl import threadpool_limits

        init_worker(model, plan, params, grid, z)
        # one BLAS thread, as in each worker: the same arithmetic, so --jobs 1 and --jobs N give
        # the same bits (a threaded BLAS sums in another order: the teapot's large curves
        # differed in the 14th digit)
        try:
            with threadpool_limits(1):
                for span in spans:
                    collect(run_chunk(span))
        finally:
            release_worker()
    else:
        from .faults import kill_pool

        ctx = mp.get_context("fork")
        pool = ProcessPoolExecutor(jobs, mp_context=ctx, initializer=init_worker,
                                   initargs=(model, plan, params, grid, z, True, os.getpid()))
        try:
            futures = [pool.submit(run_chunk, s) for s in spans]
            for f in futures:
                collect(f.result())
        except BrokenProcessPool:
            kill_pool(pool)
            raise PointsliceError(
                "a worker process died (killed, or out of memory): try fewer --jobs or a larger epsilon"
            ) from None
        except BaseException:
            # an error, a cancel, Ctrl-C or SIGTERM: the running chunks are not waited for
            kill_pool(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    layers = tuple(results[i] for i in range(len(z)))
    uniform = params.adaptive is None and not params.snap_flats
    return SliceResult(params, model, bbox, layers, n_points, times.as_dict(), debug, warnings,
                       None if uniform else layer_plan)


__all__ = ["Cancelled", "Layer", "Refine", "SliceParams", "SliceResult", "plane_heights", "prepare", "prepare_layers",
           "slice_model"]
