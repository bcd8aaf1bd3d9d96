"""The parts of a batch: a CSV or JSON manifest, or a glob, turned into :class:`Part` records.

A manifest row names a file (or a built-in model) and, optionally, any option of
``pointslice slice`` (``scale``, ``units``, ``layer_height``, ``epsilon``, ...), plus the
batch's own per-part limits ``timeout`` (s) and ``memory_mib``. Options are checked here, with
the same parsers the ``slice`` command uses, so a typo stops the batch before any work.
"""

from __future__ import annotations

import argparse
import csv
import glob
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ParameterError, PointsliceError

#: ``slice`` options a part may not set: the batch decides the folder and the workers.
RESERVED = frozenset({"help", "model", "output", "jobs", "debug", "debug_layers", "quiet"})
#: Per-part limits a manifest row may set besides the slice options.
LIMITS = ("timeout", "memory_mib")
_TRUE = {"1", "true", "yes", "on", "y"}
_FALSE = {"", "0", "false", "no", "off", "n"}


@dataclass(frozen=True)
class Part:
    """One model of a batch.

    Attributes
    ----------
    index : int
        Position in the manifest (the summary keeps this order).
    name : str
        Folder under the output root: from the file name, safe and unique in the batch.
    model : str
        Absolute file path, or a built-in model's name.
    args : tuple of str
        ``slice`` options for this part (without the model, ``-o`` and ``--jobs``), sorted by
        option so that equal parameters give equal cache keys.
    timeout : float
        Seconds (0: none).
    memory_mib : float
        Address-space cap of the worker process, MiB (0: none).
    """

    index: int
    name: str
    model: str
    args: tuple = ()
    timeout: float = 0.0
    memory_mib: float = 0.0
    options: dict = field(default_factory=dict, compare=False)


def option_table(slice_parser: argparse.ArgumentParser) -> dict:
    """``dest -> action`` for the ``slice`` options a part may set."""
    return {a.dest: a for a in slice_parser._actions if a.option_strings and a.dest not in RESERVED}


def _convert(action, value, where):
    """A manifest value through the slice option's own parser; None where the option is off."""
    flag = action.option_strings[-1]
    if isinstance(action, argparse._StoreTrueAction):
        text = str(value).strip().lower()
        if text not in _TRUE | _FALSE:
            raise ParameterError(f"{where}: {flag} is a switch: give true or false, got {value!r}")
        return True if text in _TRUE else None
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    text = str(value).strip()
    if action.type is not None:
        try:
            action.type(text)
        except (argparse.ArgumentTypeError, ValueError, TypeError) as exc:
            raise ParameterError(f"{where}: {flag}: {exc}") from None
    if action.choices is not None and text not in action.choices:
        raise ParameterError(f"{where}: {flag}: {text!r} is not one of {', '.join(map(str, action.choices))}")
    return text


def part_args(options: dict, table: dict) -> tuple:
    """``{dest: text or True}`` -> slice arguments, sorted by option."""
    out = []
    for dest in sorted(options):
        value = options[dest]
        flag = table[dest].option_strings[-1]
        out += [flag] if value is True else [flag, value]
    return tuple(out)


def _normal_key(key: str) -> str:
    return str(key).strip().lstrip("-").lower().replace("-", "_")


def _row_options(row: dict, table: dict, where: str):
    """Split a manifest row into (slice options, limits); unknown columns are errors."""
    options, limits = {}, {}
    for raw, value in row.items():
        key = _normal_key(raw)
        if key in ("file", "model", "params", "name"):
            continue
        if key in LIMITS:
            if value is None or str(value).strip() == "":
                continue
            try:
                limits[key] = float(value)
            except ValueError:
                raise ParameterError(f"{where}: {key} must be a number, got {value!r}") from None
            if limits[key] < 0:
                raise ParameterError(f"{where}: {key} must be 0 (none) or more, got {value!r}")
            continue
        if key not in table:
            if key in RESERVED:
                raise ParameterError(f"{where}: {raw!r} is set by the batch, not per part")
            raise ParameterError(f"{where}: unknown option {raw!r} (slice options: "
                                 f"{', '.join(sorted(table))}; limits: {', '.join(LIMITS)})")
        converted = _convert(table[key], value, where)
        if converted is not None:
            options[key] = converted
    return options, limits


