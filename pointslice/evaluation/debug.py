"""Pictures of a layer's stages, like the paper's Figures 4 to 10 (``--debug DIR``).

A whole layer is thousands of cells across (the teapot's 1,600 at eps 0.05 mm), more than a
picture has pixels: each stage is drawn in a window of :data:`WINDOW` cells around a point of
interest (:func:`focus_point`: a given point, else the widest gap, a closed gap, a cut spike,
else the worst fit error), at :data:`PIXELS_PER_CELL` pixels per cell or more, with the cell
grid drawn, and an overview of the whole layer shows where the window is. PNG, SVG or both.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..slicing.cells import BLACK, BLUE, RED
from ..slicing.output import Layer, LayerDebug

_COLOURS = {RED: (0.85, 0.15, 0.15), BLUE: (0.15, 0.3, 0.85), BLACK: (0.0, 0.0, 0.0)}
#: Cells across a window.
WINDOW = 48
#: Figure size (inches) and resolution: the axes of a window picture are about 560 pixels
#: across, about 11 pixels per cell for :data:`WINDOW` cells.
FIGSIZE, DPI = 7.0, 110
#: The least pixels per cell of a window picture (a test checks it on the PNG).
PIXELS_PER_CELL = 4
FORMATS = ("png", "svg")


@dataclass(frozen=True)
class Focus:
    """Where a window is centred (mm) and why."""

    x: float
    y: float
    why: str


def worst_fit(layer: Layer, dbg: LayerDebug):
    """(x, y, distance) of the boundary sample farthest from its fitted curve, or None."""
    import shapely

    best = None
    for c, s in zip(layer.contours, dbg.samples):
        if not len(s):
            continue
        # to the polyline through the curve every eps / 20 (its chords are within 1e-4 eps of it
        # on any curve the fit makes), not to its vertices
        d = shapely.distance(shapely.points(s), shapely.LineString(c.sample(spacing=dbg.grid.eps / 20)))
        k = int(np.argmax(d))
        if best is None or d[k] > best[2]:
            best = (float(s[k, 0]), float(s[k, 1]), float(d[k]))
    return best


def focus_point(layer: Layer, dbg: LayerDebug, at=None) -> Focus | None:
    """The point a layer's window is centred on: ``at`` (x, y) if given, else the widest gap,
    a closed gap, a cut spike, the worst fit error; None for a layer without curves."""
    if at is not None:
        return Focus(float(at[0]), float(at[1]), f"at ({at[0]:g}, {at[1]:g})")
    if layer.gaps:
        x, y, w = max(layer.gaps, key=lambda g: g[2])
        return Focus(x, y, f"widest gap, {w:.3f} mm")
    if layer.closed_gap_sites:
        x, y, w = max(layer.closed_gap_sites, key=lambda g: g[2])
        return Focus(x, y, f"closed gap, {w:.3f} mm")
    if layer.spike_sites:
        x, y, n, _ = layer.spike_sites[0]
        return Focus(x, y, f"spike cut, {n:.3f} mm long")
    worst = worst_fit(layer, dbg)
    if worst is not None:
        return Focus(worst[0], worst[1], f"worst fit error, {worst[2]:.4f} mm")
    return None


def _cell_image(dbg: LayerDebug, values, pad=2, box=None):
    """An RGB image over the layer's cell bounding box (or ``box``: (lo, hi) cells); ``values``
    maps key -> rgb."""
    if box is None:
        xy = dbg.cells.xy(dbg.cells.keys)
        lo = xy.min(axis=0) - pad
        hi = xy.max(axis=0) + pad
    else:
        lo, hi = (np.asarray(b, np.int64) for b in box)
    img = np.ones((hi[1] - lo[1] + 1, hi[0] - lo[0] + 1, 3))
    for keys, rgb in values:
        c = dbg.cells.xy(keys) - lo
        ok = (c >= 0).all(axis=1) & (c[:, 0] <= hi[0] - lo[0]) & (c[:, 1] <= hi[1] - lo[1])
        img[c[ok, 1], c[ok, 0]] = rgb
    g = dbg.grid
    extent = (g.x0 + lo[0] * g.eps, g.x0 + (hi[0] + 1) * g.eps, g.y0 + lo[1] * g.eps, g.y0 + (hi[1] + 1) * g.eps)
    return img, extent


def window_box(dbg: LayerDebug, focus: Focus | None, window=WINDOW):
    """(lo, hi) cells of the window around ``focus`` (None: the whole layer)."""
    if focus is None:
        return None
    g = dbg.grid
    c = np.floor([(focus.x - g.x0) / g.eps, (focus.y - g.y0) / g.eps]).astype(np.int64)
    return c - window // 2, c - window // 2 + window - 1


def draw_cells(ax, dbg, values, box):
    """Cells (and, in a window, the cell grid) on ``ax``."""
    img, ext = _cell_image(dbg, values, box=box)
    ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
    if box is not None:
        g = dbg.grid
        xs = g.x0 + np.arange(box[0][0], box[1][0] + 2) * g.eps
        ys = g.y0 + np.arange(box[0][1], box[1][1] + 2) * g.eps
        ax.vlines(xs, ys[0], ys[-1], color="0.6", lw=0.4)
        ax.hlines(ys, xs[0], xs[-1], color="0.6", lw=0.4)
        ax.set_xlim(xs[0], xs[-1])
        ax.set_ylim(ys[0], ys[-1])


def save_figure(fig, path: Path, formats=("png",)):
    """Save ``fig`` as ``path`` with each format's suffix (atomically); returns the paths."""
    import matplotlib.pyplot as plt

    out = []
    for fmt in formats:
        target = path.with_suffix(f".{fmt}")
        tmp = target.with_name(f".{target.stem}.tmp.{fmt}")
        fig.savefig(tmp, dpi=DPI, bbox_inches="tight")
        os.replace(tmp, target)
        out.append(target)
    plt.close(fig)
    return out


