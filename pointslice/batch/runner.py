"""Run the parts of a batch: local worker processes (default) or tasks on a Dask cluster."""

from __future__ import annotations

import logging
import sys
import time
import uuid
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

from ..errors import ParameterError, PointsliceError, require
from .summary import write_summary
from .worker import STOP, Status, empty_row, kill_all, run_part


@dataclass(frozen=True)
class BatchSettings:
    """How a batch runs.

    Attributes
    ----------
    jobs : int
        Parts at once (local worker processes, or the local Dask cluster's workers).
    part_jobs : int
        ``--jobs`` of each part's own slice.
    use_cache : bool
        Skip parts already done with the same file bytes and parameters.
    dask : bool
        Run the parts on a local ``dask.distributed`` cluster of ``jobs`` worker processes.
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:8786``); the workers must see the
        model files and the output root at the same paths.
    slabs : int
        Above 1: each part in turn is split by z-range into this many slab tasks (run on the
        Dask workers, or on ``jobs`` local processes); no per-part timeout or memory cap then.
    progress : bool
        A progress bar on a terminal (``--quiet``: none).
    """

    jobs: int = 1
    part_jobs: int = 1
    use_cache: bool = True
    dask: bool = False
    scheduler: str | None = None
    slabs: int = 1
    progress: bool = True

    def __post_init__(self):
        if int(self.jobs) < 1:
            raise ParameterError(f"jobs must be 1 or more, got {self.jobs}")
        if int(self.slabs) < 1:
            raise ParameterError(f"slabs must be 1 or more, got {self.slabs}")
        if int(self.part_jobs) < 0:
            raise ParameterError(f"part-jobs must be 0 (all cores) or more, got {self.part_jobs}")


def _local(parts, root, settings):
    """(index, row) as the parts finish, ``settings.jobs`` worker processes at a time."""
    STOP.clear()
    pool = ThreadPoolExecutor(settings.jobs, thread_name_prefix="part")
    futures = {pool.submit(run_part, p, root, settings.part_jobs, settings.use_cache): p.index for p in parts}
    try:
        for f in as_completed(futures):
            yield futures[f], f.result()
    except BaseException:  # interrupted (Ctrl-C, or the caller stopped early): no part left running
        kill_all()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _dask_client(settings):
    distributed = require("distributed", "dask")
    if settings.scheduler:
        try:
            return distributed.Client(settings.scheduler, timeout="30s"), None
        except (OSError, TimeoutError) as exc:
            raise PointsliceError(f"--scheduler {settings.scheduler}: cannot connect ({exc})") from None
    cluster = distributed.LocalCluster(n_workers=settings.jobs, threads_per_worker=1, processes=True,
                                       memory_limit=0, dashboard_address=None, silence_logs=logging.ERROR)
    return distributed.Client(cluster), cluster


def _dask(parts, root, settings):
    """(index, row) as the parts finish, each part one Dask task (rescheduled if its worker dies)."""
    distributed = require("distributed", "dask")
    client, cluster = _dask_client(settings)
    batch = uuid.uuid4().hex[:12]  # keys of their own: two batches may share a scheduler
    try:
        futures = {client.submit(run_part, p, str(root), settings.part_jobs, settings.use_cache,
                                 key=f"pointslice-{batch}-{p.index}-{p.name}", pure=False): p for p in parts}
        for f in distributed.as_completed(futures):
            part = futures[f]
            try:
                row = f.result()
            except Exception as exc:  # the task itself failed (e.g. its workers kept dying)
                row = empty_row(part, error=f"dask: {type(exc).__name__}: {exc}")
            yield part.index, row
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _slabs(parts, root, settings, slab_jobs):
    """(index, row) of each part in turn, each split into slab tasks over the workers."""
    from .slabs import slab_row

    if settings.dask or settings.scheduler:
        client, cluster = _dask_client(settings)
        close = [client.close] + ([cluster.close] if cluster is not None else [])
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # forkserver: the workers do not inherit this process's threads (a Dask client, tqdm)
        client = ProcessPoolExecutor(settings.jobs, mp_context=mp.get_context("forkserver"))
        close = [client.shutdown]
    try:
        for p in parts:
            yield p.index, slab_row(p, slab_jobs[p.index], root, settings.slabs, client, settings.use_cache)
    finally:
        for fn in close:
            fn()


def _progress(total):
    """A tqdm bar (parts, failures, ETA) on a terminal; nothing when stderr is piped."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="part", desc="batch", dynamic_ncols=True)


def run_batch(parts, root, settings: BatchSettings | None = None, on_part=None, slab_jobs=None):
    """Slice every part into ``root/<part.name>/`` and write ``root/summary.csv`` and ``.json``.

    Parameters
    ----------
    parts : list of Part
    root : str or Path
    settings : BatchSettings, optional
    on_part : callable(row), optional
        Called as each part finishes.
    slab_jobs : dict, optional
        Part index -> :class:`~pointslice.batch.slabs.SlabJob`, needed with ``settings.slabs > 1``.

    Returns
    -------
    rows : list of dict
        Summary rows in manifest order.
    """
    settings = settings or BatchSettings()
    root = Path(root).resolve()
    names = [p.name for p in parts]
    if len(set(names)) != len(names):
        raise ParameterError("batch: two parts share a folder name")
    root.mkdir(parents=True, exist_ok=True)
    run = _dask if (settings.dask or settings.scheduler) else _local
    if settings.slabs > 1:
        def run(parts, root, settings):
            return _slabs(parts, root, settings, slab_jobs)
    rows: dict = {}
    bar = _progress(len(parts)) if settings.progress else None
    failed = 0
    try:
        for index, row in run(parts, root, settings):
            rows[index] = row
            failed += row["status"] != Status.OK.value
            if bar is not None:
                bar.set_postfix(failed=failed, refresh=False)
                bar.update(1)
            if on_part is not None:
                on_part(row)
            write_summary([rows[i] for i in sorted(rows)], root)
    finally:
        if bar is not None:
            bar.close()
    ordered = [rows[p.index] for p in parts]
    write_summary(ordered, root)
    return ordered


def timed_batch(parts, root, settings=None, on_part=None, slab_jobs=None):
    """(rows, wall seconds) of :func:`run_batch`."""
    t0 = time.perf_counter()
    rows = run_batch(parts, root, settings, on_part, slab_jobs)
    return rows, time.perf_counter() - t0
