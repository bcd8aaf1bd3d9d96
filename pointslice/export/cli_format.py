"""Common Layer Interface 2.0, ASCII and binary."""

from __future__ import annotations

import struct
from datetime import date
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .common import each_layer, rings
from .text import format_groups, safe_text

CLI_DIR = {"hole": 0, "outer": 1, "open": 2}  # 0 clockwise, 1 counter-clockwise, 2 open


def _cli_header(result, binary):
    b = result.bbox
    return (
        "$$HEADERSTART\n"
        f"$${'BINARY' if binary else 'ASCII'}\n"
        "$$UNITS/1.000000\n"
        "$$VERSION/200\n"
        f"$$LABEL/1,{safe_text(Path(result.model.source).stem, ascii_only=True) or 'part'}\n"
        f"$$DATE/{date.today().strftime('%d%m%y')}\n"
        f"$$DIMENSION/{b[0, 0]:.6f},{b[0, 1]:.6f},{b[0, 2]:.6f},{b[1, 0]:.6f},{b[1, 1]:.6f},{b[1, 2]:.6f}\n"
        f"$$LAYERS/{len(result.layers)}\n"
        "$$HEADEREND"
    )


def _closed_points(ring):
    return np.vstack([ring.points, ring.points[:1]]) if ring.role != "open" else ring.points


def write_cli(result, outdir, options):
    path = Path(outdir) / "layers.cli"
    with atomic_write(path, "wb") as fh:
        fh.write((_cli_header(result, False) + "\n$$GEOMETRYSTART\n").encode("ascii"))
        for layer in each_layer(result.layers):
            fh.write(f"$$LAYER/{layer.z:.6f}\n".encode())
            fh.write(_cli_polylines(rings(result, layer)))
        fh.write(b"$$GEOMETRYEND\n")
    return [path]


def _cli_polylines(ring_list):
    """The ``$$POLYLINE`` lines of a layer's rings: ",x,y" a point, the whole layer's points
    formatted by one :func:`.text.format_groups` call (a call a ring cost a third of the
    time)."""
    if not ring_list:
        return b""
    pts = [_closed_points(r) for r in ring_list]
    coords = format_groups([b",", b",", b""], np.vstack(pts), (6, 6), [len(p) for p in pts])
    return b"".join(b"$$POLYLINE/1,%d,%d%s\n" % (CLI_DIR[r.role], len(p), c) for r, p, c in zip(ring_list, pts, coords))


def write_cli_binary(result, outdir, options):
    path = Path(outdir) / "layers_binary.cli"
    with atomic_write(path, "wb") as fh:
        fh.write(_cli_header(result, True).encode("ascii"))
        for layer in result.layers:
            fh.write(struct.pack("<Hf", 127, layer.z))  # start layer, long: z as real
            for ring in rings(result, layer):
                p = _closed_points(ring).astype("<f4")
                fh.write(struct.pack("<Hiii", 130, 1, CLI_DIR[ring.role], len(p)))  # polyline, long
                fh.write(p.tobytes())
    return [path]
