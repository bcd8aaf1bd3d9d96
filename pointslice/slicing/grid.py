"""The model's eps grid, shared by the layer driver and what reads its cells."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grid:
    """The model's eps grid: cell (ix, iy) covers [x0 + ix eps, x0 + (ix + 1) eps) x ...

    Attributes
    ----------
    x0, y0 : float
        Origin, mm (two cells outside the model's bounding box).
    eps : float
    width : int
        Cells per row including the margin (keys are iy * width + ix).
    """

    x0: float
    y0: float
    eps: float
    width: int

    @classmethod
    def around(cls, bbox, eps):
        x0 = float(bbox[0][0]) - 2 * eps
        y0 = float(bbox[0][1]) - 2 * eps
        width = int(np.ceil((bbox[1][0] - x0) / eps)) + 3
        return cls(x0, y0, float(eps), width)

    def to_mm(self, xy):
        return np.column_stack([self.x0 + xy[:, 0] * self.eps, self.y0 + xy[:, 1] * self.eps])


__all__ = ["Grid"]
