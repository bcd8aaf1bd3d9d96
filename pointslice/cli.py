"""Command-line interface: a thin layer over :func:`pointslice.slice_model`."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import sys
import time
import warnings
from pathlib import Path

from .errors import ParameterError, PointsliceError
from .params import Refine, SliceParams
from .units import UNITS

# numpy, numba and OpenCascade are imported where a command needs them, so that --help and a
# bad option answer at once

EXIT_BAD_INPUT = 2
UNIT_NAMES = list(UNITS)


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad option is one line on stderr (the usage is one --help away)."""

    def error(self, message):
        # "argument --x: --x must be ..." says the name twice
        head, sep, rest = message.partition(": ")
        if sep and head.startswith("argument ") and rest.startswith(head.split()[-1].split("/")[-1] + " "):
            message = rest
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _number(name, low=0.0, high=None, low_open=True):
    """An argparse type: a finite float in (low, high), or [low, high) with ``low_open=False``."""
    def parse(text):
        from .params import real

        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        try:
            return real(name, v, low=low, high=high, low_open=low_open)
        except PointsliceError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def _positive(name):
    return _number(name)


def _epsilon(text):
    return "auto" if text.strip().lower() == "auto" else _positive("--epsilon")(text)


def _layers(text):
    try:
        return tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--debug-layers: expected comma-separated integers, got {text!r}") from None


def _point(name):
    """An argparse type: ``X,Y`` in mm."""

    def parse(text):
        try:
            x, y = (float(t) for t in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: expected X,Y in mm, got {text!r}") from None
        if not (math.isfinite(x) and math.isfinite(y)):
            raise argparse.ArgumentTypeError(f"{name}: expected finite X,Y, got {text!r}")
        return (x, y)

    return parse


def _picture_formats(name):
    """An argparse type: ``png``, ``svg`` or ``png,svg``."""

    def parse(text):
        names = tuple(dict.fromkeys(t.strip().lower() for t in text.split(",") if t.strip()))
        if not names or any(n not in ("png", "svg") for n in names):
            raise argparse.ArgumentTypeError(f"{name}: png, svg or png,svg, got {text!r}")
        return names

    return parse


def _check_writable(outdir: Path, made: list | None = None):
    """Fail before the work, not after it, when the output folder cannot be written.

    Folders this creates are appended to ``made`` (so that a failed run can remove them).
    """
    import tempfile

    try:
        missing = [p for p in [outdir, *outdir.parents] if not p.exists()]
        outdir.mkdir(parents=True, exist_ok=True)
        if made is not None:
            made.extend(missing)
        with tempfile.TemporaryFile(dir=outdir):
            pass
    except OSError as exc:
        raise PointsliceError(f"{outdir}: cannot write output here ({exc.strerror or exc})") from None


def _remove_empty(folders):
    """Remove the folders a failed run created, where they are still empty (deepest first)."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            pass


#: Largest profile file read (a profile is a few dozen keys).
MAX_PROFILE_BYTES = 1 << 20
#: Most pixels in one PNG mask or SL1 layer image.
MAX_IMAGE_PIXELS = 1 << 28
#: Extrusion width, as a multiple of the nozzle diameter, that a G-code walls and infill can use.
EXTRUSION_RANGE = (0.25, 4.0)
#: Estimated CPU seconds beyond which the CLI says how long a run will take before it starts.
LONG_RUN_S = 120


def _formats(text):
    """--format names, each checked (an unknown name is refused, with ``all`` too)."""
    from .export.formats import EXPORTERS, parse_formats

    names = [t.strip().lower() for t in str(text).split(",") if t.strip()]
    bad = [n for n in names if n != "all" and n not in EXPORTERS]
    if bad:
        shown = ", ".join(repr(n) for n in bad)
        raise ParameterError(f"--format: unknown {shown}; valid: {', '.join(EXPORTERS)}, all")
    return parse_formats(text)


def _profile(args):
    """The printer profile, with the command line's overrides, checked before any work."""
    from .export.profiles import BUILTIN, load_profile, with_overrides

    spec = args.profile
    if spec is not None and spec not in BUILTIN:
        path = Path(spec)
        if path.exists() and not path.is_file():
            raise ParameterError(f"--profile: {spec!r} is not a regular file")
        if path.is_file() and path.stat().st_size > MAX_PROFILE_BYTES:
            raise ParameterError(f"--profile: {spec!r} is {path.stat().st_size:,} bytes; a profile is at most "
                                 f"{MAX_PROFILE_BYTES:,}")
    profile = with_overrides(load_profile(spec), pixel_size=args.pixel_size, extrusion_width=args.extrusion_width,
                             arcs=getattr(args, "arcs", None))
    lo, hi = (f * profile.nozzle_diameter for f in EXTRUSION_RANGE)
    if args.extrusion_width is not None and not lo <= args.extrusion_width <= hi:
        raise ParameterError(f"--extrusion-width {args.extrusion_width:g} mm is outside {lo:g} to {hi:g} mm "
                             f"({EXTRUSION_RANGE[0]:g} to {EXTRUSION_RANGE[1]:g} x the {profile.nozzle_diameter:g} mm "
                             f"nozzle)")
    return profile


def _check_image_size(profile, formats, bbox):
    """PNG masks cover the part at the pixel size: refuse one too large to hold in memory."""
    if "png" not in formats:
        return
    import numpy as np

    size = bbox[1] - bbox[0]
    pixels = float(np.prod(size[:2] / profile.pixel_size + 1))
    if pixels > MAX_IMAGE_PIXELS:
        raise ParameterError(f"--pixel-size {profile.pixel_size:g} mm gives {pixels:.3g} pixels per PNG layer "
                             f"for a {size[0]:.3g} x {size[1]:.3g} mm part (at most {MAX_IMAGE_PIXELS:.3g})")


#: Set by main from --quiet: no progress bars.
_QUIET = False


def _progress_bar(desc="slicing", unit="layer"):
    """(update(done, total), close) drawing a tqdm bar on a terminal; nothing when stderr is
    piped or with --quiet. The library only calls ``update``."""
    if _QUIET or not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=None, unit=unit, desc=desc, leave=False, dynamic_ncols=True)

    def update(done, total, name=None):
        bar.total = total
        bar.n = done
        if name is not None:
            bar.set_postfix_str(str(name), refresh=False)
        bar.refresh()

    return update, bar.close


