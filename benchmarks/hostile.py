"""Hostile input through the real command line: the table of issue 15.

Runs every case of :mod:`pointslice.testing.hostile` as a child process (``--in-process`` for a
quick pass), plus kill -9, SIGTERM and Ctrl-C during slicing, and prints per class of input:
cases tried, clean outcomes (a refusal: exit 2, one line, nothing left; or a success where one
is expected), tracebacks (or exit 1), hangs (past the timeout), refusals whose peak memory
exceeded 1 GiB (memory spent before the estimate refused), runs that left files in OUT, and
runs that wrote outside it, and the largest peak memory of a refusal.

    python benchmarks/hostile.py [--in-process] [--timeout 60] [--only WORD]
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from pointslice.testing import hostile  # noqa: E402

COLUMNS = ("tried", "clean", "tracebacks", "hangs", "memory over", "files left", "outside OUT",
           "peak MiB of a refusal")


def fault_run(sig, folder: Path, timeout=60):
    """Slice the teapot with two workers, send ``sig`` mid-slice; what was left behind.

    Returns (clean, workers_left, files_left, traceback).
    """
    out = folder / "out"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen([sys.executable, "-m", "pointslice.cli", "slice", "teapot", "-o", str(out),
                             "--jobs", "2"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    kids, t0 = set(), time.monotonic()
    while time.monotonic() - t0 < timeout and len(kids) < 2 and proc.poll() is None:
        kids |= hostile.children(proc.pid)
        time.sleep(0.05)
    time.sleep(0.5)
    kids |= hostile.children(proc.pid)
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)  # Ctrl-C reaches the whole process group, workers too
    else:
        proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        _, err = proc.communicate()
    left_workers = hostile.survivors(kids)
    files = [str(p.relative_to(out)) for p in out.rglob("*")] if out.exists() else []
    err = err.decode("utf-8", "replace")
    tb = "Traceback" in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    one_line = sig == signal.SIGKILL or len(lines) == 1
    return (not left_workers and not files and not tb and one_line), left_workers, files, tb


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--in-process", action="store_true", help="call cli.main in this process (fast; no memory figures)")
    ap.add_argument("--timeout", type=int, default=60)
    ap.add_argument("--only", default="", help="only cases whose name contains this")
    ap.add_argument("--no-faults", action="store_true", help="skip the kill -9 / SIGTERM / SIGINT runs")
    args = ap.parse_args()
    rows = defaultdict(lambda: dict.fromkeys(COLUMNS, 0))
    bad = []
    with tempfile.TemporaryDirectory(prefix="pointslice-hostile-") as tmp:
        root = Path(tmp)
        cases = [c for c in hostile.all_cases() if args.only in c.name and not hostile.missing(c)]
        for i, case in enumerate(cases):
            o = hostile.run_case(case, root / f"c{i}", in_process=args.in_process, timeout=args.timeout)
            r = rows[case.group]
            r["tried"] += 1
            r["clean"] += o.clean
            r["tracebacks"] += o.traceback
            r["hangs"] += o.hang
            r["memory over"] += o.over_memory
            r["files left"] += bool(o.left)
            r["outside OUT"] += bool(o.outside)
            if o.rc != 0 and o.peak_rss:
                r["peak MiB of a refusal"] = max(r["peak MiB of a refusal"], round(o.peak_rss / 2**20))
            if not o.clean or o.over_memory:
                bad.append((case.name, o.rc, (o.lines or [""])[-1][:160], o.peak_rss))
            print(f"[{i + 1}/{len(cases)}] {'ok ' if o.clean else 'BAD'} {o.seconds:5.1f} s "
                  f"{(o.peak_rss or 0) / 2**20:6.0f} MiB  {case.name}", file=sys.stderr, flush=True)
        if not args.no_faults:
            for sig in (signal.SIGKILL, signal.SIGTERM, signal.SIGINT):
                for k in range(2):
                    ok, workers, files, tb = fault_run(sig, root / f"f{sig}{k}", args.timeout)
                    r = rows[f"fault: {signal.Signals(sig).name}"]
                    r["tried"] += 1
                    r["clean"] += ok
                    r["tracebacks"] += tb
                    r["files left"] += bool(files) or bool(workers)
                    if not ok:
                        bad.append((signal.Signals(sig).name, None, f"workers {workers} files {files}", None))
    total = dict.fromkeys(COLUMNS, 0)
    print("| class | " + " | ".join(COLUMNS) + " |")
    print("|---" * (len(COLUMNS) + 1) + "|")
    for group, r in rows.items():
        print(f"| {group} | " + " | ".join(str(r[c]) for c in COLUMNS) + " |")
        for c in COLUMNS:
            total[c] = max(total[c], r[c]) if c.startswith("peak") else total[c] + r[c]
    print("| **all** | " + " | ".join(f"**{total[c]}**" for c in COLUMNS) + " |")
    for name, rc, line, rss in bad:
        print(f"not clean: {name!r} rc={rc} {line} {'' if rss is None else f'{rss / 2**20:.0f} MiB'}")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
