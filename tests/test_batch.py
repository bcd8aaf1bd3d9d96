"""``pointslice batch``: the same layers as single ``slice`` runs, failures contained, resume."""

import filecmp
import json
import os
import time
from pathlib import Path

import pytest

from pointslice.batch import read_parts
from pointslice.cli import build_parser, main
from pointslice.errors import ParameterError, PointsliceError

COARSE = ["--layer-height", "0.5", "--epsilon", "0.2"]  # fast: tens of layers, a few 1e5 points


def _has_occ():
    try:
        import OCP  # noqa: F401
    except ImportError:
        return False
    return True


def good_parts(shared_model):
    """(manifest row, the same part's ``slice`` arguments) for three quick parts."""
    teapot = str(shared_model("teapot.bpt").resolve())
    if _has_occ():
        screw = str(shared_model("screw.step").resolve())
        third = ({"file": screw}, [screw, *COARSE])  # its top layer stays open at this eps: a warning
    else:
        third = ({"file": "cylinder", "epsilon": "0.25"}, ["cylinder", "--layer-height", "0.5", "--epsilon", "0.25"])
    return [
        ({"file": "sphere", "scale": "0.5"}, ["sphere", "--scale", "0.5", *COARSE]),
        ({"file": teapot, "epsilon": "0.1"}, [teapot, "--layer-height", "0.5", "--epsilon", "0.1"]),
        third,
    ]


def _slice_parser():
    ap = build_parser()
    sub = next(a for a in ap._actions if a.dest == "command")
    return sub.choices["slice"]


def _write_csv(path, rows):
    keys = ["file", "scale", "layer_height", "epsilon", "timeout", "memory_mib"]
    lines = [",".join(keys)] + [",".join(str(r.get(k, "")) for k in keys) for r in rows]
    path.write_text("\n".join(lines) + "\n")


def _rows(root):
    return {r["folder"]: r for r in json.loads((root / "summary.json").read_text())["parts"]}


@pytest.fixture(scope="module")
def batch(tmp_path_factory, shared_model):
    """One batch: three good parts, one that times out, one bad file, one over its memory cap."""
    tmp = tmp_path_factory.mktemp("batch")
    bad = tmp / "bad.bpt"
    bad.write_text("garbage\n")
    rows = [r for r, _ in good_parts(shared_model)] + [
        {"file": "teapot", "epsilon": "0.05", "layer_height": "0.1", "timeout": "1.5"},
        {"file": str(bad)},
        {"file": "torus", "memory_mib": "150"},
    ]
    _write_csv(tmp / "parts.csv", rows)
    root = tmp / "out"
    t0 = time.perf_counter()
    rc = main(["batch", str(tmp / "parts.csv"), "-o", str(root), "--jobs", "2", *COARSE])
    return tmp, root, rc, time.perf_counter() - t0


def test_batch_equals_single_slice_runs(batch, tmp_path, shared_model):
    _, root, rc, _ = batch
    assert rc == 1  # some parts failed, on purpose
    rows = _rows(root)
    names = ["sphere", "teapot", "screw" if _has_occ() else "cylinder"]
    for name, (_, args) in zip(names, good_parts(shared_model)):
        assert rows[name]["status"] == "ok", rows[name]
        assert main(["slice", *args, "-o", str(tmp_path / name), "--jobs", "1"]) == 0
        assert filecmp.cmp(root / name / "layers.json", tmp_path / name / "layers.json", shallow=False), name
        single = json.loads((tmp_path / name / "layers.json").read_text())
        contours = [c for layer in single["layers"] for c in layer["contours"]]
        assert rows[name]["layers"] == len(single["layers"]) > 0
        assert rows[name]["contours"] == len(contours)
        assert rows[name]["open_contours"] == sum(not c["closed"] for c in contours)
        assert rows[name]["peak_mib"] > 50 and rows[name]["seconds"] > 0
    for name in names:  # each warning the part's run printed is counted, one line each
        assert rows[name]["warnings"] == len(rows[name]["warning_lines"])
        assert all("\n" not in w and w for w in rows[name]["warning_lines"])


def test_timed_out_part_is_killed_and_the_others_finish(batch):
    _, root, _, _ = batch
    row = _rows(root)["teapot-2"]  # the second teapot (the built-in) of the manifest
    assert row["status"] == "failed" and "timed out after 1.5 s" in row["error"]
    assert row["seconds"] < 1.5 + 3  # SIGTERM at the deadline, SIGKILL 2 s later at the latest
    folder = str(root / "teapot-2")
    # no process of that part (nor a worker it forked) is left running
    left = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if folder in cmd:
            left.append(pid)
    assert not left
    assert not (root / "teapot-2" / "layers.json").exists()


