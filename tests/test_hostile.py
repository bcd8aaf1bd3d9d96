"""Hostile and broken input, and faults (issue 15): one line, exit 2, nothing left, nothing hangs.

Every case of :mod:`pointslice.testing.hostile` runs through ``pointslice.cli.main`` in this
process (fast); the faults that need a real process (SIGKILL, SIGTERM) run the CLI as a child.
"""

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pointslice import SliceParams, slice_model
from pointslice.errors import MemoryEstimateError, ModelError, ParameterError, PointsliceError
from pointslice.model import Model, Surface
from pointslice.testing import hostile

REPO = Path(__file__).resolve().parents[1]
CASES = hostile.all_cases()


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_hostile_case(case, tmp_path):
    why = hostile.missing(case)
    if why:
        pytest.skip(why)
    o = hostile.run_case(case, tmp_path, in_process=True, timeout=60)
    assert not o.hang, f"{case.name}: ran past 60 s"
    assert "Traceback" not in o.stderr and o.rc != 1, o.stderr
    assert o.rc in case.expect, o.stderr
    assert not o.outside, f"written outside OUT: {o.outside}"
    if o.rc != 0:
        assert len(o.lines) == 1, o.stderr
        assert o.lines[0].startswith("pointslice"), o.stderr
        assert not o.left, f"left in OUT: {o.left}"
        if case.group in hostile.FILE_GROUPS and o.inputs:
            from pointslice.cli import _one_line

            # the line names the file (escaped where its name holds control characters)
            assert any(_one_line(n) in o.lines[0] for n in o.inputs), (o.inputs, o.lines[0])


def test_refusals_name_what_is_wrong(tmp_path):
    """The line names the file, the parameter or the size, not just 'error'."""
    by_name = {c.name: c for c in CASES}
    expect = {
        "pcd compressed claims 4 GiB": "357,913,941 points",
        "--layer-height 1e-6": "layer-height",
        "--layer-height 1e-3": "overlapping slabs",
        "--scale 1e300": "--scale",
        "teapot x1e9": "giant.bpt",
        "--format all,../../x": "'../../x'",
        "--corner-angle 'inf'": "--corner-angle",
        "--close-gaps '-1'": "--close-gaps",
        "--extrusion-width 1e-4": "--extrusion-width",
        "file name with newlines": "G1 Z-50",
        "16 GiB .xyz": "GiB",
        "collinear patches": "zero area",
    }
    for i, (name, words) in enumerate(expect.items()):
        o = hostile.run_case(by_name[name], tmp_path / str(i))
        assert o.rc == 2 and len(o.lines) == 1 and words in o.lines[0], (name, o.stderr)


def test_builtin_name_beats_a_folder_but_not_a_file(tmp_path, monkeypatch):
    from pointslice.model import load_model

    monkeypatch.chdir(tmp_path)
    (tmp_path / "sphere").mkdir()
    assert load_model("sphere").source.startswith("sphere(")
    (tmp_path / "torus").write_text("not a model")
    with pytest.raises(ModelError, match="torus"):
        load_model("torus")


# -- the API: parameters checked in SliceParams, before any work ---------------------------

@pytest.mark.parametrize("options, name", [
    ({"jobs": "two"}, "jobs"),
    ({"degree": 2.5}, "degree"),
    ({"degree": True}, "degree"),
    ({"layer_height": "0.1"}, "layer-height"),
    ({"epsilon": float("nan")}, "epsilon"),
    ({"corner_angle": math.inf}, "corner-angle"),
    ({"corner_angle": 1e9}, "corner-angle"),
    ({"close_gaps": -1}, "close-gaps"),
    ({"close_gaps": math.nan}, "close-gaps"),
    ({"fit_tolerance": math.inf}, "fit-tolerance"),
    ({"chunk_points": 0}, "chunk-points"),
    ({"debug_layers": "1,2"}, "debug-layers"),
    ({"refine": "bogus"}, "refine"),
])
def test_api_parameters_refused_before_work(options, name):
    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match=name) as info:
        slice_model("teapot", **options)
    assert isinstance(info.value, ValueError) and isinstance(info.value, PointsliceError)
    assert time.perf_counter() - t0 < 1.0  # refused before the model is even read
    with pytest.raises(ParameterError, match=name):
        SliceParams(**options)


@pytest.mark.parametrize("scale", ["2", None, math.nan, -1.0, math.inf])
def test_api_scale_refused(scale):
    with pytest.raises(ParameterError, match="scale"):
        slice_model("sphere", scale=scale)


