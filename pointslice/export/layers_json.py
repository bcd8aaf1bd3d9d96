"""``layers.json``: the documented result file (see the README for its fields)."""

from __future__ import annotations

import json

from .atomic import atomic_write

FORMAT_VERSION = 1


def result_to_dict(result) -> dict:
    """Plain-JSON view of a :class:`pointslice.SliceResult`."""
    import numpy as np  # here, not at import: the CLI's --help imports this module's package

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
                        "knots": np.asarray(c.knots, float).tolist(),
                        "control_points": np.asarray(c.control_points, float).tolist(),
                        "max_error": float(c.max_error),
                        "samples": int(c.n_samples),
                    }
                    for c, role in zip(layer.contours, layer.roles or roles(layer, p.epsilon / 20))
                ],
            }
            for layer in result.layers
        ],
    }


def write_layers_json(result, path):
    """Write ``layers.json`` atomically; returns the path."""
    # dumps, not dump: only the one-shot encoder is the C one (dump is 5x slower here)
    text = json.dumps(result_to_dict(result), separators=(",", ":"))
    with atomic_write(path) as fh:
        fh.write(text)
    return path