class _Bar:
    """``with _Bar("exporting", "file") as update:``: a progress bar for one step."""

    def __init__(self, desc, unit="layer"):
        self.update, self.close = _progress_bar(desc, unit)

    def __enter__(self):
        return self.update

    def __exit__(self, *exc):
        self.close()


def cmd_slice(args):
    made: list[Path] = []
    try:
        return _slice(args, made)
    except BaseException:
        _remove_empty(made)
        raise


def _slice_params(args, epsilon, debug_layers):
    from .params import SliceParams

    return SliceParams(
        layer_height=args.layer_height,
        epsilon=epsilon,
        density=args.density,
        refine=args.refine,
        fit_tolerance=args.fit_tolerance,
        degree=args.degree,
        corner_angle=args.corner_angle,
        close_gaps=args.close_gaps,
        jobs=args.jobs,
        debug_layers=debug_layers,
        adaptive=args.adaptive,
        min_layer_height=args.min_layer_height,
        max_layer_height=args.max_layer_height,
        snap_flats=args.snap_flats,
    )


def _slice(args, made):
    from . import slice_model
    from .api import estimate_work
    from .model import load_model

    # every option is checked before a folder is made or the model read
    formats = _formats(args.format) if args.format else []
    profile = _profile(args)
    # the profile's layer height and eps unless the command line gives them
    args.layer_height = profile.layer_height if args.layer_height is None else args.layer_height
    args.epsilon = profile.epsilon if args.epsilon is None else args.epsilon
    params = _slice_params(args, 1.0 if args.epsilon == "auto" else args.epsilon, args.debug_layers or ())
    outdir = Path(args.output)
    _check_writable(outdir, made)
    debug_dir = Path(args.debug) if args.debug else None
    if debug_dir:
        _check_writable(debug_dir, made)
    # read once; slice_model is given the model as placed here
    model = load_model(args.model, scale=args.scale, center=args.center, units=args.units)
    if args.epsilon == "auto":
        from .api import cloud_epsilon

        if model.points is None:
            raise PointsliceError("--epsilon auto is for point clouds; give eps in mm for surfaces and meshes")
        args.epsilon = float(f"{cloud_epsilon(model.points):.3g}")
        params = _slice_params(args, args.epsilon, params.debug_layers)
        print(f"epsilon auto: {args.epsilon:g} mm from the cloud's point spacing")
    bbox = model.bbox()
    _check_image_size(profile, formats, bbox)
    from .export.formats import ExportOptions, check, write_outputs

    options = ExportOptions(profile, args.per_layer_svg, center_on_bed=not args.no_center)
    # every output check needs only the model's box: refuse before the slicing, not after it
    check(bbox, formats, options, params.thickest, params.adaptive is not None)
    size = bbox[1] - bbox[0]
    if params.epsilon <= max(size[0], size[1]) and size[2] >= params.thinnest:
        work = estimate_work(model, params, bbox)
        if work.seconds > LONG_RUN_S:
            print(f"note: {_one_line(model.source)}: {work.describe()}", file=sys.stderr, flush=True)
    if debug_dir and not args.debug_layers:
        # a handful of layers spread over the height, chosen once the height is known
        from .api import plane_heights

        n = len(plane_heights(bbox[0, 2], bbox[1, 2], params.layer_height))
        picks = sorted({int(round(f * (n - 1))) for f in (0.05, 0.25, 0.5, 0.75, 0.95)}) if n else []
        params = _slice_params(args, params.epsilon, tuple(picks))
    update, close = _progress_bar("slicing", "layer")
    t0 = time.perf_counter()
    try:
        result = slice_model(model, params=params, progress=update)
    finally:
        close()
    elapsed = time.perf_counter() - t0
    if not any(layer.contours for layer in result.layers):
        # one line: the first warning is the likely reason
        why = result.warnings[0] if result.warnings else \
            "is the model a closed surface, a mesh with triangles, or a dense enough cloud?"
        raise PointsliceError(f"{result.model.source}: no contour on any of the {len(result.layers)} layers ({why})")
    for w in result.warnings:
        print(f"warning: {_one_line(w)}", file=sys.stderr)
    try:
        with _Bar("writing", "file") as update:
            written, removed = write_outputs(result, outdir, formats, options, progress=update)
    except OSError as exc:  # a full disk, a quota, a folder made read-only under the run
        raise PointsliceError(f"{outdir}: cannot write the output ({_os_error(exc)})") from None
    path = written["json"][0]
    for name in formats:
        paths = written[name]
        shown = paths[0] if len(paths) == 1 else f"{len(paths)} files in {paths[0].parent}"
        print(f"{name}: {shown}")
    if removed:
        print(f"removed {len(removed)} file(s) an earlier run left in {outdir} ({', '.join(removed[:3])}"
              f"{' ...' if len(removed) > 3 else ''})")
    n_contours = sum(len(layer.contours) for layer in result.layers)
    n_open = sum(not c.closed for layer in result.layers for c in layer.contours)
    empty = [layer.index for layer in result.layers if not layer.contours]
    print(
        f"{_one_line(result.model.source)}: {len(result.layers)} layers, {n_contours} contours "
        f"({n_open} open), {result.n_points:,} points, {elapsed:.2f} s -> {path}"
    )
    if result.layer_plan is not None:
        t = result.layer_plan.thickness
        print(f"{'adaptive' if params.adaptive is not None else 'snapped'} layers: {len(t)}, {t.min():.3g} to "
              f"{t.max():.3g} mm thick; {len(result.layer_plan.flats)} flat face(s) with a plane beside them")
    if empty:
        shown = ", ".join(map(str, empty[:10])) + (" ..." if len(empty) > 10 else "")
        print(f"warning: {len(empty)} layer(s) without contours: {shown}", file=sys.stderr)
    gaps = [(layer.index, layer.z, g) for layer in result.layers for g in layer.gaps]
    if gaps:
        shown = "; ".join(f"layer {i} (z {z:.2f}): {g[2]:.3f} mm at ({g[0]:.2f}, {g[1]:.2f})" for i, z, g in gaps[:8])
        widest = max(g[2] for _, _, g in gaps)
        print(f"warning: {n_open} open contour(s), gaps between the nearest free ends: {shown}"
              f"{' ...' if len(gaps) > 8 else ''} (widest {widest:.3f} mm; --close-gaps W joins ends up to W mm apart)",
              file=sys.stderr)
    closed = [layer.index for layer in result.layers if layer.closed_gaps]
    if closed:
        n_bridged = sum(layer.closed_gaps for layer in result.layers)
        shown = ", ".join(map(str, closed[:12])) + (" ..." if len(closed) > 12 else "")
        print(f"closed {n_bridged} gap(s) up to {args.close_gaps:g} mm in {len(closed)} layer(s): {shown}")
    dropped = sum(layer.dropped for layer in result.layers)
    if dropped:
        print(f"note: dropped {dropped} open curve(s) lying inside the material (internal fins, tube ends)")
    spiked = [layer.index for layer in result.layers if layer.spikes]
    if spiked:
        shown = ", ".join(map(str, spiked[:12])) + (" ..." if len(spiked) > 12 else "")
        print(f"note: cut a zero-width spike (a sheet dangling outside the solid) off contours in "
              f"{len(spiked)} layer(s): {shown}")
    if debug_dir:
        from .evaluation.debug import write_layer_figures

        count = 0
        with _Bar("debug pictures") as update:
            for n, (i, dbg) in enumerate(sorted(result.debug.items())):
                if update is not None:
                    update(n, len(result.debug))
                count += len(write_layer_figures(result.layers[i], dbg, debug_dir, at=args.debug_at,
                                                 formats=args.debug_format))
        print(f"debug: {count} images of layers {sorted(result.debug)} -> {debug_dir}")
    return 0


