"""The resume cache: a part whose file bytes and parameters are unchanged is not sliced again.

The key is the sha256 of the model file's bytes (or a built-in's name), the slice arguments and
the package version; a marker holding the key and the part's summary row is written into the
part's folder after a successful run, and only then.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from .. import __version__
from ..export import atomic_write

MARKER = ".pointslice-batch.json"
_BLOCK = 1 << 20


def part_key(part) -> str:
    """Hex sha256 of the part's model bytes and parameters. Raises OSError when unreadable."""
    h = hashlib.sha256()
    path = Path(part.model)
    if path.is_file():
        with open(path, "rb") as fh:
            while block := fh.read(_BLOCK):
                h.update(block)
    else:  # a built-in model: its name (the version below covers its data)
        h.update(b"builtin:" + part.model.encode())
    h.update(json.dumps({"args": list(part.args), "version": __version__}).encode())
    return h.hexdigest()


def cached_row(folder: Path, key: str) -> dict | None:
    """The summary row of a finished part with this key, or None."""
    try:
        data = json.loads((folder / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if data.get("key") != key or not (folder / "layers.json").is_file():
        return None
    return data.get("row")


def forget(folder: Path):
    (folder / MARKER).unlink(missing_ok=True)


def remember(folder: Path, key: str, row: dict):
    with atomic_write(folder / MARKER) as fh:
        json.dump({"key": key, "row": row}, fh, indent=1)
