"""``layers.json``: the documented result file (see the README for its fields)."""

from __future__ import annotations

import json

from .atomic import atomic_write

FORMAT_VERSION = 1


def result_to_dict(result) -> dict:
    """Plain-JSON view of a :class:`pointslice.SliceResult`."""
    from .regions import roles

    p = result.params
    m = result.model
    return {
        "format": "pointslice-layers",
        "version": FORMAT_VERSION,
        "units": "mm",
        "layer_height": p.layer_height,
        "epsilon": p.epsilon,
        "refine": p.refine.value,
        "fit_tolerance": p.tolerance,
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
                "gaps": [{"x": x, "y": y, "width": w} for x, y, w in layer.gaps],
                "closed_gaps": layer.closed_gaps,
                "dropped_inside": layer.dropped,
                "spikes_removed": layer.spikes,
                "contours": [
                    {
                        "closed": bool(c.closed),
                        "role": role,
                        "degree": int(c.degree),
                        "knots": [float(k) for k in c.knots],
                        "control_points": [[float(x), float(y)] for x, y in c.control_points],
                        "max_error": float(c.max_error),
                        "samples": int(c.n_samples),
                    }
                    for c, role in zip(layer.contours, roles(layer, p.epsilon / 20))
                ],
            }
            for layer in result.layers
        ],
    }


def write_layers_json(result, path):
    """Write ``layers.json`` atomically; returns the path."""
    data = result_to_dict(result)
    with atomic_write(path) as fh:
        json.dump(data, fh, separators=(",", ":"))
    return path