def cmd_info(args):
    from collections import Counter

    import numpy as np

    from .api import cloud_epsilon
    from .model import load_model
    from .sampling import plan_sampling

    m = load_model(args.model, scale=args.scale, units=args.units)
    box = m.bbox()
    size = box[1] - box[0]
    print(f"model: {m.source}")
    print(f"units: mm (source coordinates x {m.scale:g}, then + {np.round(m.translate, 6).tolist()})")
    print(f"bounding box: {size[0]:.4g} x {size[1]:.4g} x {size[2]:.4g} mm, "
          f"from {np.round(box[0], 4).tolist()} to {np.round(box[1], 4).tolist()}")
    if m.surfaces:
        kinds = Counter(s.name.split(": ", 1)[1] if ": " in s.name else "B-spline" for s in m.surfaces)
        print(f"faces: {len(m.surfaces)} ({', '.join(f'{n} {k}' for k, n in kinds.most_common())}), "
              f"{sum(bool(s.trims) for s in m.surfaces)} trimmed, "
              f"{sum(s.is_rational for s in m.surfaces)} rational")
    if m.triangles is not None:
        print(f"triangles: {len(m.triangles)}")
        try:
            import trimesh

            mesh = trimesh.load(m.source, force="mesh")
            print(f"watertight: {'yes' if mesh.is_watertight else 'no'}; "
                  f"consistent winding: {'yes' if mesh.is_winding_consistent else 'no'}; "
                  f"pieces: {len(mesh.split(only_watertight=False))}")
        except Exception as exc:  # informational only
            print(f"watertight: unknown ({exc})")
    if m.points is not None:
        from .model.mesh import cloud_spacing

        med, p95 = cloud_spacing(m.points)
        print(f"points: {len(m.points):,}; spacing {med:.3g} mm median, {p95:.3g} mm at the 95th percentile; "
              f"smallest epsilon it supports: {cloud_epsilon(m.points):.3g} mm")
    issues = m.face_issues
    if issues or m.source.lower().endswith((".step", ".stp", ".iges", ".igs", ".brep", ".brp", ".rle")):
        unusable = [i for i in issues if i.skipped]
        print(f"faces it cannot use: {len(unusable) or 'none'}"
              + (f"; used approximately: {len(issues) - len(unusable)}" if len(issues) > len(unusable) else ""))
        for i in issues:
            lo, hi = np.asarray(i.zrange, float) * m.scale + m.translate[2]
            print(f"  face {i.index}: {i.kind}, {i.area * m.scale**2:.4g} mm^2, z {lo:.4g} to {hi:.4g} mm, "
                  f"{'not used' if i.skipped else 'used approximately'} ({i.reason})")
    for note in m.notes:
        print(f"note: {note}")
    eps = args.epsilon
    est = plan_sampling(m, 0.7 * eps, estimate_only=True)
    print(f"at epsilon {eps:g} mm: about {est.n_points:,.0f} points "
          f"({est.n_points * 24 / 2**20:,.0f} MiB as one cloud; pointslice streams it by layers)")
    return 0


