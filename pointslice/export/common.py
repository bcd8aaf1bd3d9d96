"""What every exporter shares: the options, the rings of a layer as polylines, value checks."""

from __future__ import annotations

import contextlib
import contextvars
import weakref
from dataclasses import dataclass

from ..errors import ParameterError
from ..tol import polyline_tolerance
from .profiles import Profile
from .regions import flat_rings


@dataclass(frozen=True)
class ExportOptions:
    """What the exporters need besides the slices.

    Attributes
    ----------
    profile : Profile
    per_layer_svg : bool
        Also one SVG per layer.
    center_on_bed : bool
        G-code: move the part to the profile's bed centre (False keeps the model's x, y).
    """

    profile: Profile
    per_layer_svg: bool = False
    center_on_bed: bool = True


#: layer -> {tolerance: rings}: the nesting and sampling of a layer is done once for every
#: exporter that needs its polylines (CLI, binary CLI, SVG, PNG, SL1), not once each.
_RINGS = weakref.WeakKeyDictionary()


def rings(result, layer):
    """The layer's rings within eps / 20 of the curves both ways, their corners among the
    points (:func:`.regions.flat_polyline`), for the formats that have no splines.

    Flattened rather than sampled evenly: the points follow the bends (on the teapot a
    tenth of the 0.05 mm spacing's points, made 3x faster), and the bound holds at acute
    corners and tight bends, where evenly spaced samples cut a chord across."""
    tol = polyline_tolerance(result.params.epsilon)
    try:
        per_layer = _RINGS.setdefault(layer, {})
    except TypeError:  # a layer that cannot be weakly referenced: no cache
        return flat_rings(layer, tol)
    if tol not in per_layer:
        per_layer[tol] = flat_rings(layer, tol)
    return per_layer[tol]


#: The export driver's report for the format being written: (layers done, layers).
_LAYER_PROGRESS = contextvars.ContextVar("pointslice_layer_progress", default=None)


@contextlib.contextmanager
def layer_progress(report):
    """While inside, :func:`layers_done` calls ``report(k, n)`` (None: nobody listens)."""
    token = _LAYER_PROGRESS.set(report)
    try:
        yield
    finally:
        _LAYER_PROGRESS.reset(token)


def layers_done(k, n):
    """Tell the export driver that ``k`` of the ``n`` layers of the format in hand are
    written (its bar then moves within a long format); at most about 50 reports a format."""
    report = _LAYER_PROGRESS.get()
    if report is not None and n > 0 and (k == n or k % max(n // 50, 1) == 0):
        report(k, n)


def each_layer(items):
    """``items`` (one per layer), reporting :func:`layers_done` as each is taken."""
    items = list(items)
    for k, item in enumerate(items):
        yield item
        layers_done(k + 1, len(items))


def check_positive(name, v):
    if not (v > 0):
        raise ParameterError(f"{name} must be positive, got {v}")


def layer_span(result):
    """(thickest layer, mm; whether the layers vary) of a result: its layer plan's where it has
    one (adaptive or snapped layers), else its one layer height."""
    plan = getattr(result, "layer_plan", None)
    if plan is None:
        return result.params.layer_height, False
    return float(plan.thickness.max(initial=0)), bool(plan.variable)
