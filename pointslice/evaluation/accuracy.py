"""Accuracy of sliced contours: the paper's Section 8 statistic, and a two-sided exact check.

(a) The paper's statistic, one way: every fitted curve is sampled every 4 eps and each sample is
    projected onto the model's surfaces (Gauss-Newton on the NURBS, started from the nearest
    point of a parameter grid); per slice the minimum, maximum and mean distance; over the
    slices the averages of those and their standard deviations.
(b) Two ways, against OpenCascade's exact section of the same model by each plane: distance
    from contour points to the section and from section points to the contours, in the plane.
    Section points more than eps / 10 inside the layer's material are left out of the second:
    they are interior walls (a spout passing into a body, faces inside faces) that no print
    has and that the outline of the union rightly omits.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..model.surface import project_points


@dataclass(frozen=True)
class PaperStatistics:
    """The paper's table (mm). ``*_std``: standard deviation over the slices."""

    total_points: int
    points_per_slice: float
    min_error: float
    min_error_std: float
    max_error: float
    max_error_std: float
    mean_error: float
    mean_error_std: float


@dataclass(frozen=True)
class TwoSidedStatistics:
    """Per-layer two-sided distances to the exact section (mm), summarised."""

    layers: int
    max_error: float  # worst layer
    max_error_p99: float  # the 99th percentile of the layers' maxima
    mean_error: float  # mean over layers of the layer mean
    within_half_eps: float  # share of layers whose max is below eps / 2
    within_quarter_eps: float  # share of layers whose max is below eps / 4
    per_layer: tuple  # (z, max, mean) per layer
    section_misses: int = 0  # layers where OCC's section missed part of a face (measured to the faces)


class SurfaceDistance:
    """Distance from points to a model's surfaces, trims ignored (the paper's projection)."""

    def __init__(self, model, spacing=0.5, recheck=None):
        self.surfaces = model.surfaces
        self.recheck = recheck
        nodes, owner, self.trees, self.gaps = [], [], [], []
        for k, s in enumerate(self.surfaces):
            # starting nodes about ``spacing`` apart, so that a large face is not missed
            box = np.ptp(s.control.reshape(-1, 3), axis=0).max()
            su, sv = s.spans()
            nu = int(np.clip(box / spacing / len(su), 8, 200))
            nv = int(np.clip(box / spacing / len(sv), 8, 200))
            u = np.unique(np.concatenate([np.linspace(a, b, nu) for a, b in su]))
            v = np.unique(np.concatenate([np.linspace(a, b, nv) for a, b in sv]))
            grid = s.evaluate_grid(u, v)
            nodes.append(grid.reshape(-1, 3))
            owner.append(np.full(len(u) * len(v), k))
            # the widest node cell's diagonal: every point of the face is within half of it of
            # a node
            steps = [np.linalg.norm(np.diff(grid, axis=a), axis=-1).max(initial=0.0) for a in (0, 1)]
            self.gaps.append(float(np.hypot(*steps)))
        self.tree = cKDTree(np.concatenate(nodes))
        self.owner = np.concatenate(owner)
        self.nodes = nodes

    def _project(self, pts, cand):
        best = np.full(len(pts), np.inf)
        for k in np.unique(self.owner[cand]):
            near = np.nonzero((self.owner[cand] == k).any(axis=1))[0]
            _, _, d = project_points(self.surfaces[k], pts[near])
            best[near] = np.minimum(best[near], d)
        return best

    def __call__(self, points, candidates=3):
        """(m,) float64 distances: Gauss-Newton on the few surfaces nearest each point.

        The surfaces owning the nearest nodes are tried first. Where that leaves a point
        farther than ``recheck``, every surface that could be nearer is tried too: one whose
        nearest node is within the distance found plus half its node spacing (the nearest
        nodes alone can pick a densely sampled small face over a coarsely sampled large one
        beside it: the bottle's thread against its neck).
        """
        pts = np.asarray(points, float)
        _, idx = self.tree.query(pts, k=min(candidates * 8, len(self.owner)))
        best = self._project(pts, np.atleast_2d(idx))
        if self.recheck is None:
            return best
        far = np.nonzero(best > self.recheck)[0]
        if len(far):
            sub = pts[far]
            for k, s in enumerate(self.surfaces):
                dk = cKDTree(self.nodes[k]).query(sub)[0]
                near = np.nonzero(dk - 0.5 * self.gaps[k] <= best[far])[0]
                if len(near):
                    _, _, d = project_points(s, sub[near])
                    best[far[near]] = np.minimum(best[far[near]], d)
        return best