def cmd_accuracy(args):
    from . import slice_model
    from .errors import MissingExtraError
    from .evaluation.accuracy import (
        exact_statistics,
        format_table,
        paper_statistics,
        placed_file_shape,
        report,
        surfaces_to_shape,
    )
    from .evaluation.planes import spread
    from .export import atomic_write

    with _Bar("slicing") as update:
        result = slice_model(args.model, layer_height=args.layer_height, epsilon=args.epsilon, refine=args.refine,
                             scale=args.scale, units=args.units, jobs=args.jobs, progress=update)
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    if not result.model.surfaces:
        raise PointsliceError(f"{result.model.source}: accuracy needs a surface model (not a mesh or a cloud)")
    paper = paper_statistics(result)
    exact = None
    if not args.no_exact:
        try:
            src = result.model.source.lower()
            shape = placed_file_shape(result) if src.endswith((".step", ".stp", ".iges", ".igs", ".brep", ".brp", ".rle")) \
                else surfaces_to_shape(result.model)
        except (ImportError, MissingExtraError):
            raise PointsliceError("the exact check needs OpenCascade: pip install 'pointslice[cad]' (or --no-exact)") from None
        with _Bar("exact check") as update:
            exact = exact_statistics(result, shape, spread(len(result.layers), args.layers), progress=update)
    rep = report(result, paper, exact)
    print(format_table(rep))
    if args.json:
        with atomic_write(args.json) as fh:
            json.dump(rep, fh, indent=1)
        print(f"-> {args.json}")
    return 0


