"""Prusa SL1 archives: config.ini, prusaslicer.ini, one PNG mask per layer, a thumbnail."""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path

import numpy as np

from ..errors import ParameterError
from .atomic import atomic_write
from .common import layer_span, layers_done
from .raster import map_layers, png_bytes, rasterise
from .text import safe_text


def display_fit(bbox, profile, pixel):
    """Refuse a part wider than the display; returns the origin (mm) of the image's corner
    pixel, the part centred, and the image's (rows, columns)."""
    b = np.asarray(getattr(bbox, "bbox", bbox), float)
    w, h = b[1, 0] - b[0, 0], b[1, 1] - b[0, 1]
    dw, dh = profile.display_size
    if w > dw or h > dh:
        raise ParameterError(
            f"the part ({w:.2f} x {h:.2f} mm) does not fit the {safe_text(profile.name)} display ({dw:.2f} x {dh:.2f} mm): "
            f"{max(w - dw, 0):.2f} mm too wide, {max(h - dh, 0):.2f} mm too deep"
        )
    npx = profile.display_pixels
    # centre the part on the display
    origin = ((b[0, 0] + b[1, 0]) / 2 - npx[0] * pixel / 2, (b[0, 1] + b[1, 1]) / 2 - npx[1] * pixel / 2)
    return origin, (npx[1], npx[0])


def orient(mask, prof):
    """The mask as PrusaSlicer's SLA raster lays it out for the profile's display.

    ``mask`` is the landscape view (rows top-down = y decreasing, columns = x). PrusaSlicer
    (``RasterBase::Trafo``) swaps x and y in portrait (which is itself a mirror in x, so its
    x mirror is inverted there) and always flips the rows so that the origin is the top-left
    corner, then applies the display's mirrors. For the SL1 (portrait, mirror x) a point's
    column grows with y and its row falls as x grows: a 1440 x 2560 image.
    """
    m = mask[::-1]  # rows = y increasing, columns = x increasing
    portrait = prof.display_orientation == "portrait"
    mirror_x = (not prof.display_mirror_x) if portrait else prof.display_mirror_x
    mirror_y = not prof.display_mirror_y
    if portrait:
        m = m.T  # rows = x, columns = y
    if mirror_x:
        m = m[:, ::-1]
    if mirror_y:
        m = m[::-1]
    return np.ascontiguousarray(m)


def job_name(result):
    """The archive's and the masks' base name: the model's, in [A-Za-z0-9_-], at most 64."""
    return re.sub(r"[^A-Za-z0-9_-]+", "_", Path(result.model.source).stem).strip("_")[:64] or "part"


def refuse_variable(variable):
    """An SL1 archive has one ``layerHeight``: refuse layers of varying thickness."""
    if variable:
        raise ParameterError(
            "--format sl1: an SL1 archive has one layer height for every layer, and --adaptive gives layers of "
            "varying thickness: slice for SL1 without --adaptive (--snap-flats keeps one layer height)"
        )


def config_ini(result, prof, job, n, used_ml, print_time, now=None):
    """The archive's config.ini: the keys PrusaSlicer 2.5 writes (``SL1Archive``'s
    ``fill_iniconf``), in its order, with the profile's exposure and printer model."""
    from datetime import datetime, timezone

    now = now or datetime.now(timezone.utc)
    return "\n".join([
        "action = print", f"expTime = {prof.exposure_time:g}", f"expTimeFirst = {prof.exposure_time_first:g}",
        "expUserProfile = 0", "fileCreationTimestamp = " + now.strftime("%Y-%m-%d at %H:%M:%S UTC"), "hollow = 0",
        f"jobDir = {job}", f"layerHeight = {result.params.layer_height:g}", "materialName = generic",
        f"numFade = {prof.fade_layers}", f"numFast = {n}", "numSlow = 0", f"printProfile = {safe_text(prof.name)}",
        f"printTime = {print_time:.6f}", f"printerModel = {safe_text(prof.printer_model)}",
        "printerProfile = pointslice", "printerVariant = default", "prusaSlicerVersion = pointslice",
        f"usedMaterial = {used_ml:.6f}", "",
    ])


def write_sl1(result, outdir, options):
    refuse_variable(layer_span(result)[1])
    prof = options.profile
    pixel = prof.display_size[0] / prof.display_pixels[0]
    origin, shape = display_fit(result.bbox, prof, pixel)
    job = job_name(result)
    n = len(result.layers)
    lam = result.params.layer_height
    area = 0.0
    path = Path(outdir) / f"{job}.sl1"
    with atomic_write(path, "wb") as fh:
        with zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as z:
            def encode(layer):
                mask = rasterise(result, layer, pixel, origin, shape, prof.antialias)
                return mask.sum(dtype=np.float64) / 255.0 * pixel * pixel, png_bytes(orient(mask, prof))

            for k, (covered, data) in enumerate(map_layers(encode, result.layers)):
                area += covered  # covered fractions
                # the PNGs are deflated already: stored, not compressed again
                z.writestr(f"{job}{k:05d}.png", data, compress_type=zipfile.ZIP_STORED)
                layers_done(k + 1, n)
            used_ml = area * lam / 1000.0
            print_time = prof.exposure_time_first * min(prof.fade_layers, n) + prof.exposure_time * max(n - prof.fade_layers, 0) + 2.0 * n
            z.writestr("config.ini", config_ini(result, prof, job, n, used_ml, print_time))
            z.writestr("prusaslicer.ini", "\n".join([
                f"display_pixels_x = {prof.display_pixels[0]}", f"display_pixels_y = {prof.display_pixels[1]}",
                f"display_width = {prof.display_size[0]:g}", f"display_height = {prof.display_size[1]:g}",
                f"layer_height = {lam:g}", f"exposure_time = {prof.exposure_time:g}",
                f"initial_exposure_time = {prof.exposure_time_first:g}", "printer_technology = SLA",
                f"display_orientation = {prof.display_orientation}",
                f"display_mirror_x = {int(prof.display_mirror_x)}", f"display_mirror_y = {int(prof.display_mirror_y)}",
                f"printer_model = {safe_text(prof.printer_model)}",
                # PrusaSlicer's raster gamma: 1 keeps the covered fractions, 0 thresholds at half
                f"gamma_correction = {int(prof.antialias)}", "",
            ]))
            thumb = _thumbnail(result, 400, 400)
            z.writestr("thumbnail/thumbnail400x400.png", thumb)
    return [path]


def _thumbnail(result, w, h):
    """A w x h PNG: every few layers' contours in an oblique view, drawn by Pillow (no
    plotting library: a figure cost more than all the masks)."""
    from PIL import Image, ImageDraw

    img = Image.new("RGB", (w, h), (255, 255, 255))
    draw = ImageDraw.Draw(img)
    step = max(1, len(result.layers) // 40)
    polys = []
    for layer in result.layers[::step]:
        for c in layer.contours:
            p = c.sample(spacing=result.params.epsilon * 20)
            # oblique view: x across, y foreshortened and z up
            polys.append(np.column_stack([p[:, 0] + 0.35 * p[:, 1], -(layer.z + 0.35 * p[:, 1])]))
    if polys:
        allp = np.vstack(polys)
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        scale = 0.9 * min(w, h) / max(float((hi - lo).max()), 1e-9)
        off = (np.array([w, h]) - scale * (hi - lo)) / 2
        for q in polys:
            xy = (q - lo) * scale + off
            draw.line(list(map(tuple, xy.tolist())), fill=(230, 120, 20), width=1)
    buf = io.BytesIO()
    img.save(buf, format="PNG")
    return buf.getvalue()
