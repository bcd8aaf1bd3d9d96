"""PNG masks of the layers: regions lit, holes empty."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .atomic import atomic_write
from .common import check_positive, rings
from .regions import signed_area


def rasterise(result, layer, pixel, origin, shape):
    """(h, w) uint8 mask of a layer: regions lit (255), holes empty (even-odd, by nesting)."""
    from PIL import Image, ImageDraw

    img = Image.new("L", (shape[1], shape[0]), 0)
    draw = ImageDraw.Draw(img)
    closed = [r for r in rings(result, layer) if r.role != "open"]
    # a ring inside another is smaller: drawing by decreasing area nests outers, holes, islands
    for ring in sorted(closed, key=lambda r: -abs(signed_area(r.points))):
        px = (ring.points[:, 0] - origin[0]) / pixel
        py = shape[0] - (ring.points[:, 1] - origin[1]) / pixel  # image rows grow downwards
        draw.polygon(list(zip(px.tolist(), py.tolist())), fill=255 if ring.role == "outer" else 0)
    return np.asarray(img)


def png_bytes(mask):
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(mask).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


def write_png(result, outdir, options):
    prof = options.profile
    check_positive("pixel-size", prof.pixel_size)
    b = result.bbox
    pad = 2 * prof.pixel_size
    origin = (b[0, 0] - pad, b[0, 1] - pad)
    shape = (int(np.ceil((b[1, 1] - b[0, 1] + 2 * pad) / prof.pixel_size)),
             int(np.ceil((b[1, 0] - b[0, 0] + 2 * pad) / prof.pixel_size)))
    paths = []
    for k, layer in enumerate(result.layers):
        p = Path(outdir) / "png" / f"layer{k:05d}.png"
        with atomic_write(p, "wb") as fh:
            fh.write(png_bytes(rasterise(result, layer, prof.pixel_size, origin, shape)))
        paths.append(p)
    return paths