def cmd_figures(args):
    from . import slice_model
    from .api import prepare
    from .evaluation.figures import write_figures
    from .params import SliceParams

    outdir = Path(args.output)
    _check_writable(outdir)
    params = SliceParams(layer_height=args.layer_height, epsilon=args.epsilon, refine=args.refine, jobs=args.jobs,
                         adaptive=args.adaptive, min_layer_height=args.min_layer_height,
                         max_layer_height=args.max_layer_height)
    if args.layers:
        picks = args.layers
    else:
        _, _, _, _, z, _ = prepare(args.model, params, args.scale, False, args.units)
        picks = tuple(sorted({int(round(f * (len(z) - 1))) for f in (0.05, 0.5, 0.9)}))
    params = SliceParams(**{**params.__dict__, "debug_layers": picks})
    with _Bar("slicing") as update:
        result = slice_model(args.model, params=params, scale=args.scale, units=args.units, progress=update)
    bad = [i for i in picks if i not in result.debug]
    if bad:
        raise PointsliceError(f"--layers: {bad} not in 0..{len(result.layers) - 1}")
    with _Bar("figures", "figure") as update:
        paths = write_figures(result, outdir, list(picks), at=args.at, formats=args.format, progress=update)
    if result.layer_plan is not None and result.layer_plan.variable:
        from .evaluation.figures import layer_height_figure

        # adaptive layers: their thickness against z beside the part's side view
        name = Path(str(result.model.source)).stem or "model"
        paths.append(layer_height_figure([(name, result.model, result.layer_plan)], outdir / "layer_heights.png"))
    print(f"{len(paths)} figures of layers {list(picks)} -> {outdir}")
    return 0


def cmd_view(args):
    from .export.html import view_folder

    with _Bar("preview") as update:
        path = view_folder(args.folder, args.output, progress=update)
    print(f"preview: {path} ({path.stat().st_size / 2**20:.1f} MiB; open it in a browser)")
    return 0


