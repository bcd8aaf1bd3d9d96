"""The command line as a user meets it: output files, clear errors, exit codes."""

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.interpolate import BSpline

from pointslice.cli import main


def run(args, capsys):
    rc = main(args)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_slice_writes_layers_json(tmp_path, capsys):
    rc, out, _ = run(["slice", "sphere", "-o", str(tmp_path), "--layer-height", "0.5", "--jobs", "1"], capsys)
    assert rc == 0
    data = json.loads((tmp_path / "layers.json").read_text())
    assert data["units"] == "mm" and data["layer_height"] == 0.5 and data["epsilon"] == 0.05
    t = data["model"]["transform"]
    assert t["scale"] == 1.0 and np.allclose(t["translate"], [0, 0, 20])  # sphere placed on the plate
    assert np.allclose(data["model"]["bbox"], [[-20, -20, 0], [20, 20, 40]], atol=1e-9)
    assert len(data["layers"]) == 80
    layer = data["layers"][40]
    (c,) = layer["contours"]
    k = c["degree"]
    spl = BSpline(np.array(c["knots"]), np.array(c["control_points"]), k)
    xy = spl(np.linspace(c["knots"][k], c["knots"][-k - 1], 1000))
    r = np.sqrt(20**2 - (layer["z"] - 20) ** 2)
    assert np.abs(np.linalg.norm(xy, axis=1) - r).max() < 0.05
    assert c["closed"] and c["max_error"] <= 0.05
    assert "80 layers" in out


@pytest.mark.parametrize(
    "args, words",
    [
        (["--epsilon", "0"], "--epsilon"),
        (["--layer-height", "-1"], "--layer-height"),
        (["--epsilon", "abc"], "--epsilon"),
        (["--epsilon", "100"], "epsilon"),
        (["--epsilon", "0.00001"], "use a larger epsilon"),
        (["--density", "1.5"], "density"),
    ],
)
def test_bad_parameters(tmp_path, capsys, args, words):
    try:
        rc = main(["slice", "sphere", "-o", str(tmp_path)] + args)
    except SystemExit as exc:  # argparse rejects some before the work starts
        rc = exc.code
    err = capsys.readouterr().err
    assert rc == 2
    assert words in err
    assert "Traceback" not in err
    assert not (tmp_path / "layers.json").exists()


def test_bad_parameters_return_code(tmp_path, capsys):
    rc, _, err = run(["slice", "sphere", "-o", str(tmp_path), "--epsilon", "100"], capsys)
    assert rc == 2 and "epsilon" in err and "larger than the model" in err
    assert not (tmp_path / "layers.json").exists()


def test_unknown_builtin_lists_the_valid_ones(tmp_path, capsys):
    rc, _, err = run(["slice", "teapott", "-o", str(tmp_path)], capsys)
    assert rc == 2 and "teapot, sphere, torus, cylinder" in err


def test_unknown_extension_lists_supported(tmp_path, capsys):
    f = tmp_path / "part.xyzzy"
    f.write_text("nothing")
    rc, _, err = run(["slice", str(f), "-o", str(tmp_path)], capsys)
    assert rc == 2 and ".bpt" in err and "part.xyzzy" in err


def test_corrupt_bpt_names_the_file(tmp_path, capsys):
    f = tmp_path / "broken.bpt"
    f.write_text("2\n3 3\n1 2 3\n")
    rc, _, err = run(["slice", str(f), "-o", str(tmp_path)], capsys)
    assert rc == 2 and "broken.bpt" in err and "truncated" in err


def test_missing_file(tmp_path, capsys):
    rc, _, err = run(["slice", str(tmp_path / "none.bpt"), "-o", str(tmp_path)], capsys)
    assert rc == 2 and "no such file" in err


def test_unwritable_output(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    rc, _, err = run(["slice", "sphere", "-o", str(blocker / "sub")], capsys)
    assert rc == 2 and "cannot write" in err


def test_debug_images(tmp_path, capsys):
    rc, out, _ = run(
        ["slice", "torus", "-o", str(tmp_path), "--layer-height", "2", "--jobs", "1",
         "--debug", str(tmp_path / "dbg"), "--debug-layers", "4"],
        capsys,
    )
    assert rc == 0
    names = sorted(p.name for p in (tmp_path / "dbg").iterdir())
    assert names == [f"layer00004_{s}.png" for s in ("0_overview", "1_cells", "2_curves", "3_boundary", "4_fit")]
    assert all((tmp_path / "dbg" / n).stat().st_size > 1000 for n in names)


def test_console_script_no_traceback_when_piped(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "pointslice.cli", "slice", "nope", "-o", str(tmp_path)],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr


def test_cli_import_leaves_heavy_libraries_out():
    """``pointslice --help`` answers without numpy, numba or OpenCascade: they load on first use."""
    code = ("import sys, pointslice, pointslice.cli\n"
            "pointslice.cli.build_parser()\n"
            "print(','.join(m for m in ('numpy', 'numba', 'OCP', 'scipy', 'shapely') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
    # and the lazy names still resolve
    out = subprocess.run([sys.executable, "-c", "import pointslice; print(pointslice.slice_model.__name__)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "slice_model"


def test_python_dash_m_runs_the_cli():
    out = subprocess.run([sys.executable, "-m", "pointslice", "--help"], capture_output=True, text=True)
    assert out.returncode == 0 and "slice" in out.stdout
