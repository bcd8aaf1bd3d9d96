"""``summary.csv`` and ``summary.json``: one row per part, in manifest order."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

from ..export import atomic_write

#: Columns of the summary (``summary.json`` also keeps each part's warning lines).
FIELDS = ("file", "folder", "status", "seconds", "peak_mib", "layers", "contours", "open_contours",
          "warnings", "error", "cached", "key")


def write_summary(rows, root) -> tuple[Path, Path]:
    """Write both summaries atomically (a batch stopped half-way leaves the parts done so far).

    Parameters
    ----------
    rows : list of dict
        Summary rows (parts not finished yet are left out).
    root : str or Path

    Returns
    -------
    (csv path, json path)
    """
    root = Path(root)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, FIELDS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    csv_path, json_path = root / "summary.csv", root / "summary.json"
    with atomic_write(csv_path) as fh:
        fh.write(buf.getvalue())
    with atomic_write(json_path) as fh:
        json.dump({"parts": [{k: r.get(k) for k in (*FIELDS, "warning_lines")} for r in rows]}, fh, indent=1)
    return csv_path, json_path