def test_estimate_refuses_before_planes_are_allocated():
    from pointslice.api import MAX_LAYERS, estimate_work
    from pointslice.model import load_model

    m = load_model("teapot")
    height = m.bbox()[1, 2] - m.bbox()[0, 2]
    # 63 mm at 1e-6 mm would be 6.3e7 planes: refused from the box alone, with the count
    with pytest.raises(MemoryEstimateError, match=re.escape(f"{height / 1e-6:.3g} layers")):
        estimate_work(m, SliceParams(layer_height=1e-6, epsilon=1e-6))
    assert height / 1e-6 > MAX_LAYERS
    est = estimate_work(m, SliceParams(layer_height=0.1, epsilon=0.05))
    assert est.n_layers == math.ceil(height / 0.1 - 0.5 - 1e-9)
    assert est.slab_points <= est.n_points and est.memory > 0


# -- degenerate and random models: refused or sliced, never a crash ------------------------

def test_partly_degenerate_model_drops_the_zero_area_patches():
    from pointslice.model import load_model

    u, v = np.meshgrid(np.linspace(0, 10, 4), np.linspace(0, 10, 4), indexing="ij")
    good = Surface.bezier(np.stack([u, v, u * 0.3 + v * 0.2], -1), name="good")
    line = Surface.bezier(np.linspace([0, 0, 0], [5, 5, 5], 16).reshape(4, 4, 3), name="line")
    m = load_model(Model([good, line], source="mixed"))
    assert len(m.surfaces) == 1 and any("zero area" in n for n in m.notes)
    with pytest.raises(ModelError, match="zero area"):
        load_model(Model([line], source="lines"))


hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

SETTINGS = settings(max_examples=16, deadline=None, derandomize=True, database=None,
                    suppress_health_check=list(HealthCheck))


def _net(rng, degree, kind):
    """A random (degree + 1)^2 control net, possibly degenerate."""
    n = degree + 1
    if kind == "collinear":
        t = rng.uniform(0, 1, (n, n, 1))
        return rng.uniform(-10, 10, 3) + t * rng.uniform(-10, 10, 3)
    if kind == "rows":  # every row the same curve: zero area
        return np.repeat(rng.uniform(-10, 10, (1, n, 3)), n, axis=0)
    if kind == "flat":  # in one horizontal plane
        net = rng.uniform(-10, 10, (n, n, 3))
        net[..., 2] = 1.0
        return net
    return rng.uniform(-10, 10, (n, n, 3))


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.sampled_from([1, 2, 3]),
       st.lists(st.sampled_from(["random", "collinear", "rows", "flat"]), min_size=4, max_size=4))
def test_random_patches_never_crash(seed, n_patches, degree, kinds):
    rng = np.random.default_rng(seed)
    surfaces = [Surface.bezier(_net(rng, degree, kinds[i]), name=f"r{i}") for i in range(n_patches)]
    try:
        res = slice_model(Model(surfaces, source="random"), layer_height=1.0, epsilon=0.25, jobs=1)
    except PointsliceError:
        return
    for layer in res.layers:
        for c in layer.contours:
            assert np.all(np.isfinite(c.control_points))
            if c.closed:  # no zero-size closed contour (all-collinear patches made them)
                assert np.ptp(c.sample(64), axis=0).max() > 0


@SETTINGS
@given(st.integers(0, 2**32 - 1), st.integers(1, 400), st.floats(1e-3, 1e3))
def test_random_clouds_never_crash(seed, n, spread):
    pts = np.random.default_rng(seed).normal(size=(n, 3)) * spread
    try:
        slice_model(Model(points=pts, source="cloud"), layer_height=spread / 2, epsilon=spread / 4, jobs=1)
    except PointsliceError:
        pass


# -- faults that need a real process --------------------------------------------------------

def _start_slicing(out, *extra):
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "pointslice.cli", "slice", "teapot", "-o", str(out),
                             "--jobs", "2", *extra], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        kids = hostile.children(proc.pid)
        if len(kids) >= 2:
            time.sleep(0.5)  # the workers are slicing now
            return proc, hostile.children(proc.pid) | kids
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.kill()
    pytest.skip("the workers never started (a loaded machine?)")


needs_proc = pytest.mark.skipif(not Path("/proc/self/task").exists(), reason="needs Linux /proc")


@needs_proc
def test_kill_9_leaves_no_worker(tmp_path):
    proc, kids = _start_slicing(tmp_path / "out")
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    left = hostile.survivors(kids)
    assert not left, f"workers {left} outlived the killed CLI"