#: What ``warm-up`` slices, so that each kernel is compiled with the signatures a real run calls
#: it with: the built-in teapot, coarse (many surfaces), and a small sphere with every output
#: format (the teapot does not fit the SL1 display). A few seconds once compiled.
WARM_UP_SLICES = (["slice", "teapot", "--epsilon", "0.5", "--layer-height", "2", "--adaptive", "0.5", "--jobs", "1", "-q"],
                  ["slice", "sphere", "--scale", "0.25", "--format", "all", "--jobs", "1", "-q"])


def cmd_warm_up(args):
    """Fill numba's on-disk cache (after ``pip install``): the first real run is then a warm one."""
    import tempfile

    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="pointslice-warm-up-") as tmp:
        for i, argv in enumerate(WARM_UP_SLICES):
            sub = build_parser().parse_args([*argv, "-o", str(Path(tmp) / str(i))])
            # its own notes (the coarse teapot's open spout, say) are not the user's
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                sub.func(sub)
    print(f"compiled kernels cached in {time.perf_counter() - t0:.1f} s")
    return 0


def cmd_batch(args):
    from .batch.cli import run_from_args

    return run_from_args(args)


#: The slicing defaults the options show and fall back to: those of :class:`SliceParams`.
DEFAULTS = SliceParams()
REFINE_CHOICES = [r.value for r in Refine]


def _slicing_options(p):
    """The model and slicing options that ``accuracy`` and ``figures`` share."""
    p.add_argument("model", nargs="?", default="teapot")
    p.add_argument("--layer-height", type=_positive("--layer-height"), default=DEFAULTS.layer_height)
    p.add_argument("--epsilon", type=_positive("--epsilon"), default=DEFAULTS.epsilon)
    p.add_argument("--refine", default=DEFAULTS.refine.value, choices=REFINE_CHOICES)
    p.add_argument("--scale", type=_positive("--scale"), default=1.0)
    p.add_argument("--units", choices=UNIT_NAMES)
    p.add_argument("--jobs", type=int, default=DEFAULTS.jobs)


def _adaptive_options(p, help_adaptive):
    """--adaptive and its layer-height bounds, which ``slice`` and ``figures`` share."""
    p.add_argument("--adaptive", type=_positive("--adaptive"), default=None, metavar="CUSP", help=help_adaptive)
    p.add_argument("--min-layer-height", type=_positive("--min-layer-height"), default=DEFAULTS.min_layer_height,
                   metavar="MM", help=f"thinnest adaptive layer (default {DEFAULTS.min_layer_height:g})")
    p.add_argument("--max-layer-height", type=_positive("--max-layer-height"), default=DEFAULTS.max_layer_height,
                   metavar="MM", help=f"thickest adaptive layer (default {DEFAULTS.max_layer_height:g})")


