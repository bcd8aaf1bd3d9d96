"""The numba warm-up before the workers fork: every kernel a slice runs is compiled by it."""

import numpy as np

from pointslice import api
from pointslice.basis import basis_rows
from pointslice.fitting import bspline
from pointslice.model import surface
from pointslice.slicing import refine


def test_warm_up_compiles_what_the_workers_run():
    api.warm_up()
    # the per-surface plane fits (layers of several surfaces), the surface evaluation and the
    # sampling plan's basis rows (spans given or not): each worker compiled these after the fork
    for kernel in (refine.surface_moments, refine._by_surface_kernel, surface._tensor_points):
        assert kernel.signatures, kernel
    assert len(basis_rows.signatures) == 2


def test_fit_compiles_one_apply_signature():
    api.warm_up()
    t = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    # the solve gives its control points in F order; the curve's own ones may be either
    curve = bspline.fit_chain(np.column_stack([3 * np.cos(t), np.sin(t)]), True, 1e-3, 3, hard_tolerance=1e-2,
                              corner_angle=40.0)
    curve.sample(count=50)
    bspline.check_points(curve, 0.01)
    assert len(bspline._apply.signatures) == 1


def test_warm_up_compiles_the_per_surface_traces():
    # layer._tip_steps' traces: the one kernel a first propeller run still compiled in a worker
    api.warm_up()
    assert refine._traces_kernel.signatures


def test_a_run_after_the_warm_up_command_compiles_nothing(tmp_path):
    # as after `pip install`: an empty numba cache, `pointslice warm-up`, then a run with other
    # settings, a model of several surfaces and printer files adds no kernel to the cache
    import os
    import subprocess
    import sys

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    cli = [sys.executable, "-m", "pointslice"]
    done = subprocess.run([*cli, "warm-up"], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert "compiled kernels cached" in done.stdout
    cached = set((tmp_path / "cache").rglob("*.nbi"))
    assert len(cached) > 20
    run = [*cli, "slice", "teapot", "--epsilon", "0.4", "--layer-height", "0.4", "--format", "svg,gcode,3mf",
           "-o", str(tmp_path / "out"), "-q"]
    done = subprocess.run(run, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert set((tmp_path / "cache").rglob("*.nbi")) == cached
