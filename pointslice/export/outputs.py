"""One consistent output set per folder: stale files of an earlier run removed, a manifest last.

A run first marks the folder's ``manifest.json`` incomplete (keeping the list of what the
earlier run wrote), writes its files, removes the files pointslice wrote before that this run
did not write (a shorter model's extra PNG masks, the G-code of a run that had ``--format
gcode``), and writes the manifest (each file's size and SHA-256, the parameters) last. A
reader that finds ``"complete": true`` knows that every listed file belongs to one run.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import asdict
from enum import Enum
from pathlib import Path

from .atomic import atomic_write

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "pointslice-manifest"

#: Files pointslice writes, relative to the output folder. Only these are ever removed.
OWN_FILES = re.compile(
    r"(layers\.(json|cli|svg|dxf|gcode|3dm)|layers_binary\.cli|preview\.html"
    r"|svg/layer\d{5}\.svg|png/layer\d{5}\.png)"
)
#: SL1 archives are named after the model: removed only when a manifest lists them.
OWN_SL1 = re.compile(r"[A-Za-z0-9_-]{1,200}\.sl1")


def _listed(outdir: Path):
    """Relative paths an earlier manifest lists (files and earlier candidates), filtered to
    names pointslice writes, so a forged manifest cannot make us delete anything else."""
    try:
        data = json.loads((outdir / MANIFEST).read_text(encoding="utf-8"))
        names = [f["path"] for f in data.get("files", [])] + list(data.get("previous", []))
    except (OSError, ValueError, TypeError, AttributeError, KeyError):
        return set()
    return {n for n in names if isinstance(n, str) and (OWN_FILES.fullmatch(n) or OWN_SL1.fullmatch(n))}


def _present(outdir: Path):
    """pointslice's own file names present in ``outdir`` now (folders that are symlinks are
    not looked into)."""
    found = set()
    for sub in ("", "svg", "png"):
        folder = outdir / sub if sub else outdir
        if (sub and folder.is_symlink()) or not folder.is_dir():
            continue
        for p in folder.iterdir():
            rel = f"{sub}/{p.name}" if sub else p.name
            if OWN_FILES.fullmatch(rel):
                found.add(rel)
    return found


def begin(outdir):
    """Mark the folder's set incomplete before the first file is written; returns the names
    of the earlier run's files."""
    outdir = Path(outdir)
    previous = _listed(outdir)
    if (outdir / MANIFEST).exists() or previous:
        with atomic_write(outdir / MANIFEST) as fh:
            json.dump({"format": MANIFEST_FORMAT, "complete": False, "previous": sorted(previous)}, fh, indent=1)
    return previous


def _sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _plain(value):
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # JSON has no inf or nan
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


def finish(outdir, written, parameters, previous=()):
    """Remove the stale files, then write the manifest; returns (manifest path, removed names).

    Parameters
    ----------
    written : iterable of Path
        Every file this run wrote.
    parameters : dict
        What made them (slicing parameters, profile, formats, model), JSON-able.
    """
    outdir = Path(outdir)
    rel = {Path(p).resolve().relative_to(outdir.resolve()).as_posix(): Path(p) for p in written}
    stale = sorted((_present(outdir) | set(previous)) - set(rel))
    for name in stale:
        try:
            (outdir / name).unlink()  # unlink removes a symlink itself, never its target
        except FileNotFoundError:
            pass
    for sub in ("svg", "png"):  # our own folders, once emptied
        folder = outdir / sub
        if folder.is_dir() and not folder.is_symlink() and not any(folder.iterdir()):
            folder.rmdir()
    files = [{"path": name, "size": p.stat().st_size, "sha256": _sha256(p)} for name, p in sorted(rel.items())]
    manifest = {"format": MANIFEST_FORMAT, "complete": True, "files": files, "parameters": _plain(parameters)}
    path = outdir / MANIFEST
    with atomic_write(path) as fh:
        json.dump(manifest, fh, indent=1, allow_nan=False, default=str)
    return path, stale


def run_parameters(result, formats, options):
    """The manifest's record of what made the files."""
    return {
        "model": result.model.source,
        "scale": result.model.scale,
        "slicing": asdict(result.params),
        "profile": asdict(options.profile),
        "formats": list(formats),
        "center_on_bed": options.center_on_bed,
    }
