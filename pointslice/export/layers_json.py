"""``layers.json``: the documented result file (see the README for its fields)."""

from __future__ import annotations

import json

from ..tol import polyline_tolerance
from .atomic import atomic_write

FORMAT_VERSION = 1


def result_to_dict(result) -> dict:
    """Plain-JSON view of a :class:`pointslice.SliceResult`."""
    import numpy as np  # here, not at import: the CLI's --help imports this module's package

    from .regions import roles

    p = result.params
    m = result.model
    plan = getattr(result, "layer_plan", None)  # None: uniform layers (no per-layer thickness written)
    extra = {}
    if plan is not None:
        extra["layer_plan"] = {
            "mode": "adaptive" if p.adaptive is not None else "snapped",
            "cusp": p.adaptive,
            "min_layer_height": p.min_layer_height if p.adaptive is not None else p.layer_height,
            "max_layer_height": p.max_layer_height if p.adaptive is not None else p.layer_height,
            "flats": [float(f) for f in plan.flats],
        }
    out = {
        "format": "pointslice-layers",
        "version": FORMAT_VERSION,
        "units": "mm",
        "layer_height": p.layer_height,
        "epsilon": p.epsilon,
        "refine": p.refine.value,
        "fit_tolerance": p.tolerance,
        **extra,
        "model": {
            "source": m.source,
            "transform": {"scale": m.scale, "translate": [float(t) for t in m.translate]},
            "bbox": [[float(v) for v in row] for row in result.bbox],
        },
        "points": int(result.n_points),
        "layers": [
            {
                "index": layer.index,
                "z": layer.z,
                **({} if plan is None else {"thickness": float(plan.top[layer.index] - plan.bottom[layer.index]),
                                            "top": float(plan.top[layer.index])}),
                "gaps": [{"x": x, "y": y, "width": w} for x, y, w in layer.gaps],
                "closed_gaps": layer.closed_gaps,
                "dropped_inside": layer.dropped,
                "spikes_removed": layer.spikes,
                "closed_gap_sites": [{"x": x, "y": y, "width": w} for x, y, w in layer.closed_gap_sites],
                "spike_sites": [{"x": x, "y": y, "length": n, "width": w} for x, y, n, w in layer.spike_sites],
                "contours": [
                    {
                        "closed": bool(c.closed),
                        "role": role,
                        "degree": int(c.degree),
                        "knots": np.asarray(c.knots, float).tolist(),
                        "control_points": np.asarray(c.control_points, float).tolist(),
                        "max_error": float(c.max_error),
                        "samples": int(c.n_samples),
                    }
                    for c, role in zip(layer.contours, layer.roles or roles(layer, polyline_tolerance(p.epsilon)))
                ],
            }
            for layer in result.layers
        ],
    }
    return out


def write_layers_json(result, path):
    """Write ``layers.json`` atomically; returns the path."""
    # dumps, not dump: only the one-shot encoder is the C one (dump is 5x slower here)
    text = json.dumps(result_to_dict(result), separators=(",", ":"))
    with atomic_write(path) as fh:
        fh.write(text)
    return path
