"""Layer file exporters, in a registry keyed by format name (``--format a,b,...``).

One module per format (``cli_format``, ``svg``, ``dxf``, ``raster``, ``sl1``, ``gcode`` with
``toolpath``, ``rhino``). Every exporter writes atomically (a temporary file, then a rename) and
samples B-splines to polylines within ``eps / 20`` where the format has no splines.
"""

from __future__ import annotations

from ..errors import ParameterError
from .cli_format import write_cli, write_cli_binary
from .common import ExportOptions, check_positive
from .dxf import write_dxf
from .gcode import check_build_volume, write_gcode
from .raster import rasterise, write_png
from .rhino import write_3dm
from .sl1 import display_fit, write_sl1
from .svg import write_svg

__all__ = ["EXPORTERS", "ExportOptions", "check", "export", "parse_formats", "rasterise"]

EXPORTERS = {
    "json": None,  # layers.json, always written
    "cli": write_cli,
    "cli-binary": write_cli_binary,
    "svg": write_svg,
    "dxf": write_dxf,
    "png": write_png,
    "sl1": write_sl1,
    "gcode": write_gcode,
    "3dm": write_3dm,
}


def parse_formats(text):
    names = [t.strip().lower() for t in str(text).split(",") if t.strip()]
    if "all" in names:
        return [n for n in EXPORTERS if n != "json"]
    bad = [n for n in names if n not in EXPORTERS]
    if bad:
        raise ParameterError(f"--format: unknown {', '.join(bad)}; valid: {', '.join(EXPORTERS)}, all")
    return [n for n in names if n != "json"]


def check(result, formats, options):
    """Refuse, before anything is written, what an exporter would refuse half-way."""
    prof = options.profile
    if "sl1" in formats:
        display_fit(result, prof, prof.display_size[0] / prof.display_pixels[0])
    if "png" in formats:
        check_positive("pixel-size", prof.pixel_size)
    if "gcode" in formats:
        check_build_volume(result, prof)


def export(result, outdir, formats, options):
    """Write every format; returns {format: [paths]}. Checks come first, so a bad part writes nothing."""
    check(result, formats, options)
    out = {}
    for name in formats:
        out[name] = EXPORTERS[name](result, outdir, options)
    return out
