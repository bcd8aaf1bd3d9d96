"""Figures like the paper's (``pointslice figures``): Figs. 4 to 11 and an error histogram."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..slicing.cells import BLACK, BLUE, RED
from .debug import WINDOW, draw_cells, focus_point, save_figure, window_box, write_layer_figures


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, formats=("png",)):
    """Save as each format; returns the first path."""
    return save_figure(fig, Path(path), formats)[0]


def steps_figure(layer, dbg, path, at=None, formats=("png",)):
    """The paper's Fig. 10: the steps of one layer in six panels, in the window of
    :data:`.debug.WINDOW` cells around :func:`.debug.focus_point`."""
    plt = _plt()
    cells = dbg.cells
    red = cells.keys[cells.colour == RED]
    blue = cells.keys[cells.colour == BLUE]
    black = cells.keys[cells.colour == BLACK]
    first = cells.keys[cells.first_black]
    trans = np.setdiff1d(black, first)
    kept = np.concatenate([c[:, 1] * cells.width + c[:, 0] for c in dbg.chains]) if dbg.chains else np.zeros(0, int)
    r_c, b_c, k_c = (0.85, 0.15, 0.15), (0.15, 0.3, 0.85), (0, 0, 0)
    panels = [
        ("RED and BLUE cells (purple: to become BLACK)", [(red, r_c), (blue, b_c), (trans, (0.55, 0.2, 0.6)), (first, (0.55, 0.2, 0.6))]),
        ("BLACK: points above and below", [(red, r_c), (blue, b_c), (trans, (0.6, 0.6, 0.6)), (first, k_c)]),
        ("BLACK after RED/BLUE transitions", [(red, r_c), (blue, b_c), (black, k_c)]),
        (f"{int(dbg.labels.max(initial=-1)) + 1} separated curve(s)", None),
        ("boundary cells kept (black), removed (red)", [(np.setdiff1d(black, kept), (0.9, 0.3, 0.3)), (kept, k_c)]),
        ("fitted B-spline curve(s)", [(black, (0.8, 0.8, 0.8))]),
    ]
    fig, axes = plt.subplots(2, 3, figsize=(15, 10))
    cmap = plt.get_cmap("tab10")
    focus = focus_point(layer, dbg, at)
    box = window_box(dbg, focus)
    for ax, (title, layers) in zip(axes.ravel(), panels):
        ax.set_title(title, fontsize=10)
        ax.set_aspect("equal")
        if layers is None:
            layers = [(dbg.cells.black_keys[dbg.labels == k], cmap(k % 10)[:3]) for k in range(int(dbg.labels.max(initial=-1)) + 1)]
        if layers:
            draw_cells(ax, dbg, layers, box)
    ax = axes.ravel()[-1]
    lim = (ax.get_xlim(), ax.get_ylim())
    for k, c in enumerate(layer.contours):
        p = c.sample(spacing=dbg.grid.eps / 4)
        ax.plot(p[:, 0], p[:, 1], "-", lw=1.2, color=cmap(k % 10))
    if box is not None:
        ax.set_xlim(*lim[0])
        ax.set_ylim(*lim[1])
    where = "" if focus is None else f" ({WINDOW} x {WINDOW} cells around ({focus.x:.2f}, {focus.y:.2f}): {focus.why})"
    fig.suptitle(f"layer {layer.index}, z = {layer.z:.3f} mm{where}", fontsize=12)
    return _save(fig, path, formats)


def stack_figure(result, path, highlight=(), every=None, formats=("png",)):
    """The paper's Fig. 11: the slices stacked in 3-D, some highlighted."""
    plt = _plt()
    fig = plt.figure(figsize=(9, 8))
    ax = fig.add_subplot(projection="3d")
    n = len(result.layers)
    every = every or max(1, n // 60)
    for layer in result.layers[::every]:
        for c in layer.contours:
            p = c.sample(spacing=result.params.epsilon * 10)
            ax.plot(p[:, 0], p[:, 1], np.full(len(p), layer.z), lw=0.5, color="0.4")
    for i in highlight:
        layer = result.layers[i]
        for c in layer.contours:
            p = c.sample(spacing=result.params.epsilon * 2)
            ax.plot(p[:, 0], p[:, 1], np.full(len(p), layer.z), lw=2, color="tab:red")
    box = result.bbox
    span = (box[1] - box[0]).max() / 2
    mid = (box[0] + box[1]) / 2
    ax.set_xlim(mid[0] - span, mid[0] + span)
    ax.set_ylim(mid[1] - span, mid[1] + span)
    ax.set_zlim(mid[2] - span, mid[2] + span)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    ax.set_title(f"{result.model.source}: one layer in {every} of {n}; layers {list(highlight)} in red")
    return _save(fig, path, formats)


def error_histogram(result, path, max_layers=120, formats=("png",)):
    """Per-layer maximum distance of the curves from the surfaces (the paper's projection)."""
    from .accuracy import SurfaceDistance

    plt = _plt()
    eps = result.params.epsilon
    step = max(1, len(result.layers) // max_layers)
    layers = [layer for layer in result.layers[::step] if layer.contours]
    dist = SurfaceDistance(result.model)
    maxes = []
    for layer in layers:
        xy = np.vstack([c.sample(spacing=eps) for c in layer.contours])
        maxes.append(dist(np.column_stack([xy, np.full(len(xy), layer.z)])).max())
    maxes = np.array(maxes) / eps
    fig, ax = plt.subplots(figsize=(8, 5))
    ax.hist(maxes, bins=30, color="tab:blue")
    ax.axvline(0.5, color="tab:red", ls="--", label="eps / 2")
    ax.set_xlabel("per-layer maximum distance from the surfaces (units of eps)")
    ax.set_ylabel("layers")
    ax.set_title(f"{result.model.source}: {len(layers)} layers, refine {result.params.refine.value}")
    ax.legend()
    return _save(fig, path, formats)


def _all(path, formats):
    return [path.with_suffix(f".{f}") for f in formats]


def write_figures(result, outdir, layers, at=None, formats=("png",), progress=None):
    """All figures for ``layers`` (indices that were sliced with debug data). Returns the paths.

    Parameters
    ----------
    at : (x, y), optional
        Centre of the layer windows (mm); default each layer's :func:`.debug.focus_point`.
    formats : sequence of {"png", "svg"}
    progress : callable(done, total), optional
        Called as each figure is written.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    total = len(layers) + bool(layers) + 1 + bool(result.model.surfaces)
    done = 0

    def step():
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    for i in layers:
        paths += write_layer_figures(result.layers[i], result.debug[i], outdir, at=at, formats=formats)
        step()
    if layers:
        i = layers[len(layers) // 2]
        paths += _all(steps_figure(result.layers[i], result.debug[i], outdir / f"fig10_steps_layer{i:05d}.png", at, formats),
                      formats)
        step()
    paths += _all(stack_figure(result, outdir / "fig11_stack.png", highlight=layers, formats=formats), formats)
    step()
    if result.model.surfaces:
        paths += _all(error_histogram(result, outdir / "error_histogram.png", formats=formats), formats)
        step()
    return paths


def layer_height_figure(entries, path, points=200_000):
    """Layer thickness against z beside each model's side view (adaptive layer heights).

    One row per model: the side view (x against z, the surface's samples; z stretched where the
    part is flat) and the thickness of the layer at each height, on the same z axis; flat faces
    (layer boundaries) dashed in red.

    Parameters
    ----------
    entries : list of (str, Model, LayerPlan)
        A title, the model as sliced, and its layer plan.
    path : str or Path
        The PNG written.
    points : int
        Surface samples drawn per side view (at most).

    Returns
    -------
    Path
    """
    from ..sampling import plan_sampling, sample

    plt = _plt()
    fig, axes = plt.subplots(len(entries), 2, figsize=(8.5, 3.0 * len(entries)), squeeze=False,
                             gridspec_kw={"width_ratios": [1.4, 1]})
    rng = np.random.default_rng(0)
    for (title, model, plan), (side, thick) in zip(entries, axes):
        box = model.bbox()
        size = box[1] - box[0]
        spacing = float(np.sqrt(2 * (size[0] * size[1] + size[1] * size[2] + size[0] * size[2]) / points))
        pts = sample(model, plan_sampling(model, spacing))
        if len(pts) > points:
            pts = pts[rng.choice(len(pts), points, replace=False)]
        side.scatter(pts[:, 0], pts[:, 2], s=0.3, c="0.4", alpha=0.3, lw=0, rasterized=True)
        side.set_title(title, fontsize=9)
        side.set_xlabel("x, mm", fontsize=8)
        side.set_ylabel("z, mm", fontsize=8)
        edges = np.r_[plan.bottom[:1], plan.top]
        thick.stairs(plan.thickness, edges, orientation="horizontal", color="tab:blue", lw=1)
        thick.set_xlim(0, plan.thickness.max() * 1.1)
        t = plan.thickness
        thick.set_title(f"{len(plan)} layers, {t.min():.3g} to {t.max():.3g} mm", fontsize=9)
        thick.set_xlabel("layer thickness, mm", fontsize=8)
        for f in plan.flats:
            for ax in (side, thick):
                ax.axhline(f, color="tab:red", lw=0.7, ls="--")
        for ax in (side, thick):
            ax.set_ylim(box[0, 2], box[1, 2])
            ax.tick_params(labelsize=7)
    fig.suptitle("adaptive layer heights (red dashes: flat faces, which are layer boundaries)", fontsize=10)
    fig.tight_layout()
    for (title, model, _), (side, _) in zip(entries, axes):
        # z drawn at a scale of its own: say how much larger than x's
        box = model.bbox()
        ext = side.get_window_extent()
        scale = (ext.height / (box[1, 2] - box[0, 2])) / (ext.width / np.ptp(side.get_xlim()))
        side.set_title(f"{title}: side view (z at {scale:.2g} x the scale of x)", fontsize=9)
    return _save(fig, Path(path))