def test_bad_file_gives_its_error_line(batch):
    tmp, root, _, _ = batch
    row = _rows(root)["bad"]
    assert row["status"] == "failed"
    assert row["error"].startswith(str(tmp / "bad.bpt")) and "not a valid Bezier patch file" in row["error"]
    assert "\n" not in row["error"] and "Traceback" not in row["error"]


def test_memory_cap_fails_the_part(batch):
    _, root, _, _ = batch
    row = _rows(root)["torus"]
    assert row["status"] == "failed" and "out of memory" in row["error"] and "150 MiB" in row["error"]


def test_summary_csv_matches_json(batch):
    import csv

    _, root, _, _ = batch
    with open(root / "summary.csv") as fh:
        table = list(csv.DictReader(fh))
    rows = _rows(root)
    assert [r["folder"] for r in table] == ["sphere", "teapot", table[2]["folder"], "teapot-2", "bad", "torus"]
    for r in table:
        assert r["status"] == rows[r["folder"]]["status"] and r["error"] == rows[r["folder"]]["error"]
        assert int(r["layers"]) == rows[r["folder"]]["layers"]


def test_resume_skips_done_parts(batch, shared_model):
    tmp, root, _, first_wall = batch
    before = _rows(root)
    manifest = tmp / "again.json"
    manifest.write_text(json.dumps({"parts": [{"file": r.pop("file"), "params": r} for r, _ in good_parts(shared_model)]}))
    t0 = time.perf_counter()
    assert main(["batch", str(manifest), "-o", str(root), "--jobs", "2", *COARSE]) == 0
    wall = time.perf_counter() - t0
    after = _rows(root)
    assert len(after) == 3 and all(r["cached"] for r in after.values())
    for name, row in after.items():
        assert {**row, "cached": False} == before[name]
    assert wall < first_wall / 5
    # changed parameters are a different key: sliced again
    parts = read_parts(str(manifest), _slice_parser(), {"layer_height": "0.6", "epsilon": "0.2"})
    from pointslice.batch.cache import cached_row, part_key

    assert cached_row(root / parts[0].name, part_key(parts[0])) is None
    # --no-cache slices again (a second batch in the same process), to the same file
    teapot = tmp / "teapot.json"
    teapot.write_text(json.dumps([good_parts(shared_model)[1][0]]))
    kept = (root / "teapot" / "layers.json").read_bytes()
    assert main(["batch", str(teapot), "-o", str(root), "--no-cache", *COARSE]) == 0
    (row,) = _rows(root).values()
    assert row["status"] == "ok" and not row["cached"] and row["seconds"] > 0
    assert (root / "teapot" / "layers.json").read_bytes() == kept


def test_manifest_errors_name_the_part(tmp_path):
    p = _slice_parser()
    (tmp_path / "a.csv").write_text("file,layer_hight\nsphere,0.5\n")
    with pytest.raises(ParameterError, match=r"part 1: unknown option 'layer_hight'"):
        read_parts(str(tmp_path / "a.csv"), p)
    (tmp_path / "b.csv").write_text("file,layer_height\nsphere,0.5\nsphere,-1\n")
    with pytest.raises(ParameterError, match=r"part 2: --layer-height: .*positive"):
        read_parts(str(tmp_path / "b.csv"), p)
    (tmp_path / "c.json").write_text('[{"file": "sphere", "jobs": 4}]')
    with pytest.raises(ParameterError, match="set by the batch"):
        read_parts(str(tmp_path / "c.json"), p)
    with pytest.raises(PointsliceError, match="no file matches"):
        read_parts(str(tmp_path / "*.step"), p)
    (tmp_path / "d.csv").write_text("name,scale\nx,1\n")
    with pytest.raises(PointsliceError, match="'file' column"):
        read_parts(str(tmp_path / "d.csv"), p)


def test_folder_names_safe_and_unique(tmp_path):
    from pointslice.batch.manifest import safe_name

    for sub in ("x", "y"):
        (tmp_path / sub).mkdir()
        (tmp_path / sub / "my part (v2).bpt").write_text("1\n")
    parts = read_parts(str(tmp_path / "**" / "*.bpt"), _slice_parser())
    assert [p.name for p in parts] == ["my_part_v2", "my_part_v2-2"]
    assert all(Path(p.model).is_absolute() for p in parts)
    assert safe_name("..hidden.bpt") == "hidden" and safe_name("/a/b/../...step") == "part"
    assert safe_name("Zahnrad ü 5.STEP") == "Zahnrad_5"


def _has_distributed():
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.fixture(scope="module")
def cluster():
    import distributed

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, memory_limit=0,
                                  dashboard_address=None) as c:
        yield c


def _kill_a_busy_worker(scheduler, root, names, killed, done):
    """SIGKILL the worker running one of ``names`` as soon as that part has started."""
    import signal

    import distributed

    with distributed.Client(scheduler) as client:
        pids = client.run(os.getpid)
        while not done.is_set():
            for addr, keys in client.processing().items():
                started = [k for k in keys if any(k.endswith(f"-{n}") and (root / n / "slice.log").exists()
                                                  for n in names)]
                if started and addr in pids:
                    os.kill(pids[addr], signal.SIGKILL)
                    killed.append((addr, started[0]))
                    return
            time.sleep(0.1)


