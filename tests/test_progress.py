"""Progress bars: on a terminal only, never with --quiet; the library reports by callback."""

from __future__ import annotations

import fcntl
import os
import pty
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest

from pointslice import slice_model
from pointslice.export.common import ExportOptions
from pointslice.export.formats import write_outputs
from pointslice.export.profiles import load_profile

ROOT = Path(__file__).resolve().parents[1]
SLICE = ["slice", "sphere", "--layer-height", "1", "--epsilon", "0.2", "--jobs", "1", "--format", "svg,html"]


def _run(args, tty):
    """(stdout, stderr) of the CLI, with stderr on a 40 x 120 pseudo-terminal when ``tty``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-c", "import sys; from pointslice.cli import main; sys.exit(main())", *args]
    if not tty:
        run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
        return run.stdout, run.stderr
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=slave, env=env)
    os.close(slave)
    err = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed its end
            break
        if not chunk:
            break
        err += chunk
    out = proc.communicate(timeout=300)[0]
    os.close(master)
    return out.decode(), err.decode(errors="replace")


def test_bars_on_a_terminal(tmp_path):
    out, err = _run([*SLICE, "-o", str(tmp_path)], tty=True)
    assert "slicing:" in err and "writing:" in err and "%|" in err, err[-500:]
    assert "layers.svg" in out


def test_no_bars_when_piped_and_nothing_with_quiet(tmp_path):
    out, err = _run([*SLICE, "-o", str(tmp_path)], tty=False)
    assert "%|" not in err and "slicing:" not in err
    assert "html:" in out
    out, err = _run([*SLICE, "-o", str(tmp_path), "--quiet"], tty=True)
    assert out == "" and "%|" not in err and "slicing:" not in err, (out, err)
    assert (tmp_path / "preview.html").exists()


def test_exporters_report_each_format(tmp_path):
    res = slice_model("sphere", layer_height=2.0, epsilon=0.2, jobs=1)
    calls = []
    write_outputs(res, tmp_path, ["svg", "html"], ExportOptions(load_profile(None)),
                  progress=lambda done, total, name: calls.append((done, total, name)))
    assert calls[0] == (0, 3, "json") and calls[-1][0] == calls[-1][1] == 3
    # one whole-number call as each format starts, in order; the layer-by-layer SVG also
    # reports fractions of its share in between (never backwards)
    assert [c[2] for c in calls if c[0] == int(c[0])][1:3] == ["svg", "html"]
    done = [c[0] for c in calls]
    assert done == sorted(done)
    assert any(1 < d < 2 for d in done)


@pytest.mark.parametrize("command", ["view", "figures", "accuracy", "info", "batch", "slice"])
def test_every_command_has_quiet(command):
    from pointslice.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert "--quiet" in sub.choices[command].format_help()