def build_parser():
    ap = _Parser(
        prog="pointslice",
        description="Slice free-form CAD models into 3-D printing layers by way of a point cloud.",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    s = sub.add_parser("slice", help="slice a model into layers (writes DIR/layers.json)")
    s.add_argument("model", nargs="?", default="teapot",
                   help="built-in name (teapot, sphere, torus, cylinder) or file (.bpt, .step, .iges, .brep); default teapot")
    s.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    s.add_argument("--layer-height", type=_positive("--layer-height"), default=None,
                   help="lambda, mm (default: the profile's, 0.1 for generic-fdm)")
    s.add_argument("--epsilon", type=_epsilon, default=None,
                   help="eps, the printer's addressability, mm (default: the profile's, 0.05); 'auto' for a point cloud")
    s.add_argument("--density", type=_positive("--density"), default=DEFAULTS.density,
                   help=f"sample spacing as a fraction of eps, below 1 (default {DEFAULTS.density:g})")
    s.add_argument("--refine", default=DEFAULTS.refine.value, choices=REFINE_CHOICES,
                   help="boundary samples: plane crossing from the points (default) or cell centres (the paper)")
    s.add_argument("--fit-tolerance", type=_positive("--fit-tolerance"), default=None,
                   help="max fit error, mm (default eps/5, or eps with --refine none)")
    s.add_argument("--degree", type=int, default=DEFAULTS.degree, help=f"degree of the fitted curves (default {DEFAULTS.degree})")
    s.add_argument("--corner-angle", type=_number("--corner-angle", 0.0, 180.0, low_open=False), default=DEFAULTS.corner_angle,
                   help=f"keep turns sharper than this many degrees as corners (default {DEFAULTS.corner_angle:g}, 0: off)")
    s.add_argument("--close-gaps", type=_number("--close-gaps", 0.0, low_open=False), default=DEFAULTS.close_gaps, metavar="W",
                   help="close open curves whose ends are at most W mm apart, and say which layers")
    _adaptive_options(s, "adaptive layer heights: each layer as thick as keeps its cusp (stair-step) height "
                         "t |cos theta| within CUSP mm, between --min-layer-height and --max-layer-height; "
                         "flat faces become layer boundaries (not with --format sl1: one layer height per archive)")
    s.add_argument("--snap-flats", action="store_true",
                   help="uniform layers, with a plane just below each horizontal face (always so with --adaptive)")
    s.add_argument("--jobs", type=int, default=DEFAULTS.jobs, help="worker processes (default 0: all cores)")
    s.add_argument("--scale", type=_positive("--scale"), default=1.0, help="scale the model's coordinates")
    s.add_argument("--center", action="store_true", help="centre the model on x = y = 0")
    s.add_argument("--units", choices=UNIT_NAMES,
                   help="unit of the file's coordinates, overriding the file's own")
    s.add_argument("--format", metavar="A,B,...",
                   help="also write: cli, cli-binary, svg, dxf, png, sl1, gcode, 3dm, 3mf, html (or all)")
    s.add_argument("--profile", help="printer profile: a built-in name (generic-fdm, prusa-mk3s, prusa-sl1, msla-192x120) or a TOML file")
    s.add_argument("--per-layer-svg", action="store_true", help="with --format svg, also one SVG per layer")
    s.add_argument("--no-center", action="store_true",
                   help="G-code: keep the model's x, y instead of moving the part to the bed centre")
    s.add_argument("--pixel-size", type=_positive("--pixel-size"), help="PNG mask pixel size, mm (default: the profile's)")
    s.add_argument("--extrusion-width", type=_positive("--extrusion-width"), help="G-code extrusion width, mm (default: the profile's)")
    s.add_argument("--arcs", action=argparse.BooleanOptionalAction, default=None,
                   help="G-code walls as G2/G3 arcs fitted to the exact curves (default: the profile's, on for "
                        "generic-fdm and prusa-mk3s); --no-arcs: G1 lines only")
    s.add_argument("--debug", metavar="DIR", help="write images of each stage for some layers to DIR")
    s.add_argument("--debug-layers", type=_layers, metavar="I,J,...", help="layers for --debug")
    s.add_argument("--debug-at", type=_point("--debug-at"), metavar="X,Y",
                   help="centre the --debug pictures' windows here, mm (default: a gap, else the worst fit error)")
    s.add_argument("--debug-format", type=_picture_formats("--debug-format"), default=("png",), metavar="png,svg",
                   help="--debug picture formats (default png)")
    s.set_defaults(func=cmd_slice)
    i = sub.add_parser("info", help="what a model holds: faces, trims, units, size, points needed")
    i.add_argument("model", nargs="?", default="teapot")
    i.add_argument("--epsilon", type=_positive("--epsilon"), default=DEFAULTS.epsilon, help="eps for the point estimate")
    i.add_argument("--scale", type=_positive("--scale"), default=1.0)
    i.add_argument("--units", choices=UNIT_NAMES)
    i.set_defaults(func=cmd_info)
    a = sub.add_parser("accuracy", help="the paper's accuracy table, and curve and region distances to the exact section")
    _slicing_options(a)
    a.add_argument("--layers", type=int, default=0, help="check this many layers, evenly spread, against the exact section's outline (default all)")
    a.add_argument("--no-exact", action="store_true", help="skip the OpenCascade check")
    a.add_argument("--json", help="also write the numbers to this file")
    a.set_defaults(func=cmd_accuracy)
    g = sub.add_parser("figures", help="the paper's figures (cells, curves, boundary, fit, steps, 3-D stack, errors)")
    _slicing_options(g)
    g.add_argument("-o", "--output", default="figures")
    g.add_argument("--layers", type=_layers, metavar="I,J,...", help="layers to draw (default three over the height)")
    g.add_argument("--at", type=_point("--at"), metavar="X,Y",
                   help="centre the layer pictures' windows here, mm (default: a gap, else the worst fit error)")
    g.add_argument("--format", type=_picture_formats("--format"), default=("png",), metavar="png,svg",
                   help="picture formats (default png)")
    _adaptive_options(g, "adaptive layer heights as for slice; adds layer_heights.png (thickness against z)")
    g.set_defaults(func=cmd_figures)
    v = sub.add_parser("view", help="write DIR/preview.html: the layers in a browser page (slider, zoom, 3-D stack)")
    v.add_argument("folder", metavar="DIR", help="a folder pointslice slice wrote (with layers.json)")
    v.add_argument("-o", "--output", help="page to write (default DIR/preview.html)")
    v.set_defaults(func=cmd_view)
    w = sub.add_parser("warm-up", help="compile the kernels into numba's on-disk cache once, after installing")
    w.set_defaults(func=cmd_warm_up)
    from .batch.cli import add_batch_parser

    add_batch_parser(sub, s).set_defaults(func=cmd_batch)
    for p in sub.choices.values():
        p.add_argument("-q", "--quiet", action="store_true",
                       help="no progress bars and nothing on stdout (warnings and errors still on stderr)")
    return ap


def _os_error(exc: OSError):
    """One line for an OSError: the file, then what the system said."""
    import errno

    what = exc.strerror or str(exc)
    if exc.errno == errno.ENOSPC:
        what += " (free some space, or write elsewhere with -o)"
    return f"{exc.filename}: {what}" if exc.filename is not None else what


def main(argv=None):
    """Run a command; every failure is one line on stderr (exit 2 for bad input or a fault of the
    system, 130 for Ctrl-C, 143 for SIGTERM, 1 for a bug)."""
    import os

    from .faults import ExitCode, Terminated, install_handlers, restore_handlers, signal_received

    ap = build_parser()
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # a bad option (one line already printed), or --help
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    previous = install_handlers()
    global _QUIET
    _QUIET = bool(getattr(args, "quiet", False))
    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO() if _QUIET else sys.stdout):
            # numpy's RuntimeWarnings on a degenerate input are not for the user: the checks say it
            warnings.simplefilter("ignore", RuntimeWarning)
            return args.func(args)
    except PointsliceError as exc:
        message = f"error: {exc}"
        code = EXIT_BAD_INPUT
    except KeyboardInterrupt:
        message, code = "interrupted", ExitCode.INTERRUPTED
    except Terminated as exc:
        message, code = f"{exc}; stopped", ExitCode.TERMINATED
    except OSError as exc:
        message, code = f"error: {_os_error(exc)}", EXIT_BAD_INPUT
    except MemoryError:
        message, code = "error: out of memory (try a larger epsilon or fewer --jobs)", EXIT_BAD_INPUT
    except RecursionError:
        message, code = "error: input nested too deeply to read", EXIT_BAD_INPUT
    except Exception as exc:
        if isinstance(exc, SystemError) and signal_received() is not None:
            # a Ctrl-C that landed inside a compiled kernel comes out as a SystemError
            message, code = "interrupted", ExitCode.INTERRUPTED
        else:
            if os.environ.get("POINTSLICE_TRACEBACK"):
                raise
            first = str(exc).splitlines()[0] if str(exc) else ""
            message = (f"internal error: {type(exc).__name__}: {first[:300]} "
                       f"(a bug; POINTSLICE_TRACEBACK=1 shows where)")
            code = ExitCode.INTERNAL
    finally:
        restore_handlers(previous)
    print(f"pointslice: {_one_line(message)}", file=sys.stderr)
    return int(code)


def _one_line(text):
    """Control characters (a newline in a file name, say) escaped: the message stays one line."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


if __name__ == "__main__":
    sys.exit(main())
