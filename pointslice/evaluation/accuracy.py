"""Accuracy of sliced contours: the paper's Section 8 statistic, and a two-sided exact check.

(a) The paper's statistic, one way: every fitted curve is sampled every 4 eps and each sample is
    projected onto the model's surfaces (Gauss-Newton on the NURBS, started from the nearest
    point of a parameter grid); per slice the minimum, maximum and mean distance; over the
    slices the averages of those and their standard deviations.
(b) Against the exact reference of each plane (:mod:`.reference`: OpenCascade's face-by-face
    sections, chained, oriented and united by positive winding, built from the shape alone):
    the curve distance (Hausdorff between the outlines, both ways) and the region distance (the
    largest distance of a point of the regions' symmetric difference to the other region), per
    layer in mm, summarised in units of eps (:mod:`.distances`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass

import numpy as np
import shapely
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
    #: per slice: {"index", "z", "max", "at": [x, y] of the farthest sample}
    per_layer: tuple = ()


@dataclass(frozen=True)
class LayerCheck:
    """One layer against the exact reference (mm).

    ``curve``: Hausdorff distance between the outlines (the larger of ``curve_to_reference``
    and ``curve_to_candidate``); ``region``: the largest distance of a point of the regions'
    symmetric difference to the other region (``region_extra``: candidate material outside the
    reference; ``region_missed``: reference material outside the candidate).
    """

    index: int
    z: float
    curve: float
    curve_to_reference: float
    curve_to_candidate: float
    region: float
    region_extra: float
    region_missed: float
    contours: int
    open_contours: int
    reference_loops: int
    reference_open: int
    reference_incomplete: bool = False  # open chains on a solid's faces: OCC missed a piece
    curve_at: tuple | None = None  # (x, y) where the curve distance is reached, mm


@dataclass(frozen=True)
class Summary:
    """A figure over the checked layers (mm): worst, 99th percentile, mean, and the shares of
    layers within eps and within eps / 2."""

    worst: float
    p99: float
    mean: float
    within_eps: float
    within_half_eps: float

    @classmethod
    def of(cls, values, eps):
        v = np.asarray(values, float)
        if not len(v):
            return cls(0.0, 0.0, 0.0, 1.0, 1.0)
        # a layer with nothing to compare on one side is inf: keep the percentile defined
        big = np.finfo(float).max / 4
        p99 = float(np.percentile(np.minimum(v, big), 99))
        return cls(float(v.max()), p99 if p99 < big / 2 else float("inf"),
            float(v.mean()), float((v <= eps).mean()), float((v <= eps / 2).mean()))


@dataclass(frozen=True)
class ExactStatistics:
    """Per-layer curve and region distances to the exact reference, and their summaries
    (over the layers whose reference is complete: ``incomplete`` lists the others' z)."""

    layers: tuple  # of LayerCheck
    curve: Summary
    region: Summary
    incomplete: tuple = ()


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
    pts, which = [], []
    for layer in result.layers:
        if layer.contours:
            which.append(layer)
            xy = np.vstack([c.sample(spacing=spacing) for c in layer.contours])
            pts.append(np.column_stack([xy, np.full(len(xy), layer.z)]))
    counts = np.array([len(p) for p in pts])
    # all layers in one call: each surface's projection is set up once
    d = np.split(dist(np.vstack(pts)), np.cumsum(counts)[:-1])
    mins, maxs, means = (np.array([f(x) for x in d]) for f in (np.min, np.max, np.mean))
    worst = [p[int(np.argmax(x)), :2] for p, x in zip(pts, d)]
    rows = tuple({"index": int(layer.index), "z": float(layer.z), "max": float(m), "at": [float(v) for v in w]}
                 for layer, m, w in zip(which, maxs, worst))
    return PaperStatistics(
        total_points=int(sum(counts)),
        points_per_slice=float(np.mean(counts)),
        min_error=float(mins.mean()), min_error_std=float(mins.std()),
        max_error=float(maxs.mean()), max_error_std=float(maxs.std()),
        mean_error=float(means.mean()), mean_error_std=float(means.std()),
        per_layer=rows,
    )


def candidate_region(layer, tolerance=1e-4):
    """The layer's regions (shapely), closed contours nested even-odd, made valid."""
    from ..export.regions import layer_polygons
    from .reference import polygons_of

    if not any(c.closed for c in layer.contours):
        return shapely.GeometryCollection()
    return polygons_of(layer_polygons(layer, tolerance))


def check_layer(layer, reference, step) -> LayerCheck:
    """:class:`LayerCheck` of one layer against its :class:`~.reference.Reference`."""
    from .distances import curve_distance_at, region_distance

    lines = [c.sample(spacing=step) for c in layer.contours]
    (to_ref, at_ref), (to_cand, at_cand) = curve_distance_at(lines, reference.outline, step)
    at = at_ref if to_ref >= to_cand else at_cand
    extra, missed = region_distance(candidate_region(layer), reference.region, step)
    return LayerCheck(
        index=int(layer.index), z=float(layer.z), curve=max(to_ref, to_cand), curve_to_reference=to_ref,
        curve_to_candidate=to_cand, region=max(extra, missed), region_extra=extra, region_missed=missed,
        contours=len(layer.contours), open_contours=sum(not c.closed for c in layer.contours),
        reference_loops=reference.loops, reference_open=reference.open_chains,
        reference_incomplete=reference.solid_open > 0,
        curve_at=None if at is None else (float(at[0]), float(at[1])),
    )


def exact_statistics(result, shape, layers=None, step=None, join=None, progress=None, sections=None) -> ExactStatistics:
    """Curve and region distances to the exact reference built from ``shape`` alone.

    Parameters
    ----------
    result : SliceResult
    shape : TopoDS_Shape
        The model as placed (:func:`placed_file_shape` or :func:`surfaces_to_shape`).
    layers : sequence of int, optional
        Positions in ``result.layers`` to check (default all).
    step : float, optional
        Sample spacing on both sides (default eps / 10).
    join : float, optional
        Section ends within this distance are joined into loops (default eps / 2).
    progress : callable(done, total), optional
        Called as each layer is checked.
    sections : object with ``reference(z, join)``, optional
        Where the references come from (default :class:`~.reference.ExactSections` of
        ``shape``; a benchmark passes a cache of them).
    """
    from .reference import ExactSections

    eps = result.params.epsilon
    step = step or eps / 10
    join = join or eps / 2
    sections = sections if sections is not None else ExactSections(shape)
    picked = result.layers if layers is None else [result.layers[i] for i in layers]
    rows = []
    for k, layer in enumerate(picked):
        if progress is not None:
            progress(k, len(picked))
        ref = sections.reference(layer.z, join)
        if not layer.contours and not ref.outline:
            continue
        rows.append(check_layer(layer, ref, step))
    done = [r for r in rows if not r.reference_incomplete]
    return ExactStatistics(tuple(rows), Summary.of([r.curve for r in done], eps), Summary.of([r.region for r in done], eps),
                           tuple(r.z for r in rows if r.reference_incomplete))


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


def report(result, paper: PaperStatistics | None, exact: ExactStatistics | None) -> dict:
    eps = result.params.epsilon
    out = {"model": result.model.source, "layer_height": result.params.layer_height, "epsilon": eps,
           "refine": result.params.refine.value,
           "control_points": sum(c.n_control for layer in result.layers for c in layer.contours),
           "boundary_samples": sum(c.n_samples for layer in result.layers for c in layer.contours)}
    if paper is not None:
        out["paper"] = asdict(paper)
    if exact is not None:
        out["exact"] = {"layers": len(exact.layers), "curve": asdict(exact.curve), "region": asdict(exact.region),
                        "incomplete": list(exact.incomplete), "per_layer": [asdict(r) for r in exact.layers]}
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
    if "exact" in rep:
        t = rep["exact"]
        lines.append(f"  against the exact section's own outline (OpenCascade, face by face; {t['layers']} layers):")
        for key, label in (("curve", "curve distance "), ("region", "region distance")):
            f = t[key]
            cells = ", ".join(f"{name} {f[k]:.6f} mm ({f[k] / eps:.3f} eps)"
                              for k, name in (("worst", "worst"), ("p99", "99th pct"), ("mean", "mean")))
            lines.append(f"    {label}: {cells}; layers within eps {100 * f['within_eps']:.1f}%, "
                         f"within eps/2 {100 * f['within_half_eps']:.1f}%")
        if t["incomplete"]:
            lines.append(f"    left out, OpenCascade's section of a solid not closed: z {', '.join(f'{z:.2f}' for z in t['incomplete'])}")
        worst = sorted(t["per_layer"], key=lambda r: -max(r["curve"], r["region"]))[:3]
        for r in worst:
            lines.append(f"    layer {r['index']} z {r['z']:.3f}: curve {r['curve'] / eps:.3f} eps, "
                         f"region {r['region'] / eps:.3f} eps")
    return "\n".join(lines)
