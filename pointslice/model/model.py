"""The model: surfaces in millimetres plus the map from the source data's coordinates."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import shapely

from ..errors import ModelError
from .surface import Surface
from .trims import trim_region


@dataclass(frozen=True, eq=False)
class Model:
    """What is sliced, in millimetres: B-spline surfaces, triangles, or a point cloud as it is.

    Attributes
    ----------
    surfaces : tuple of Surface
    triangles : (t, 3, 3) float64 or None
        A mesh's triangles (sampled with the same density guarantee as surfaces).
    points : (n, 3) float64 or None
        A scanned point cloud, sliced directly (its density is what it is).
    source : str
        Built-in name or file path.
    scale : float
        Source coordinates are multiplied by ``scale`` ...
    translate : (3,) float64
        ... then shifted by ``translate`` to give these surfaces.
    notes : tuple of str
        Warnings gathered while reading (skipped faces and the like).
    face_issues : tuple of FaceIssue
        Faces of a CAD file skipped or used only approximately (``model.occ_faces``), with
        their z range in source coordinates.
    """

    surfaces: tuple = ()
    source: str = ""
    scale: float = 1.0
    translate: np.ndarray = field(default_factory=lambda: np.zeros(3))
    notes: tuple = ()
    triangles: np.ndarray | None = None
    points: np.ndarray | None = None
    units: str = "mm"
    face_issues: tuple = ()

    def __post_init__(self):
        object.__setattr__(self, "surfaces", tuple(self.surfaces))
        object.__setattr__(self, "translate", np.asarray(self.translate, dtype=np.float64))
        for name in ("triangles", "points"):
            v = getattr(self, name)
            if v is not None:
                v = np.asarray(v, dtype=np.float64)
                object.__setattr__(self, name, v if len(v) else None)
        if not self.surfaces and self.triangles is None and self.points is None:
            raise ModelError(f"{self.source or 'model'}: no surfaces, triangles or points to slice")
        for name in ("triangles", "points"):
            v = getattr(self, name)
            if v is not None and not np.all(np.isfinite(v)):
                raise ModelError(f"{self.source or 'model'}: {name} contain values that are not finite")

    @property
    def kind(self) -> str:
        """"surfaces", "mesh" or "cloud"."""
        if self.surfaces:
            return "surfaces"
        return "mesh" if self.triangles is not None else "cloud"

    def transformed(self, scale=1.0, translate=(0.0, 0.0, 0.0)):
        """Scale about the origin, then translate; the recorded source transform follows."""
        translate = np.asarray(translate, dtype=np.float64)
        surfaces = tuple(s.transformed(scale=scale, translate=translate) for s in self.surfaces)
        tri = None if self.triangles is None else self.triangles * scale + translate
        pts = None if self.points is None else self.points * scale + translate
        return replace(
            self,
            surfaces=surfaces,
            triangles=tri,
            points=pts,
            scale=self.scale * scale,
            translate=self.translate * scale + translate,
        )

    def bbox(self, per_span=9):
        """(2, 3) float64: bounding box from a grid of points on every knot span.

        Good to far below a layer height for placement; the control hull would overstate it.
        """
        lo = np.full(3, np.inf)
        hi = np.full(3, -np.inf)
        for extra in (self.triangles, self.points):
            if extra is not None:
                flat = extra.reshape(-1, 3)
                lo = np.minimum(lo, flat.min(0))
                hi = np.maximum(hi, flat.max(0))
        for s in self.surfaces:
            su, sv = s.spans()
            u = np.unique(np.concatenate([np.linspace(a, b, per_span) for a, b in su]))
            v = np.unique(np.concatenate([np.linspace(a, b, per_span) for a, b in sv]))
            pts = s.evaluate_grid(u, v).reshape(-1, 3)
            if s.trims:
                # only the trimmed part counts: grid points inside the loops, and the loops
                uu, vv = np.meshgrid(u, v, indexing="ij")
                inside = shapely.contains_xy(trim_region(s), uu.ravel(), vv.ravel())
                loops = np.concatenate(s.trims)
                pts = np.vstack([pts[inside], s.evaluate(loops[:, 0], loops[:, 1])])
            lo = np.minimum(lo, pts.min(0))
            hi = np.maximum(hi, pts.max(0))
        return np.stack([lo, hi])

    def on_build_plate(self, center=False):
        """Moved so that its lowest point is at z = 0 (and centred in x, y if asked)."""
        box = self.bbox()
        shift = np.array([0.0, 0.0, -box[0, 2]])
        if center:
            shift[:2] = -(box[0, :2] + box[1, :2]) / 2
        return self.transformed(translate=shift)


__all__ = ["Model", "Surface"]