def safe_name(model: str) -> str:
    """A folder name from a file name: letters, digits, ``._-`` only, never hidden or empty."""
    stem = Path(model).name
    for suffix in (".gz", ".bz2", ".xz"):
        stem = stem.removesuffix(suffix)
    stem = Path(stem).stem or stem
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", stem).strip("._-")
    return name[:80] or "part"


def _unique(names):
    seen, out = {}, []
    taken = {n.lower() for n in names}
    for n in names:
        base = n.lower()
        if base not in seen:
            seen[base] = 1
            out.append(n)
            continue
        k = seen[base]
        while True:
            k += 1
            cand = f"{n}-{k}"
            if cand.lower() not in taken:
                break
        seen[base] = k
        taken.add(cand.lower())
        out.append(cand)
    return out


def _resolve(entry: str, base: Path) -> str:
    from ..model import BUILTINS

    p = Path(entry).expanduser()
    if not p.is_absolute():
        p = base / p
    if entry.lower() in BUILTINS and not p.exists():
        return entry.lower()
    return str(p.resolve())


def _read_rows(source: Path):
    """(rows, base folder) of a CSV or JSON manifest."""
    where = str(source)
    try:
        text = source.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise PointsliceError(f"{where}: cannot read the manifest ({getattr(exc, 'strerror', None) or exc})") from None
    if source.suffix.lower() == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise PointsliceError(f"{where}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
        if isinstance(data, dict):
            data = data.get("parts")
        if not isinstance(data, list):
            raise PointsliceError(f"{where}: expected a list of parts (or {{\"parts\": [...]}})")
        rows = []
        for i, item in enumerate(data):
            if isinstance(item, str):
                item = {"file": item}
            if not isinstance(item, dict):
                raise PointsliceError(f"{where}: part {i + 1}: expected a file name or an object, got {item!r}")
            params = item.get("params") or {}
            if not isinstance(params, dict):
                raise PointsliceError(f"{where}: part {i + 1}: 'params' must be an object")
            rows.append({**params, **item})
        return rows
    rows = list(csv.DictReader(text.splitlines()))
    if rows and not ({"file", "model"} & {_normal_key(k) for k in rows[0]}):
        raise PointsliceError(f"{where}: the CSV manifest needs a 'file' column (header: {', '.join(rows[0])})")
    return rows


def read_parts(source: str, slice_parser, defaults: dict | None = None, timeout=0.0, memory_mib=0.0):
    """The parts of a manifest file (``.csv``, ``.json``) or a glob.

    Parameters
    ----------
    source : str
        A manifest, or a glob pattern (``models/*.step``; ``**`` recurses).
    slice_parser : argparse.ArgumentParser
        The ``slice`` command's parser: its options are the ones a part may set.
    defaults : dict, optional
        ``{dest: text or True}``: options for every part (a row's own values win).
    timeout, memory_mib : float
        Limits for parts that do not set their own.

    Returns
    -------
    list of Part
    """
    table = option_table(slice_parser)
    defaults = dict(defaults or {})
    path = Path(source).expanduser()
    if path.is_file() and path.suffix.lower() in (".csv", ".json"):
        base = path.resolve().parent
        entries = []
        for i, row in enumerate(_read_rows(path)):
            where = f"{source}: part {i + 1}"
            model = row.get("file", row.get("model"))
            if model is None:
                model = next((v for k, v in row.items() if _normal_key(k) in ("file", "model")), None)
            if not isinstance(model, str) or not model.strip():
                raise PointsliceError(f"{where}: no file given")
            options, limits = _row_options(row, table, where)
            entries.append((_resolve(model.strip(), base), {**defaults, **options}, limits, row.get("name")))
    else:
        matches = sorted(glob.glob(str(path), recursive=True))
        files = [m for m in matches if Path(m).is_file()]
        if not files:
            raise PointsliceError(f"{source}: no manifest (.csv, .json) and no file matches this pattern")
        entries = [(str(Path(f).resolve()), dict(defaults), {}, None) for f in files]
    if not entries:
        raise PointsliceError(f"{source}: the manifest lists no parts")
    names = _unique([safe_name(str(name)) if name else safe_name(m) for m, _, _, name in entries])
    return [
        Part(i, name, model, part_args(opts, table), lim.get("timeout", timeout), lim.get("memory_mib", memory_mib), opts)
        for i, (name, (model, opts, lim, _)) in enumerate(zip(names, entries))
    ]
