"""Run one part in its own process group, under its limits, and read back its summary row.

Used as it is by the local pool (one thread per running part) and as a Dask task (on the
worker's machine): the part's folder is the only thing written, and the row is plain data.
"""

from __future__ import annotations

import enum
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from .cache import cached_row, forget, part_key, remember

#: Exit code of a part that ran out of its memory cap (see ``child.py``).
EXIT_MEMORY = 3
LOG = "slice.log"
#: Seconds between SIGTERM and SIGKILL for a part that is stopped.
GRACE = 2.0
_POLL = (0.01, 0.2)  # first and longest wait between checks of a running part
_ERROR_PREFIX = "pointslice: error: "


class Status(str, enum.Enum):
    OK = "ok"
    FAILED = "failed"


#: Process groups of the parts running in this process, so that an interrupt kills them all.
_LIVE: set = set()
_LIVE_LOCK = threading.Lock()
STOP = threading.Event()


def _signal_group(pgid, sig):
    try:
        os.killpg(pgid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def kill_all():
    """Stop every running part of this process (an interrupted batch leaves no orphans)."""
    STOP.set()
    with _LIVE_LOCK:
        for pgid in list(_LIVE):
            _signal_group(pgid, signal.SIGKILL)


def _child_env():
    # the workers import this very package, wherever it was imported from
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def _wait(pid, deadline):
    """(wait status, rusage, why stopped or None), killing the group at the deadline or on STOP."""
    delay = _POLL[0]
    stopped = None
    term_at = None
    while True:
        got, status, usage = os.wait4(pid, os.WNOHANG)
        if got:
            return status, usage, stopped
        now = time.monotonic()
        if stopped is None and (now > deadline or STOP.is_set()):
            stopped = "timeout" if now > deadline else "interrupted"
            _signal_group(pid, signal.SIGTERM)
            term_at = now
        elif stopped is not None and now - term_at > GRACE:
            _signal_group(pid, signal.SIGKILL)
        time.sleep(delay)
        delay = min(delay * 2, _POLL[1])


def _counts(layers_json: Path):
    data = json.loads(layers_json.read_text())
    contours = [c for layer in data["layers"] for c in layer["contours"]]
    return len(data["layers"]), len(contours), sum(not c["closed"] for c in contours)


def _error_line(lines, code, part):
    errors = [ln[len(_ERROR_PREFIX):] for ln in lines if ln.startswith(_ERROR_PREFIX)]
    cap = f"the part's cap of {part.memory_mib:g} MiB (--memory-mib) was reached"
    if code == EXIT_MEMORY or any(ln.startswith("MemoryError") for ln in lines[-3:]) or \
            (errors and "out of memory" in errors[-1]):
        # the slice's own message, or the worker's, made to name the cap
        why = errors[-1] if errors else "out of memory"
        return why if (cap in why or not part.memory_mib) else f"{why}: {cap}"
    if errors:
        return errors[-1]
    if code < 0:
        name = signal.Signals(-code).name
        cap = f" (memory cap {part.memory_mib:g} MiB)" if part.memory_mib else ""
        return f"the worker process was killed by {name}{cap}"
    tail = next((ln for ln in reversed(lines) if ln.strip()), "")
    return f"exit code {code}: {tail.strip()}" if tail else f"exit code {code}"


def empty_row(part, status=Status.FAILED, error=""):
    return {"file": part.model, "folder": part.name, "status": Status(status).value, "seconds": 0.0,
            "peak_mib": 0.0, "layers": 0, "contours": 0, "open_contours": 0, "warnings": 0,
            "error": error, "cached": False, "warning_lines": [], "key": ""}


def start_part(part, root, use_cache=True):
    """The part's folder made and its cache key, or the row that ends it already.

    Returns
    -------
    folder : Path
    key : str
    row : dict or None
        The cached row (``use_cache`` and the folder's marker holds this key), or a failed row
        (folder not writable, file not readable); None when the part is to run, its folder's
        old marker then forgotten.
    """
    folder = Path(root) / part.name
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return folder, "", empty_row(part, error=f"{folder}: cannot write here ({exc.strerror or exc})")
    try:
        key = part_key(part)
    except OSError as exc:
        return folder, "", empty_row(part, error=f"{part.model}: cannot read ({exc.strerror or exc})")
    if use_cache and (row := cached_row(folder, key)) is not None:
        return folder, key, {**row, "cached": True}
    forget(folder)
    return folder, key, None


def run_part(part, root, part_jobs=1, use_cache=True, python=None) -> dict:
    """Slice one part in a worker process; never raises for the part's own failures.

    Parameters
    ----------
    part : Part
    root : str or Path
        Output root; the part writes ``root/part.name/`` only.
    part_jobs : int
        ``--jobs`` of the part's own ``slice`` (its worker processes are in its process group).
    use_cache : bool
        Skip the part when its folder holds a marker with the same key.
    python : str, optional
        Interpreter of the worker process (default this one).

    Returns
    -------
    dict
        The summary row (see :data:`pointslice.batch.summary.FIELDS`).
    """
    folder, key, row = start_part(part, root, use_cache)
    if row is not None:
        return row
    cmd = [python or sys.executable, "-m", "pointslice.batch.child", str(part.memory_mib), "slice", part.model,
           "-o", str(folder), "--jobs", str(part_jobs), *part.args]
    deadline = time.monotonic() + part.timeout if part.timeout > 0 else float("inf")
    t0 = time.perf_counter()
    with open(folder / LOG, "wb") as log:
        # a session of its own: the part and any workers it starts are one process group
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                env=_child_env(), start_new_session=True)
    with _LIVE_LOCK:
        _LIVE.add(proc.pid)
    try:
        status, usage, stopped = _wait(proc.pid, deadline)
    finally:
        _signal_group(proc.pid, signal.SIGKILL)  # whatever the part left running
        with _LIVE_LOCK:
            _LIVE.discard(proc.pid)
    code = os.waitstatus_to_exitcode(status)
    proc.returncode = code
    seconds = time.perf_counter() - t0
    lines = (folder / LOG).read_text(errors="replace").splitlines()
    warnings = [ln[len("warning: "):] for ln in lines if ln.startswith("warning: ")]
    row = {**empty_row(part), "seconds": round(seconds, 3), "peak_mib": round(usage.ru_maxrss / 1024, 1),
           "warnings": len(warnings), "warning_lines": warnings, "key": key}
    if stopped == "timeout":
        return {**row, "error": f"timed out after {part.timeout:g} s (the part's processes were killed)"}
    if stopped:
        return {**row, "error": "interrupted"}
    if code != 0:
        return {**row, "error": _error_line(lines, code, part)}
    try:
        layers, contours, n_open = _counts(folder / "layers.json")
    except (OSError, ValueError, KeyError) as exc:
        return {**row, "error": f"{folder / 'layers.json'}: unreadable after the run ({exc})"}
    row.update(status=Status.OK.value, layers=layers, contours=contours, open_contours=n_open)
    remember(folder, key, row)
    return row