def paper_statistics(result, spacing=None) -> PaperStatistics:
    """The paper's Section 8 numbers for a slice result of a surface model."""
    if not result.model.surfaces:
        raise ValueError("the paper's statistic projects onto NURBS surfaces: this model has none")
    eps = result.params.epsilon
    spacing = spacing or 4 * eps
    dist = SurfaceDistance(result.model, recheck=eps / 10)
    pts = []
    for layer in result.layers:
        if layer.contours:
            xy = np.vstack([c.sample(spacing=spacing) for c in layer.contours])
            pts.append(np.column_stack([xy, np.full(len(xy), layer.z)]))
    counts = np.array([len(p) for p in pts])
    # all layers in one call: each surface's projection is set up once
    d = np.split(dist(np.vstack(pts)), np.cumsum(counts)[:-1])
    mins, maxs, means = (np.array([f(x) for x in d]) for f in (np.min, np.max, np.mean))
    return PaperStatistics(
        total_points=int(sum(counts)),
        points_per_slice=float(np.mean(counts)),
        min_error=float(mins.mean()), min_error_std=float(mins.std()),
        max_error=float(maxs.mean()), max_error_std=float(maxs.std()),
        mean_error=float(means.mean()), mean_error_std=float(means.std()),
    )


def two_sided_statistics(result, shape, layers=None) -> TwoSidedStatistics:
    """Two-sided distances to OpenCascade's exact section, per layer (``layers``: indices)."""
    from .exact import compare_layer, exact_section

    eps = result.params.epsilon
    picked = result.layers if layers is None else [result.layers[i] for i in layers]
    from .exact import distance_to_shape, unexplained

    rows, patched = [], 0
    for layer in picked:
        exact = exact_section(shape, layer.z)
        if not exact and not layer.contours:
            continue
        c = compare_layer(layer, exact, interior=eps / 10)
        to_exact = c.to_exact_max
        mean_exact = c.to_exact_mean
        if layer.contours and to_exact >= eps / 4:
            # BRepAlgoAPI_Section can miss a piece of a face (teapot lid, unsewn hammer): the
            # contour points it leaves unexplained are measured to the faces themselves
            n_far, _ = unexplained(layer, exact, shape, eps / 4, limit=0)
            if n_far:
                curve = np.vstack([c_.sample(spacing=0.005) for c_ in layer.contours])
                d = cKDTree(np.vstack([e for e in exact if len(e)]) if exact else curve[:1]).query(curve)[0]
                far = curve[d >= eps / 4]
                far = far[np.linspace(0, len(far) - 1, min(len(far), 300)).astype(int)]
                face = distance_to_shape(np.column_stack([far, np.full(len(far), layer.z)]), shape)
                near = d[d < eps / 4]
                to_exact = max(float(near.max(initial=0.0)), float(face.max()))
                # the mean too: near points as measured, far ones by their distance to the faces
                mean_exact = (near.sum() + face.mean() * (len(d) - len(near))) / len(d)
                patched += to_exact < c.to_exact_max
        rows.append((layer.z, max(to_exact, c.to_contours_max), 0.5 * (mean_exact + c.to_contours_mean)))
    arr = np.array([(m, a) for _, m, a in rows]).reshape(-1, 2)
    return TwoSidedStatistics(
        layers=len(rows),
        max_error=float(arr[:, 0].max()),
        max_error_p99=float(np.percentile(arr[:, 0], 99)),
        mean_error=float(arr[:, 1].mean()),
        within_half_eps=float((arr[:, 0] < eps / 2).mean()),
        within_quarter_eps=float((arr[:, 0] < eps / 4).mean()),
        per_layer=tuple(rows),
        section_misses=int(patched),
    )


