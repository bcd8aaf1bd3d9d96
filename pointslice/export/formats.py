"""Layer file exporters, in a registry keyed by format name (``--format a,b,...``).

One module per format (``cli_format``, ``svg``, ``dxf``, ``raster``, ``sl1``, ``gcode`` with
``toolpath``, ``rhino``, ``threemf``, ``html``: the preview page). Every exporter writes atomically (a temporary file, then a rename) and
samples B-splines to polylines within ``eps / 20`` where the format has no splines.
:func:`write_outputs` writes a whole consistent set (``layers.json``, the formats, then
``manifest.json``).
"""

from __future__ import annotations

import functools
from pathlib import Path

from ..errors import ParameterError
from . import outputs
from .cli_format import write_cli, write_cli_binary
from .common import ExportOptions, check_positive, layer_progress, layer_span
from .dxf import write_dxf
from .gcode import check_build_volume, write_gcode
from .html import write_html
from .layers_json import write_layers_json
from .raster import rasterise, write_png
from .rhino import write_3dm
from .sl1 import display_fit, refuse_variable, write_sl1
from .svg import write_svg
from .threemf import write_3mf

__all__ = ["EXPORTERS", "ExportOptions", "check", "export", "parse_formats", "rasterise", "write_outputs"]


def _one_blas_thread(write):
    """``write`` run with one BLAS thread, as the slicing runs: the same arithmetic as the
    slicing's (the rings' areas are summed by ``np.dot``), and a two-thread OpenBLAS dot of a
    ring's 25k samples took 8 ms on a loaded 2-core machine against 6 us on one thread."""

    @functools.wraps(write)
    def run(*args, **kwargs):
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1):
            return write(*args, **kwargs)

    return run


EXPORTERS = {
    "json": None,  # layers.json, always written
    **{name: _one_blas_thread(write) for name, write in {
        "cli": write_cli,
        "cli-binary": write_cli_binary,
        "svg": write_svg,
        "dxf": write_dxf,
        "png": write_png,
        "sl1": write_sl1,
        "gcode": write_gcode,
        "3dm": write_3dm,
        "3mf": write_3mf,
        "html": write_html,
    }.items()},
}


def parse_formats(text):
    """Format names from ``a,b,...`` (``all`` for every one); an unknown name is refused,
    next to ``all`` too."""
    names = [t.strip().lower() for t in str(text).split(",") if t.strip()]
    bad = [n for n in names if n not in EXPORTERS and n != "all"]
    if bad:
        shown = ", ".join(repr(n[:40]) if not n.isprintable() or len(n) > 40 else n for n in bad)
        raise ParameterError(f"--format: unknown {shown}; valid: {', '.join(EXPORTERS)}, all")
    if "all" in names:
        return [n for n in EXPORTERS if n != "json"]
    return list(dict.fromkeys(n for n in names if n != "json"))


def check(bbox, formats, options, layer_height=None, variable=False):
    """Refuse, before anything is written (and before slicing: only the model's box is
    needed), what an exporter would refuse half-way.

    Parameters
    ----------
    bbox : (2, 3) array or SliceResult
    layer_height : float, optional
        The thickest layer (G-code: at most the extrusion width).
    variable : bool
        The layers vary in thickness (``--adaptive``): SL1 refuses them.
    """
    bbox = getattr(bbox, "bbox", bbox)
    prof = options.profile
    if "sl1" in formats:
        refuse_variable(variable)
        display_fit(bbox, prof, prof.display_size[0] / prof.display_pixels[0])
    if "png" in formats:
        check_positive("pixel-size", prof.pixel_size)
    if "gcode" in formats:
        check_build_volume(bbox, prof, options.center_on_bed, layer_height)


def export(result, outdir, formats, options, progress=None, done=0, total=None):
    """Write every format; returns {format: [paths]}. Checks come first, so a bad part writes nothing.

    ``progress(done, total, label)``, where given, is called before each format (label: its
    name) and once after the last (label ``"done"``); ``done``/``total`` let a caller count
    files of its own into the same bar. Within a format that writes layer by layer it is
    called with fractional counts too (``done + k + layers done / layers``, about 50 times).
    """
    check(result.bbox, formats, options, *layer_span(result))
    total = len(formats) if total is None else total
    out = {}
    for k, name in enumerate(formats):
        report = None
        if progress is not None:
            progress(done + k, total, name)

            def report(i, n, base=done + k, name=name):
                if i < n:  # the format's end is the next one's start
                    progress(base + i / n, total, name)

        with layer_progress(report):
            out[name] = EXPORTERS[name](result, outdir, options)
    if progress is not None:
        progress(done + len(formats), total, "done")
    return out


def write_outputs(result, outdir, formats, options, parameters=None, progress=None):
    """The whole output set of a run into ``outdir``: ``layers.json``, every format, the
    removal of what an earlier run wrote and this one did not, and ``manifest.json`` last.

    ``progress(done, total, label)``: one count per file set (``layers.json``, each format),
    called before each with its name and once at the end (``"done"``), for one progress bar
    across the exports.

    Returns
    -------
    written : dict
        {"json": [path], format: [paths], ..., "manifest": [path]}
    removed : list of str
        Stale files removed (relative to ``outdir``).
    """
    outdir = Path(outdir)
    check(result.bbox, formats, options, *layer_span(result))
    previous = outputs.begin(outdir)
    total = len(formats) + 1
    if progress is not None:
        progress(0, total, "json")
    written = {"json": [write_layers_json(result, outdir / "layers.json")]}
    written.update(export(result, outdir, formats, options, progress, done=1, total=total))
    params = outputs.run_parameters(result, formats, options)
    if parameters:
        params.update(parameters)
    manifest, removed = outputs.finish(outdir, [p for paths in written.values() for p in paths], params, previous)
    written["manifest"] = [manifest]
    return written, removed