def write_layer_figures(layer: Layer, dbg: LayerDebug, outdir, prefix=None, at=None, formats=("png",)):
    """Write pictures of one layer's cells, curves, boundary and fit; returns the paths.

    Parameters
    ----------
    at : (x, y), optional
        Centre of the window (mm); default :func:`focus_point`'s choice.
    formats : sequence of {"png", "svg"}
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    prefix = prefix or f"layer{layer.index:05d}"
    cells = dbg.cells
    paths = []
    focus = focus_point(layer, dbg, at)
    box = window_box(dbg, focus)
    where = "" if focus is None else f"\n{WINDOW} x {WINDOW} cells around ({focus.x:.3f}, {focus.y:.3f}): {focus.why}"

    def save(fig, name):
        paths.extend(save_figure(fig, outdir / f"{prefix}_{name}.png", formats))

    def axes(title):
        fig, ax = plt.subplots(figsize=(FIGSIZE, FIGSIZE))
        ax.set_aspect("equal")
        ax.set_title(f"layer {layer.index}, z = {layer.z:.3f} mm: {title}{where}", fontsize=9)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        return fig, ax

    def mark(ax):
        if focus is not None:
            ax.plot([focus.x], [focus.y], "o", mfc="none", mec="magenta", ms=14, mew=1.5)

    first = cells.keys[cells.first_black]
    red = cells.keys[cells.colour == RED]
    blue = cells.keys[cells.colour == BLUE]
    black = cells.keys[cells.colour == BLACK]
    cmap = plt.get_cmap("tab10")

    # overview: the whole layer and where the window is
    if box is not None:
        fig, ax = plt.subplots(figsize=(FIGSIZE, FIGSIZE))
        ax.set_aspect("equal")
        ax.set_title(f"layer {layer.index}, z = {layer.z:.3f} mm: the window{where}", fontsize=9)
        for k, c in enumerate(layer.contours):
            p = c.sample(spacing=dbg.grid.eps)
            ax.plot(p[:, 0], p[:, 1], "-", lw=1, color=cmap(k % 10))
        g = dbg.grid
        x0, y0 = g.x0 + box[0][0] * g.eps, g.y0 + box[0][1] * g.eps
        ax.add_patch(matplotlib.patches.Rectangle((x0, y0), WINDOW * g.eps, WINDOW * g.eps, fill=False,
                                                  ec="magenta", lw=1.5))
        mark(ax)
        save(fig, "0_overview")

    # Figs. 4-6: RED / BLUE cells, with BLACK (first pass and after transitions)
    fig, ax = axes("RED / BLUE cells, BLACK (black: points above and below, grey: transitions)")
    draw_cells(ax, dbg, [(red, _COLOURS[RED]), (blue, _COLOURS[BLUE]), (black, (0.5, 0.5, 0.5)), (first, (0, 0, 0))], box)
    save(fig, "1_cells")

    # Fig. 7: separated curves
    vals = [(dbg.cells.black_keys[dbg.labels == k], cmap(k % 10)[:3]) for k in range(int(dbg.labels.max(initial=-1)) + 1)]
    if vals:
        fig, ax = axes(f"{len(vals)} separated curve(s)")
        draw_cells(ax, dbg, vals, box)
        save(fig, "2_curves")

        # Fig. 8: boundary cells kept (black) and removed (red)
        kept = np.concatenate([c[:, 1] * cells.width + c[:, 0] for c in dbg.chains]) if dbg.chains else np.zeros(0, int)
        removed = np.setdiff1d(black, kept)
        fig, ax = axes("boundary cells kept (black) and removed (red)")
        draw_cells(ax, dbg, [(removed, (0.9, 0.3, 0.3)), (kept, (0, 0, 0))], box)
        save(fig, "3_boundary")

        # Fig. 9: fitted curves over the cells
        fig, ax = axes("fitted B-spline curves over the boundary cells")
        draw_cells(ax, dbg, [(black, (0.75, 0.75, 0.75)), (kept, (0.4, 0.4, 0.4))], box)
        lim = (ax.get_xlim(), ax.get_ylim())
        for k, (c, s) in enumerate(zip(layer.contours, dbg.samples)):
            ax.plot(s[:, 0], s[:, 1], ".", ms=3 if box is not None else 2, color="tab:orange")
            p = c.sample(spacing=dbg.grid.eps / 4)
            ax.plot(p[:, 0], p[:, 1], "-", lw=1, color=cmap(k % 10), label=f"{'closed' if c.closed else 'open'}, {c.n_control} ctrl")
            ax.plot(c.control_points[:, 0], c.control_points[:, 1], "x", ms=3, color=cmap(k % 10))
        mark(ax)
        if box is not None:
            ax.set_xlim(*lim[0])
            ax.set_ylim(*lim[1])
        ax.legend(fontsize=7, loc="upper right")
        save(fig, "4_fit")
    return paths
