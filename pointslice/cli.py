"""Command-line interface: a thin layer over :func:`pointslice.slice_model`."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from .errors import PointsliceError
from .model import UNITS

EXIT_BAD_INPUT = 2
UNIT_NAMES = list(UNITS)


def _positive(name):
    def parse(text):
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not v > 0:
            raise argparse.ArgumentTypeError(f"{name} must be positive, got {text}")
        return v

    return parse


def _epsilon(text):
    return "auto" if text.strip().lower() == "auto" else _positive("--epsilon")(text)


def _layers(text):
    try:
        return tuple(int(t) for t in text.split(",") if t.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"--debug-layers: expected comma-separated integers, got {text!r}") from None


def _check_writable(outdir: Path):
    """Fail before the work, not after it, when the output folder cannot be written."""
    import tempfile

    try:
        outdir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=outdir):
            pass
    except OSError as exc:
        raise PointsliceError(f"{outdir}: cannot write output here ({exc.strerror or exc})") from None


def _progress_bar(total_hint=None):
    """A tqdm bar on a terminal; nothing when stderr is piped."""
    if not sys.stderr.isatty():
        return None, lambda: None
    from tqdm import tqdm

    bar = tqdm(total=total_hint, unit="layer", desc="slicing", leave=False)

    def update(done, total):
        bar.total = total
        bar.n = done
        bar.refresh()

    return update, bar.close


def cmd_slice(args):
    from . import slice_model
    from .export import write_layers_json
    from .params import SliceParams

    outdir = Path(args.output)
    _check_writable(outdir)
    from .export.formats import parse_formats
    from .export.profiles import load_profile

    formats = parse_formats(args.format) if args.format else []
    profile = load_profile(args.profile)
    if args.pixel_size is not None or args.extrusion_width is not None:
        from dataclasses import replace

        profile = replace(profile, **{k: v for k, v in (("pixel_size", args.pixel_size),
                                                        ("extrusion_width", args.extrusion_width)) if v is not None})
    if args.epsilon == "auto":
        from .api import cloud_epsilon
        from .model import load_model

        m = load_model(args.model, scale=args.scale, units=args.units)
        if m.points is None:
            raise PointsliceError("--epsilon auto is for point clouds; give eps in mm for surfaces and meshes")
        args.epsilon = float(f"{cloud_epsilon(m.points):.3g}")
        print(f"epsilon auto: {args.epsilon:g} mm from the cloud's point spacing")
    debug_dir = Path(args.debug) if args.debug else None
    if debug_dir:
        _check_writable(debug_dir)
    params = SliceParams(
        layer_height=args.layer_height,
        epsilon=args.epsilon,
        density=args.density,
        refine=args.refine,
        fit_tolerance=args.fit_tolerance,
        degree=args.degree,
        corner_angle=args.corner_angle,
        close_gaps=args.close_gaps,
        jobs=args.jobs,
        debug_layers=args.debug_layers or (),
    )
    if debug_dir and not args.debug_layers:
        # a handful of layers spread over the height, chosen once the height is known
        from .api import prepare

        _, _, _, bbox, z, _ = prepare(args.model, params, args.scale, args.center, args.units)
        picks = sorted({int(round(f * (len(z) - 1))) for f in (0.05, 0.25, 0.5, 0.75, 0.95)})
        params = SliceParams(**{**params.__dict__, "debug_layers": tuple(picks)})
    update, close = _progress_bar()
    t0 = time.perf_counter()
    try:
        result = slice_model(args.model, params=params, scale=args.scale, center=args.center,
                             units=args.units, progress=update)
    finally:
        close()
    elapsed = time.perf_counter() - t0
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    from .export.formats import ExportOptions, check, export

    options = ExportOptions(profile, args.per_layer_svg)
    check(result, formats, options)  # a part too big for the printer writes no file at all
    path = write_layers_json(result, outdir / "layers.json")
    if formats:
        written = export(result, outdir, formats, options)
        for name, paths in written.items():
            shown = paths[0] if len(paths) == 1 else f"{len(paths)} files in {paths[0].parent}"
            print(f"{name}: {shown}")
    n_contours = sum(len(layer.contours) for layer in result.layers)
    n_open = sum(not c.closed for layer in result.layers for c in layer.contours)
    empty = [layer.index for layer in result.layers if not layer.contours]
    print(
        f"{result.model.source}: {len(result.layers)} layers, {n_contours} contours "
        f"({n_open} open), {result.n_points:,} points, {elapsed:.2f} s -> {path}"
    )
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
        for i, dbg in sorted(result.debug.items()):
            count += len(write_layer_figures(result.layers[i], dbg, debug_dir))
        print(f"debug: {count} images of layers {sorted(result.debug)} -> {debug_dir}")
    return 0


def cmd_info(args):
    from collections import Counter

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
        format_table,
        paper_statistics,
        placed_file_shape,
        report,
        surfaces_to_shape,
        two_sided_statistics,
    )
    from .export import atomic_write

    result = slice_model(args.model, layer_height=args.layer_height, epsilon=args.epsilon, refine=args.refine,
                         scale=args.scale, units=args.units, jobs=args.jobs)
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
        n = len(result.layers)
        picks = None if not args.layers or args.layers >= n else np.linspace(0, n - 1, args.layers).astype(int)
        exact = two_sided_statistics(result, shape, picks)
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
    params = SliceParams(layer_height=args.layer_height, epsilon=args.epsilon, refine=args.refine, jobs=args.jobs)
    if args.layers:
        picks = args.layers
    else:
        _, _, _, _, z, _ = prepare(args.model, params, args.scale, False, args.units)
        picks = tuple(sorted({int(round(f * (len(z) - 1))) for f in (0.05, 0.5, 0.9)}))
    params = SliceParams(**{**params.__dict__, "debug_layers": picks})
    result = slice_model(args.model, params=params, scale=args.scale, units=args.units)
    bad = [i for i in picks if i not in result.debug]
    if bad:
        raise PointsliceError(f"--layers: {bad} not in 0..{len(result.layers) - 1}")
    paths = write_figures(result, outdir, list(picks))
    print(f"{len(paths)} figures of layers {list(picks)} -> {outdir}")
    return 0


def cmd_batch(args):
    from .batch.cli import run_from_args

    return run_from_args(args)


def _slicing_options(p):
    """The model and slicing options that ``accuracy`` and ``figures`` share."""
    p.add_argument("model", nargs="?", default="teapot")
    p.add_argument("--layer-height", type=_positive("--layer-height"), default=0.1)
    p.add_argument("--epsilon", type=_positive("--epsilon"), default=0.05)
    p.add_argument("--refine", default="plane", choices=["plane", "none"])
    p.add_argument("--scale", type=_positive("--scale"), default=1.0)
    p.add_argument("--units", choices=UNIT_NAMES)
    p.add_argument("--jobs", type=int, default=0)


def build_parser():
    ap = argparse.ArgumentParser(
        prog="pointslice",
        description="Slice free-form CAD models into 3-D printing layers by way of a point cloud.",
    )
    sub = ap.add_subparsers(dest="command", required=True)
    s = sub.add_parser("slice", help="slice a model into layers (writes DIR/layers.json)")
    s.add_argument("model", nargs="?", default="teapot",
                   help="built-in name (teapot, sphere, torus, cylinder) or file (.bpt, .step, .iges, .brep); default teapot")
    s.add_argument("-o", "--output", default="out", help="output folder (default: out)")
    s.add_argument("--layer-height", type=_positive("--layer-height"), default=0.1, help="lambda, mm (default 0.1)")
    s.add_argument("--epsilon", type=_epsilon, default=0.05,
                   help="eps, the printer's addressability, mm (default 0.05); 'auto' for a point cloud")
    s.add_argument("--density", type=_positive("--density"), default=0.7,
                   help="sample spacing as a fraction of eps, below 1 (default 0.7)")
    s.add_argument("--refine", default="plane", choices=["plane", "none"],
                   help="boundary samples: plane crossing from the points (default) or cell centres (the paper)")
    s.add_argument("--fit-tolerance", type=_positive("--fit-tolerance"), default=None,
                   help="max fit error, mm (default eps/5, or eps with --refine none)")
    s.add_argument("--degree", type=int, default=3, help="degree of the fitted curves (default 3)")
    s.add_argument("--corner-angle", type=float, default=40.0,
                   help="keep turns sharper than this many degrees as corners (default 40, 0: off)")
    s.add_argument("--close-gaps", type=float, default=0.0, metavar="W",
                   help="close open curves whose ends are at most W mm apart, and say which layers")
    s.add_argument("--jobs", type=int, default=0, help="worker processes (default 0: all cores)")
    s.add_argument("--scale", type=_positive("--scale"), default=1.0, help="scale the model's coordinates")
    s.add_argument("--center", action="store_true", help="centre the model on x = y = 0")
    s.add_argument("--units", choices=UNIT_NAMES,
                   help="unit of the file's coordinates, overriding the file's own")
    s.add_argument("--format", metavar="A,B,...",
                   help="also write: cli, cli-binary, svg, dxf, png, sl1, gcode, 3dm (or all)")
    s.add_argument("--profile", help="printer profile: a built-in name (generic-fdm, prusa-mk3s, prusa-sl1, msla-192x120) or a TOML file")
    s.add_argument("--per-layer-svg", action="store_true", help="with --format svg, also one SVG per layer")
    s.add_argument("--pixel-size", type=float, help="PNG mask pixel size, mm (default: the profile's)")
    s.add_argument("--extrusion-width", type=float, help="G-code extrusion width, mm (default: the profile's)")
    s.add_argument("--debug", metavar="DIR", help="write images of each stage for some layers to DIR")
    s.add_argument("--debug-layers", type=_layers, metavar="I,J,...", help="layers for --debug")
    s.set_defaults(func=cmd_slice)
    i = sub.add_parser("info", help="what a model holds: faces, trims, units, size, points needed")
    i.add_argument("model", nargs="?", default="teapot")
    i.add_argument("--epsilon", type=_positive("--epsilon"), default=0.05, help="eps for the point estimate")
    i.add_argument("--scale", type=_positive("--scale"), default=1.0)
    i.add_argument("--units", choices=UNIT_NAMES)
    i.set_defaults(func=cmd_info)
    a = sub.add_parser("accuracy", help="the paper's accuracy table and a two-sided check against the exact section")
    _slicing_options(a)
    a.add_argument("--layers", type=int, default=0, help="check this many layers, evenly spread, against the exact section (default all)")
    a.add_argument("--no-exact", action="store_true", help="skip the OpenCascade check")
    a.add_argument("--json", help="also write the numbers to this file")
    a.set_defaults(func=cmd_accuracy)
    g = sub.add_parser("figures", help="the paper's figures (cells, curves, boundary, fit, steps, 3-D stack, errors)")
    _slicing_options(g)
    g.add_argument("-o", "--output", default="figures")
    g.add_argument("--layers", type=_layers, metavar="I,J,...", help="layers to draw (default three over the height)")
    g.set_defaults(func=cmd_figures)
    from .batch.cli import add_batch_parser

    add_batch_parser(sub, s).set_defaults(func=cmd_batch)
    return ap


def main(argv=None):
    ap = build_parser()
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except PointsliceError as exc:
        print(f"pointslice: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("pointslice: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
