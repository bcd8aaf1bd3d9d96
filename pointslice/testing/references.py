"""OpenCascade's exact answers for a placed model file, cached on disk between test runs.

An exact plane section of a large unsewn model (hammer.iges) takes seconds per plane; tests
ask the same planes each run. :class:`ExactReference` keeps each answer in a folder, keyed by
the file's bytes, the scale and translation pointslice placed it with, the plane (or the query
points), the discretisation and the OCP version, so that a changed file, placement or OCP
computes it afresh. The answers are OpenCascade's own; only the computing is skipped.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import numpy as np

FORMAT = 1  # bump when what is stored changes


def _ocp_version():
    import OCP

    return getattr(OCP, "__version__", "unknown")


class ExactReference:
    """Exact sections of, and distances to, the source file of a :class:`SliceResult`.

    Parameters
    ----------
    result : SliceResult
        A result sliced from a STEP, IGES or BRep file; its model's scale and translation
        place the file's shape as pointslice placed the model.
    folder : path
        The cache folder (made when first written).
    deflection : float
        Section edges are discretised within this, mm (:func:`exact_section`).
    """

    def __init__(self, result, folder, deflection=0.001):
        self._result = result
        self._shape = None
        self._face_list = None
        self._zranges = None
        self.folder = Path(folder)
        self.deflection = float(deflection)
        model = result.model
        h = hashlib.sha256(Path(model.source).read_bytes())
        placement = np.asarray([model.scale, *np.asarray(model.translate, float)], np.float64)
        h.update(placement.tobytes())
        h.update(f"{FORMAT}|{self.deflection!r}|{_ocp_version()}".encode())
        self.key = h.hexdigest()  # the file, its placement, the discretisation and OCP
        self.computed = 0  # answers OpenCascade computed (not found in the folder)

    @property
    def shape(self):
        """The placed OpenCascade shape (read on first use only)."""
        if self._shape is None:
            from ..evaluation.accuracy import placed_file_shape

            self._shape = placed_file_shape(self._result)
        return self._shape

    def face_zranges(self):
        """(n, 2) float64: the z range of each face's bounding box in the placed shape."""
        if self._zranges is None:
            from ..model.occ_faces import face_zrange

            self._zranges = np.asarray([face_zrange(f) for f in self._faces()], np.float64).reshape(-1, 2)
        return self._zranges

    def _faces(self):
        from OCP.TopAbs import TopAbs_FACE
        from OCP.TopExp import TopExp_Explorer
        from OCP.TopoDS import TopoDS

        if self._face_list is None:
            self._face_list, ex = [], TopExp_Explorer(self.shape, TopAbs_FACE)
            while ex.More():
                self._face_list.append(TopoDS.Face(ex.Current()))
                ex.Next()
        return self._face_list

    def _faces_reaching(self, lo, hi):
        """A compound of the faces whose bounding box (OCC's, enlarged by its tolerances)
        reaches the z range [lo, hi]; a face without a box is always kept."""
        from OCP.BRep import BRep_Builder
        from OCP.TopoDS import TopoDS_Compound

        z = self.face_zranges()
        keep = ~((z[:, 1] < lo) | (z[:, 0] > hi))  # NaN compares False: kept
        builder, compound = BRep_Builder(), TopoDS_Compound()
        builder.MakeCompound(compound)
        for face, k in zip(self._faces(), keep):
            if k:
                builder.Add(compound, face)
        return compound

    def _path(self, kind, data):
        digest = hashlib.sha256(self.key.encode() + kind.encode() + data).hexdigest()
        return self.folder / f"{kind}-{digest[:32]}.npz"

    def _store(self, path, arrays):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    @staticmethod
    def _load(path):
        try:
            with np.load(path) as data:
                return {k: data[k] for k in data.files}
        except (OSError, ValueError):  # absent, or a torn file from an interrupted run
            return None

    def section(self, z):
        """The exact section polylines at ``z`` (:func:`~pointslice.evaluation.exact.exact_section`)."""
        path = self._path("section", np.float64(z).tobytes())
        data = self._load(path)
        if data is None:
            from ..evaluation.exact import exact_section

            lines = exact_section(self.shape, z, self.deflection)
            self.computed += 1
            self._store(path, {f"line{i}": line for i, line in enumerate(lines)})
            return lines
        return [data[f"line{i}"] for i in range(len(data))]

    def distance(self, points):
        """(k,) float64: 3-D distance of each point to the shape's faces
        (:func:`~pointslice.evaluation.exact.distance_to_shape`)."""
        points = np.ascontiguousarray(points, np.float64)
        path = self._path("distance", points.tobytes())
        data = self._load(path)
        if data is None:
            from ..evaluation.exact import distance_to_shape

            d = distance_to_shape(points, self.shape)
            self.computed += 1
            self._store(path, {"d": d})
            return d
        return data["d"]

    def distance_within(self, points, tol):
        """(k,) float64: as :meth:`distance` where that is below ``tol``, and some distance at
        least ``tol`` elsewhere: only the faces whose box reaches within ``tol`` of the points'
        z range are measured, since a face nearer than ``tol`` to a point has a box that does.
        ``distance_within(p, tol) < tol`` is therefore exactly ``distance(p) < tol``.
        """
        points = np.ascontiguousarray(points, np.float64)
        path = self._path("within", np.float64(tol).tobytes() + points.tobytes())
        data = self._load(path)
        if data is None:
            from ..evaluation.exact import distance_to_shape

            lo, hi = (points[:, 2].min(), points[:, 2].max()) if len(points) else (0.0, 0.0)
            d = distance_to_shape(points, self._faces_reaching(lo - tol, hi + tol)) if len(points) else np.zeros(0)
            self.computed += 1
            self._store(path, {"d": d})
            return d
        return data["d"]


def chosen_layers(layers, zranges, per_run=3):
    """The layers worth an exact comparison: between two heights where a face's bounding box
    starts or ends, the plane crosses the same faces, so of each run of consecutive layers that
    cross the same set of faces the first, the middle and the last (``per_run``, evenly spread)
    stand for the rest. The choice comes from the model's faces, never from the layers' contours.
    """
    z0, z1 = zranges[:, 0], zranges[:, 1]
    keys = [tuple(np.flatnonzero((z0 <= layer.z) & (layer.z <= z1))) for layer in layers]
    chosen, start = [], 0
    for i in range(1, len(layers) + 1):
        if i == len(layers) or keys[i] != keys[start]:
            run = np.arange(start, i)
            pick = run if len(run) <= per_run else run[np.linspace(0, len(run) - 1, per_run).round().astype(int)]
            chosen.extend(layers[j] for j in pick)
            start = i
    return chosen