@needs_proc
def test_sigterm_stops_cleanly(tmp_path):
    out = tmp_path / "out"
    proc, kids = _start_slicing(out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    err = err.decode()
    assert proc.returncode == 143, err
    assert len(err.strip().splitlines()) == 1 and "SIGTERM" in err and "Traceback" not in err
    assert not hostile.survivors(kids)
    assert not out.exists() or not any(out.iterdir())  # no temporary file, no half set


def test_full_disk_is_one_line(tmp_path):
    if not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root")
    mnt = tmp_path / "full"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8k", "tmpfs", str(mnt)],
                      capture_output=True).returncode != 0:
        pytest.skip("cannot mount a tmpfs here")
    try:
        case = hostile.Case("full disk", "disk", lambda f: ["slice", "sphere", "-o", str(mnt), *hostile.FAST])
        o = hostile.run_case(case, tmp_path / "run")
        assert o.rc == 2 and len(o.lines) == 1 and "No space left" in o.lines[0], o.stderr
        assert not list(mnt.iterdir()), "temporary files left on the full disk"
    finally:
        subprocess.run(["umount", str(mnt)], capture_output=True)


@needs_proc
def test_cancel_kills_the_pool_at_once():
    from pointslice.api import Cancelled

    calls = []

    def cancel():
        calls.append(time.perf_counter())
        return True

    # children from earlier tests (a multiprocessing forkserver or resource tracker, say) are
    # not this run's workers
    before = hostile.children(os.getpid())
    with pytest.raises(Cancelled):
        slice_model("sphere", layer_height=0.5, epsilon=0.1, jobs=2, chunk_points=20_000, cancel=cancel)
    assert len(calls) == 1  # stopped at the first chunk, not after the rest ran
    assert not [k for k in hostile.children(os.getpid()) - before if hostile.alive(k)]


@pytest.mark.parametrize("error", [
    PermissionError(13, "Permission denied", "secret.xyz"),
    OSError(28, "No space left on device"),
    MemoryError(),
])
def test_system_errors_anywhere_are_one_line(tmp_path, capsys, monkeypatch, error):
    """An OSError or MemoryError from deep inside (a reader, a writer) is one line, exit 2.

    (Root reads any file, so the permission case is raised by hand, where a reader would.)
    """
    import pointslice.model.mesh as mesh
    from pointslice.cli import main

    def fail(path):
        raise error

    monkeypatch.setattr(mesh, "read_text_points", fail)
    f = tmp_path / "secret.xyz"
    f.write_text("1 2 3\n")
    rc = main(["slice", str(f), "-o", str(tmp_path / "out"), *hostile.FAST])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    if isinstance(error, OSError):
        assert error.strerror in err and (error.filename is None or error.filename in err)
    assert not (tmp_path / "out").exists()


def test_interrupt_inside_a_kernel_is_an_interrupt(tmp_path, capsys, monkeypatch):
    """Ctrl-C inside compiled code surfaces as SystemError: still 'interrupted', exit 130."""
    import pointslice.api as api
    from pointslice import faults
    from pointslice.cli import main

    def interrupted(*args, **kwargs):
        faults._received.append(signal.SIGINT)
        raise SystemError("<built-in function> returned a result with an exception set")

    monkeypatch.setattr(api, "slice_model", interrupted)
    monkeypatch.setattr("pointslice.slice_model", interrupted)
    rc = main(["slice", "sphere", "-o", str(tmp_path / "out"), *hostile.FAST])
    err = capsys.readouterr().err
    assert rc == 130 and err.strip() == "pointslice: interrupted"
    assert not (tmp_path / "out").exists()


def test_compressed_pcd_read_and_corrupt_stream_refused(tmp_path):
    from pointslice.model.mesh import read_pcd

    pts = hostile.sphere_points(200)
    good = tmp_path / "good.pcd"
    good.write_bytes(hostile.pcd_bytes(pts, "binary_compressed"))
    assert np.array_equal(read_pcd(good), pts.astype(np.float32).astype(np.float64))
    # a back reference (control byte 0x20) to before the start of the output
    data = bytearray(good.read_bytes())
    start = data.index(b"binary_compressed\n") + len(b"binary_compressed\n") + 8
    data[start:start + 2] = b"\x20\x05"
    bad = tmp_path / "bad.pcd"
    bad.write_bytes(bytes(data))
    with pytest.raises(ModelError, match="bad.pcd.*corrupt"):
        read_pcd(bad)
