"""How big the preview page is and how fast it opens in headless Chromium.

    python benchmarks/preview.py OUT_DIR [OUT_DIR ...] [--runs 3]

Each OUT_DIR is a folder ``pointslice slice`` wrote (``pointslice slice -o out --format html``
for the teapot at defaults). The page is written again (``pointslice view``), then opened
``--runs`` times in a fresh headless Chromium; per folder the table gives the layers, the
page's size, the time to write it, the page's own time from navigation to its first drawing
(``ready_ms``, from ``performance.now()``) and the wall time of Chromium's start, load, DOM dump
and exit.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader", "--window-size=1200,800"]


def open_once(exe, page, layer):
    with tempfile.TemporaryDirectory() as profile:
        t0 = time.perf_counter()
        run = subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", "--dump-dom",
                              f"{page.as_uri()}#layer={layer}"], capture_output=True, text=True, timeout=120)
        wall = time.perf_counter() - t0
    m = re.search(r'<pre id="state">(.*?)</pre>', run.stdout)
    if not m:
        raise SystemExit(f"{page}: no state in the page: {run.stderr[-500:]}")
    state = json.loads(m.group(1))
    return state["ready_ms"], wall, state["errors"], state["webgl"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folders", nargs="+", type=Path)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args(argv)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from pointslice.export.html import view_folder

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise SystemExit("no chromium on this machine")
    print(f"{'folder':<28} {'layers':>6} {'MiB':>6} {'write s':>8} {'ready ms':>14} {'chromium s':>14} errors webgl")
    for folder in args.folders:
        t0 = time.perf_counter()
        page = view_folder(folder)
        write = time.perf_counter() - t0
        n = len(json.loads((folder / "layers.json").read_text())["layers"])
        runs = [open_once(exe, page, n // 2) for _ in range(args.runs)]
        ready = [r[0] for r in runs]
        wall = [r[1] for r in runs]
        print(f"{str(folder)[-28:]:<28} {n:>6} {page.stat().st_size / 2**20:>6.2f} {write:>8.2f} "
              f"{min(ready):>6.0f} - {max(ready):<5.0f} {min(wall):>6.2f} - {max(wall):<5.2f} "
              f"{max(r[2] for r in runs):>6} {all(r[3] for r in runs)}")


if __name__ == "__main__":
    main()