@pytest.mark.skipif(not _has_distributed(), reason="needs the dask extra: pip install 'pointslice[dask]'")
def test_dask_batch_equals_local_and_survives_a_killed_worker(batch, cluster, tmp_path):
    import threading

    from pointslice.batch import BatchSettings, run_batch
    from pointslice.batch.cache import part_key

    tmp, local_root, _, _ = batch
    parts = [p for p in read_parts(str(tmp / "parts.csv"), _slice_parser(), {"layer_height": "0.5", "epsilon": "0.2"})
             if p.name not in ("bad", "torus")]  # three good parts and the one that times out
    good = [p.name for p in parts if p.name != "teapot-2"]
    root = tmp_path / "dask"
    killed, done = [], threading.Event()
    killer = threading.Thread(target=_kill_a_busy_worker, args=(cluster.scheduler_address, root, good, killed, done))
    killer.start()
    try:
        rows = run_batch(parts, root, BatchSettings(scheduler=cluster.scheduler_address, use_cache=False))
    finally:
        done.set()
        killer.join()
    assert killed, "no worker was killed mid-part"
    by_name = {r["folder"]: r for r in rows}
    for name in good:  # the killed worker's part ran again elsewhere: nothing lost, nothing different
        assert by_name[name]["status"] == "ok", by_name[name]
        assert filecmp.cmp(root / name / "layers.json", local_root / name / "layers.json", shallow=False), name
        assert by_name[name]["key"] == part_key(next(p for p in parts if p.name == name))
    assert by_name["teapot-2"]["status"] == "failed" and "timed out after 1.5 s" in by_name["teapot-2"]["error"]


def _slab_job(shared_model):
    from pointslice.batch.slabs import SlabJob
    from pointslice.params import SliceParams

    # small chunks, so that this small model has several: the slabs follow the chunks
    params = SliceParams(layer_height=0.1, epsilon=0.05, chunk_points=20_000, jobs=1)
    return SlabJob(str(shared_model("teapot.bpt").resolve()), params)


def _single_layers_json(job, path):
    from pointslice import slice_model
    from pointslice.export import write_layers_json

    return write_layers_json(slice_model(job.model, params=job.params), path)


def test_slabs_in_process_equal_the_single_run(tmp_path, shared_model):
    from pointslice.batch.slabs import slice_by_slabs
    from pointslice.export import write_layers_json

    job = _slab_job(shared_model)
    result, info = slice_by_slabs(job, 3)
    assert len(info["slabs"]) == 3
    assert info["slabs"][0][0] == 0 and info["slabs"][-1][1] == len(result.layers)
    assert all(a[1] == b[0] for a, b in zip(info["slabs"], info["slabs"][1:]))  # they tile the layers
    write_layers_json(result, tmp_path / "slabs.json")
    assert filecmp.cmp(_single_layers_json(job, tmp_path / "single.json"), tmp_path / "slabs.json", shallow=False)


@pytest.mark.skipif(not _has_distributed(), reason="needs the dask extra: pip install 'pointslice[dask]'")
def test_slabs_on_dask_equal_the_single_run(cluster, tmp_path, shared_model):
    import distributed

    from pointslice.batch.slabs import slice_by_slabs
    from pointslice.export import write_layers_json

    job = _slab_job(shared_model)
    with distributed.Client(cluster) as client:
        result, info = slice_by_slabs(job, 2, client)
    assert len(info["slabs"]) == 2
    write_layers_json(result, tmp_path / "slabs.json")
    assert filecmp.cmp(_single_layers_json(job, tmp_path / "single.json"), tmp_path / "slabs.json", shallow=False)


def test_interrupted_batch_leaves_no_process(tmp_path):
    import signal
    import subprocess
    import sys

    (tmp_path / "parts.json").write_text('["teapot", "torus"]')
    root = tmp_path / "out"
    # SIGINT at its default (a shell's background job would have it ignored)
    proc = subprocess.Popen([sys.executable, "-m", "pointslice.cli", "batch", str(tmp_path / "parts.json"), "-o", str(root),
                             "--jobs", "2", "--part-jobs", "2"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))

    def mine():
        out = []
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                if str(root).encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                    out.append(pid)
            except OSError:
                pass
        return out

    deadline = time.monotonic() + 60
    while not (root / "teapot" / "slice.log").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)  # the parts are importing or slicing
    assert len(mine()) >= 3  # the batch and its two parts
    proc.send_signal(signal.SIGINT)
    out = proc.communicate(timeout=30)[0].decode()
    assert proc.returncode == 130 and "interrupted" in out
    time.sleep(0.5)
    assert mine() == []
