"""Slice only some of a model's planes (for accuracy checks on a sample of layers).

The same planes, grid, sampling and per-layer work as :func:`pointslice.slice_model`; only the
chunks differ: one plane each, so each samples just the sub-patches its slab reaches.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from .. import api
from ..errors import ParameterError
from ..params import SliceParams


def spread(n_layers, count):
    """(k,) int64: ``count`` layer indices evenly spread over ``n_layers`` (all if fewer)."""
    if count <= 0 or count >= n_layers:
        return np.arange(n_layers)
    return np.unique(np.linspace(0, n_layers - 1, count).round().astype(np.int64))


def slice_planes(model, params: SliceParams, count=40, scale=1.0, units=None, indices=None, heights=None):
    """Slice ``count`` evenly spread planes of a model (or the planes ``indices``, or the
    planes nearest the ``heights`` in mm).

    Returns
    -------
    api.SliceResult
        ``layers`` holds only the planes sliced, each with its index among all the model's
        planes (``layer.index``).
    """
    model, params, plan, bbox, z, warnings = api.prepare(model, params, scale, False, units)
    if count < 0:
        raise ParameterError(f"--layers must be 0 (all) or positive, got {count}")
    if heights is not None:
        indices = np.unique(np.abs(np.asarray(z)[None, :] - np.asarray(heights, float)[:, None]).argmin(axis=1))
    picks = spread(len(z), count) if indices is None else np.asarray(indices, np.int64)
    if len(picks) and (picks.min() < 0 or picks.max() >= len(z)):
        raise ParameterError(f"layers {picks.tolist()}: the model has layers 0 to {len(z) - 1}")
    grid = api.Grid.around(bbox, params.epsilon)
    api.warm_up()
    spans = [(int(i), int(i) + 1) for i in picks]
    results, n_points = [], 0
    jobs = min(params.workers, len(spans))
    if jobs <= 1:
        from threadpoolctl import threadpool_limits

        api.init_worker(model, plan, params, grid, z)
        try:
            with threadpool_limits(1):
                results = [api.run_chunk(s) for s in spans]
        finally:
            api.release_worker()
    else:
        with ProcessPoolExecutor(jobs, mp_context=mp.get_context("fork"), initializer=api.init_worker,
                                 initargs=(model, plan, params, grid, z, True)) as pool:
            results = list(pool.map(api.run_chunk, spans))
    layers = tuple(layer for res in results for layer in res[0])
    n_points = sum(res[2] for res in results)
    return api.SliceResult(params, model, bbox, layers, n_points, {}, {}, warnings)
