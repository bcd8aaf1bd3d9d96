"""Stage 3: layers of cells, curves, boundaries and ordered chains (the paper's 4 to 6)."""

from .boundary import order_curve, remove_corners, trace_outer
from .cells import BLACK, BLUE, GRAY, RED, LayerCells, classify, separate
from .grid import Grid
from .layer import slice_layer
from .output import Layer, LayerDebug, StageTimes

__all__ = [
    "BLACK", "BLUE", "GRAY", "RED", "Grid", "Layer", "LayerCells", "LayerDebug", "StageTimes",
    "classify", "order_curve", "remove_corners", "separate", "slice_layer", "trace_outer",
]
