"""Pictures of a layer's stages, like the paper's Figures 4 to 10 (``--debug DIR``)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..slicing.cells import BLACK, BLUE, RED
from ..slicing.layer import Layer, LayerDebug

_COLOURS = {RED: (0.85, 0.15, 0.15), BLUE: (0.15, 0.3, 0.85), BLACK: (0.0, 0.0, 0.0)}


def cell_image(dbg: LayerDebug, values, pad=2):
    """An RGB image over the layer's cell bounding box; ``values`` maps key -> rgb."""
    xy = dbg.cells.xy(dbg.cells.keys)
    lo = xy.min(axis=0) - pad
    hi = xy.max(axis=0) + pad
    img = np.ones((hi[1] - lo[1] + 1, hi[0] - lo[0] + 1, 3))
    for keys, rgb in values:
        c = dbg.cells.xy(keys) - lo
        img[c[:, 1], c[:, 0]] = rgb
    g = dbg.grid
    extent = (g.x0 + lo[0] * g.eps, g.x0 + (hi[0] + 1) * g.eps, g.y0 + lo[1] * g.eps, g.y0 + (hi[1] + 1) * g.eps)
    return img, extent


def write_layer_figures(layer: Layer, dbg: LayerDebug, outdir, prefix=None):
    """Write PNGs of one layer's cells, curves, boundary and fit; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    prefix = prefix or f"layer{layer.index:05d}"
    cells = dbg.cells
    paths = []

    def save(fig, name):
        path = outdir / f"{prefix}_{name}.png"
        tmp = path.with_suffix(".tmp.png")
        fig.savefig(tmp, dpi=110, bbox_inches="tight")
        plt.close(fig)
        os.replace(tmp, path)
        paths.append(path)

    def axes(title):
        fig, ax = plt.subplots(figsize=(7, 7))
        ax.set_aspect("equal")
        ax.set_title(f"layer {layer.index}, z = {layer.z:.3f} mm: {title}")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("y (mm)")
        return fig, ax

    # Figs. 4-6: RED / BLUE cells, with BLACK (first pass and after transitions)
    first = cells.keys[cells.first_black]
    red = cells.keys[cells.colour == RED]
    blue = cells.keys[cells.colour == BLUE]
    black = cells.keys[cells.colour == BLACK]
    img, ext = cell_image(dbg, [(red, _COLOURS[RED]), (blue, _COLOURS[BLUE]), (black, (0.5, 0.5, 0.5)), (first, (0, 0, 0))])
    fig, ax = axes("RED / BLUE cells, BLACK (black: points above and below, grey: transitions)")
    ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
    save(fig, "1_cells")

    # Fig. 7: separated curves
    cmap = plt.get_cmap("tab10")
    vals = [(dbg.cells.black_keys[dbg.labels == k], cmap(k % 10)[:3]) for k in range(int(dbg.labels.max(initial=-1)) + 1)]
    if vals:
        img, ext = cell_image(dbg, vals)
        fig, ax = axes(f"{len(vals)} separated curve(s)")
        ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
        save(fig, "2_curves")

        # Fig. 8: boundary cells kept (black) and removed (red)
        kept = np.concatenate([c[:, 1] * cells.width + c[:, 0] for c in dbg.chains]) if dbg.chains else np.zeros(0, int)
        removed = np.setdiff1d(black, kept)
        img, ext = cell_image(dbg, [(removed, (0.9, 0.3, 0.3)), (kept, (0, 0, 0))])
        fig, ax = axes("boundary cells kept (black) and removed (red)")
        ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
        save(fig, "3_boundary")

        # Fig. 9: fitted curves over the cells
        img, ext = cell_image(dbg, [(black, (0.75, 0.75, 0.75)), (kept, (0.4, 0.4, 0.4))])
        fig, ax = axes("fitted B-spline curves over the boundary cells")
        ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
        for k, (c, s) in enumerate(zip(layer.contours, dbg.samples)):
            ax.plot(s[:, 0], s[:, 1], ".", ms=2, color="tab:orange")
            p = c.sample(spacing=dbg.grid.eps / 4)
            ax.plot(p[:, 0], p[:, 1], "-", lw=1, color=cmap(k % 10), label=f"{'closed' if c.closed else 'open'}, {c.n_control} ctrl")
            ax.plot(c.control_points[:, 0], c.control_points[:, 1], "x", ms=3, color=cmap(k % 10))
        ax.legend(fontsize=7, loc="upper right")
        save(fig, "4_fit")
    return paths