def surfaces_to_shape(model):
    """An OpenCascade compound of the model's (untrimmed) surfaces, for exact sections."""
    from OCP.BRep import BRep_Builder
    from OCP.BRepBuilderAPI import BRepBuilderAPI_MakeFace
    from OCP.collections import Array1_double as TColStd_Array1OfReal
    from OCP.collections import Array1_int as TColStd_Array1OfInteger
    from OCP.collections import Array2_double as TColStd_Array2OfReal
    from OCP.collections import Array2_gp_Pnt as TColgp_Array2OfPnt
    from OCP.Geom import Geom_BSplineSurface
    from OCP.gp import gp_Pnt
    from OCP.TopoDS import TopoDS_Compound

    builder = BRep_Builder()
    comp = TopoDS_Compound()
    builder.MakeCompound(comp)
    for s in model.surfaces:
        nu, nv = s.control.shape[:2]
        poles = TColgp_Array2OfPnt(1, nu, 1, nv)
        weights = TColStd_Array2OfReal(1, nu, 1, nv)
        for i in range(nu):
            for j in range(nv):
                poles.SetValue(i + 1, j + 1, gp_Pnt(*map(float, s.control[i, j])))
                weights.SetValue(i + 1, j + 1, float(s.weights[i, j]))

        def knots(t):
            k, m = np.unique(t, return_counts=True)
            ka = TColStd_Array1OfReal(1, len(k))
            ma = TColStd_Array1OfInteger(1, len(k))
            for i, (a, b) in enumerate(zip(k, m)):
                ka.SetValue(i + 1, float(a))
                ma.SetValue(i + 1, int(b))
            return ka, ma

        ku, mu = knots(s.knots_u)
        kv, mv = knots(s.knots_v)
        geom = Geom_BSplineSurface(poles, weights, ku, kv, mu, mv, s.degree[0], s.degree[1])
        builder.Add(comp, BRepBuilderAPI_MakeFace(geom, 1e-7).Face())
    return comp


def placed_file_shape(result):
    """The source file's OpenCascade shape, moved the way pointslice placed the model."""
    from pathlib import Path

    from OCP.BRepBuilderAPI import BRepBuilderAPI_Transform
    from OCP.gp import gp_Trsf, gp_Vec

    from ..model.occ import read_shape

    shape = read_shape(Path(result.model.source))
    if result.model.scale != 1.0:
        t = gp_Trsf()
        t.SetScaleFactor(result.model.scale)
        shape = BRepBuilderAPI_Transform(shape, t, True).Shape()
    t = gp_Trsf()
    t.SetTranslation(gp_Vec(*map(float, result.model.translate)))
    return BRepBuilderAPI_Transform(shape, t, True).Shape()


def report(result, paper: PaperStatistics | None, exact: TwoSidedStatistics | None) -> dict:
    eps = result.params.epsilon
    out = {"model": result.model.source, "layer_height": result.params.layer_height, "epsilon": eps,
           "refine": result.params.refine.value,
           "control_points": sum(c.n_control for layer in result.layers for c in layer.contours),
           "boundary_samples": sum(c.n_samples for layer in result.layers for c in layer.contours)}
    if paper is not None:
        out["paper"] = asdict(paper)
    if exact is not None:
        d = asdict(exact)
        d["per_layer"] = [{"z": z, "max": m, "mean": a} for z, m, a in exact.per_layer]
        out["two_sided"] = d
    return json.loads(json.dumps(out))


def format_table(rep: dict) -> str:
    eps = rep["epsilon"]
    lines = [f"{rep['model']}: lambda {rep['layer_height']} mm, eps {eps} mm, refine {rep['refine']}, "
             f"{rep['control_points']:,} control points for {rep['boundary_samples']:,} boundary samples"]
    if "paper" in rep:
        p = rep["paper"]
        lines += [
            "  the paper's statistic (curve samples projected onto the surfaces):",
            f"    total sampling points         {p['total_points']:,}",
            f"    average sampling points/slice {p['points_per_slice']:,.0f}",
        ]
        for key, label in (("min_error", "minimum"), ("max_error", "maximum"), ("mean_error", "overall")):
            v, sd = p[key], p[key + "_std"]
            lines.append(f"    average {label:<8} error        {v:.6f} +- {sd:.6f} mm  ({v / eps:.3f} +- {sd / eps:.3f} eps)")
    if "two_sided" in rep:
        t = rep["two_sided"]
        lines += [
            f"  two-sided, against OpenCascade's exact section ({t['layers']} layers):",
            f"    worst layer max   {t['max_error']:.6f} mm  ({t['max_error'] / eps:.3f} eps)",
            f"    99th pct of max   {t['max_error_p99']:.6f} mm  ({t['max_error_p99'] / eps:.3f} eps)",
            f"    mean              {t['mean_error']:.6f} mm  ({t['mean_error'] / eps:.3f} eps)",
            f"    layers with max < eps/2: {100 * t['within_half_eps']:.1f}%, < eps/4: {100 * t['within_quarter_eps']:.1f}%",
            f"    layers where OCC's section missed part of a face (contour measured to the faces): {t['section_misses']}",
        ]
    return "\n".join(lines)
