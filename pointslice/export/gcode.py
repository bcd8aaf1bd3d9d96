"""FDM G-code that prints: walls, solid skins and infill per layer, with PrusaSlicer's comments.

- The part is moved to the profile's bed centre (``ExportOptions.center_on_bed``; off keeps
  the model's x, y) and stands on the bed (z from 0).
- The first layer is ``first_layer_height`` thick (the slice nearest its middle is printed
  there); the other layers are the slices, each at the top of its slab.
- Travels longer than ``retract_before_travel`` retract and lift (z-hop); paths are visited in
  nearest-neighbour order; speeds, temperatures and the fan follow the profile.
- The walls are offsets of the exact B-spline contours: the contours drawn as polylines
  within 0.15 ``arc_tolerance`` x eps of the curves both ways (each Bezier segment halved
  until its control points bound it near its chord, :func:`.regions.flat_polyline`: sparse
  where straight, dense where curved, the corners among the points, where evenly spaced
  samples would cut the notch between two bodies), offset by shapely (round joins, which is
  the exact offset of the polyline: every wall point lies at the wall's distance from it),
  then covered by G2/G3 arcs and G1 lines within 0.4 ``arc_tolerance`` x eps (:mod:`.arcs`);
  the sum stays within ``arc_tolerance`` x eps (:func:`wall_tolerances`). With ``arcs`` off
  the same offsets are simplified within that fit tolerance to lines, long where straight
  and short where curved. ``benchmarks/arcs.py`` measures the distance of the printed path
  from the exact offset.
- Infill and skins are planned on the region simplified within eps/10 (they need no more).
- Extrusion is relative (M83), with PrusaSlicer's bead cross-section (a rectangle with
  round ends).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely

from ..errors import ParameterError
from .arcs import fit_arcs_many
from .atomic import atomic_write
from .common import check_positive, layer_span, layers_done
from .gcode_writer import Block, Writer, line_rows, piece_rows
from .raster import map_layers
from .regions import flat_rings, layer_polygons
from .text import safe_text
from .toolpath import Kind, infill_lines, order_open, order_paths, perimeters, polygons_only, solid_part

#: Within a layer, a gap shorter than this many infill spacings is bridged by extruding
#: along it (when it stays inside the infill area) instead of travelling.
CONNECT_SPACINGS = 2.0


def placement(bbox, prof, center_on_bed=True):
    """(dx, dy, dz) that moves the part onto the bed: xy centre to the bed centre (or kept),
    lowest point to z = 0."""
    bbox = np.asarray(bbox, float)
    if center_on_bed:
        cx, cy = prof.bed_centre
        dx, dy = cx - (bbox[0, 0] + bbox[1, 0]) / 2, cy - (bbox[0, 1] + bbox[1, 1]) / 2
    else:
        dx = dy = 0.0
    return np.array([dx, dy, -bbox[0, 2]])


def check_build_volume(bbox, prof, center_on_bed=True, layer_height=None):
    """Refuse a part that does not fit the printer, saying by how much (``bbox`` (2, 3): the
    model's box, known before slicing; ``layer_height``: the slicing one, default the
    profile's)."""
    bbox = np.asarray(getattr(bbox, "bbox", bbox), float)
    check_positive("extrusion-width", prof.extrusion_width)
    bv = np.asarray(prof.build_volume, float)
    size = bbox[1] - bbox[0]
    if np.any(size > bv):
        over = np.maximum(size - bv, 0)
        raise ParameterError(
            f"the part ({size[0]:.1f} x {size[1]:.1f} x {size[2]:.1f} mm) exceeds the {safe_text(prof.name)} build volume "
            f"({bv[0]:g} x {bv[1]:g} x {bv[2]:g} mm) by {over[0]:.1f} x {over[1]:.1f} x {over[2]:.1f} mm"
        )
    lo, hi = bbox[:, :2] + placement(bbox, prof, center_on_bed)[:2]
    if np.any(lo < -1e-9) or np.any(hi > bv[:2] + 1e-9):
        raise ParameterError(
            f"the part (x {lo[0]:.1f} to {hi[0]:.1f}, y {lo[1]:.1f} to {hi[1]:.1f} mm) lies outside the "
            f"{safe_text(prof.name)} bed (0 to {bv[0]:g}, 0 to {bv[1]:g} mm): leave out --no-center to centre it"
        )
    thickest = max(layer_height or prof.layer_height, prof.first_layer_height)
    if thickest > prof.extrusion_width:
        raise ParameterError(
            f"profile {safe_text(prof.name)!r}: a layer of {thickest:g} mm is thicker than the "
            f"extrusion width {prof.extrusion_width:g} mm"
        )


def print_layers(result, first_height):
    """Which slice is printed at which nozzle height.

    Returns
    -------
    list of (slice index, z top, thickness)
        The first layer at ``first_height`` (the slice nearest its middle), then every slice
        whose slab top lies at least half a layer above it, at that top.
    """
    lam = result.params.layer_height
    base = float(result.bbox[0, 2])
    n = len(result.layers)
    if n == 0:
        return []
    plan = getattr(result, "layer_plan", None)  # adaptive or snapped layers: their own tops
    tops = (np.arange(n) + 1) * lam if plan is None else plan.top - base  # slab tops, above the bed
    half = lam / 2 if plan is None else plan.thickness / 2
    mids = np.array([layer.z for layer in result.layers]) - base
    out = [(int(np.argmin(np.abs(mids - first_height / 2))), first_height, first_height)]
    prev = first_height
    for k in np.flatnonzero(tops >= first_height + half):
        out.append((int(k), float(tops[k]), float(tops[k] - prev)))
        prev = float(tops[k])
    return out


def bead_area(width, height):
    """Cross-section of a bead, mm^2: PrusaSlicer's rectangle with semicircular ends."""
    return (width - height) * height + np.pi * height**2 / 4 if width > height else np.pi * width**2 / 4


def _speed(prof, kind, first):
    if first:
        return prof.first_layer_speed
    return {Kind.EXTERNAL: prof.external_perimeter_speed, Kind.SOLID: prof.solid_infill_speed,
            Kind.TOP: prof.solid_infill_speed}.get(kind, prof.print_speed)


def wall_tolerances(prof, eps):
    """(polyline, fit) tolerances of the walls, mm, within ``arc_tolerance`` x eps (t): the
    curves drawn within 0.15 t (what sampling within t/20 and thinning within t/10 gave
    before), the arcs fitted within 0.4 t."""
    t = prof.arc_tolerance * eps
    return 0.15 * t, t * 0.4


def _regions(result, plan, shift, tol, wall_tol):
    """Per printed layer: the region drawn within ``wall_tol`` of the curves (for the walls)
    and that simplified within ``tol`` (for the infill), both moved by ``shift``. Layer by
    layer on a thread per core (GEOS and the flattening kernel run without the GIL)."""

    def one(k):
        layer = result.layers[k]
        region = layer_polygons(layer, wall_tol, rings=flat_rings(layer, wall_tol))
        region = shapely.affinity.translate(region, shift[0], shift[1])
        # Douglas-Peucker ring by ring is 10x faster than the topology-preserving variant;
        # that one only where the fast one made rings cross
        fast = shapely.simplify(region, tol, preserve_topology=False)
        fast = fast if shapely.is_valid(fast) else shapely.simplify(region, tol, preserve_topology=True)
        return fast, region

    both = list(map_layers(one, [k for k, _, _ in plan]))
    return [b[0] for b in both], [b[1] for b in both]


def _layer_paths(regions, exact, i, prof, angle):
    """(walls, [(kind, inside, lines)] of the two skins, (inside, lines, spacing) of the
    sparse infill) of printed layer ``i`` (``inside``: :func:`_inside`)."""
    w = prof.extrusion_width
    walls, _ = perimeters(exact[i], w, prof.perimeters, join_style="round", core=False)
    _, core = perimeters(regions[i], w, prof.perimeters, walls=False)
    n = len(regions)
    below = [regions[j] if j >= 0 else None for j in range(i - prof.bottom_solid_layers, i)]
    above = [regions[j] if j < n else None for j in range(i + 1, i + 1 + prof.top_solid_layers)]
    solid = solid_part(core, below + above, w)
    sparse = core.difference(solid) if not solid.is_empty else core
    # the top surface (nothing of the next layer over it) is PrusaSlicer's "Top solid infill"
    top = solid if i + 1 >= n or solid.is_empty else polygons_only(solid.difference(regions[i + 1]))
    inner = polygons_only(solid.difference(top)) if not top.is_empty else solid
    skins = [(Kind.TOP, *_inside(top, infill_lines(top, w, angle))),
             (Kind.SOLID, *_inside(inner, infill_lines(inner, w, angle)))]
    sparse_lines = infill_lines(sparse, w / prof.infill_density, angle) if prof.infill_density > 0 else []
    return walls, skins, (*_inside(sparse, sparse_lines), w / max(prof.infill_density, 1e-9))


def _inside(area, lines):
    """(what a hop between the infill ``lines`` (:func:`.toolpath.infill_lines`) must stay
    in to be extruded: the area grown by 1e-6 mm, None where there are no lines; the lines),
    made on the planning thread; :func:`_infill` prepares it on the writing one."""
    return (area.buffer(1e-6) if len(lines[1]) > 1 else None), lines


def _infill(out, inside, lines, spacing, kind, z, e_per_mm, feed):
    """The :class:`.gcode_writer.Block` of infill lines in nearest-neighbour order (None
    where there are none); short hops that stay ``inside`` (the :func:`_inside` of the
    area) are extruded (connected infill) instead of travelled."""
    pts, off = order_open(*lines, out.pos if out.pos is not None else (0, 0))
    if len(off) < 2:
        return None
    shapely.prepare(inside)  # many hops against one polygon
    # the hops between consecutive paths are known once the order is: tested all at once
    starts, ends = pts[off[:-1]], pts[off[1:] - 1]
    before = np.vstack([out.pos if out.pos is not None else starts[:1], ends[:-1]])
    near = np.hypot(*(starts - before).T) < CONNECT_SPACINGS * spacing
    if out.pos is None or out.z != z:
        near[0] = False
    bridge = np.zeros(len(starts), bool)
    if near.any():
        hops = shapely.linestrings(np.stack([before[near], starts[near]], axis=1))
        bridge[near] = shapely.covers(inside, hops)
    return _extruded(out, pts, off, before[0], bridge, z, e_per_mm, feed, out.template([f";TYPE:{kind}\n".encode()]))


def _extruded(out, pts, off, pos, bridge, z, e_per_mm, feed, lead):
    """The paths ``pts``, ``off`` (a ragged array) extruded one after the other from
    ``pos``, each reached by extruding the hop to it where ``bridge`` says, else by a
    travel, as a :class:`.gcode_writer.Block` (``lead`` before the first)."""
    q = np.vstack([pos, pts])  # the hop to path k ends at row off[k] + 1
    seg = np.hypot(*np.diff(q, axis=0).T)
    travel = ~bridge
    far = seg[off[:-1]] > out.prof.retract_before_travel
    if out.pos is None:
        far[0] = True
    keep = np.ones(len(seg), bool)
    keep[off[:-1][travel]] = False  # a travelled hop is no extrusion
    counts = np.diff(off) - travel
    values = np.zeros((int(keep.sum()), 5))
    values[:, :2], values[:, 4] = q[1:][keep], seg[keep] * e_per_mm
    g1, g1f = out.move_templates(feed)[:2]
    which = np.full(len(values), g1)
    which[(np.cumsum(counts) - counts)[counts > 0]] = g1f  # the feed rate is modal after it
    leads = np.full(len(counts), -1)
    leads[0] = lead
    code = out.codes(z, travel, far)
    out.pos = q[-1]
    return Block(pts[off[:-1]], code, counts, which, values, leads)


def _walls(out, walls, z, first, e_per_mm, fit_tol):
    """The :class:`.gcode_writer.Block` of a layer's wall loops (None where there are none)
    in nearest-neighbour order, each from the vertex nearest the nozzle, as lines and arcs
    within ``fit_tol`` (lines only where the profile has no arcs), a ``;TYPE:`` line where
    the kind changes."""
    p = out.prof
    walls, _ = order_paths(walls, out.pos if out.pos is not None else p.bed_centre)
    if not walls:
        return None
    loops = np.concatenate([q for wall in walls for q in (wall.points, wall.points[:1])])
    off = np.concatenate([[0], np.cumsum([len(wall.points) + 1 for wall in walls])])
    hop = loops[off[:-1]]
    templates = [out.move_templates(_speed(p, wall.kind, first) * 60) for wall in walls]
    if p.arcs:
        pieces, counts = fit_arcs_many(loops, off, fit_tol)
        which, values = piece_rows(loops, off, pieces, counts, e_per_mm, templates)
    else:
        which, values, counts = line_rows(*_simplified(loops, off, fit_tol), e_per_mm, templates)
    kinds = [wall.kind for wall in walls]
    lead = [out.template([f";TYPE:{k}\n".encode()]) if k != was else -1 for was, k in zip([None, *kinds[:-1]], kinds)]
    before = np.vstack([out.pos if out.pos is not None else hop[:1], hop[:-1]])
    far = np.hypot(*(hop - before).T) > p.retract_before_travel
    if out.pos is None:
        far[0] = True
    code = out.codes(z, np.ones(len(walls), bool), far)
    out.pos = hop[-1]  # a loop ends where it began
    return Block(hop, code, counts, which, values, np.array(lead))


def _simplified(loops, off, tol):
    """Closed loops (first point repeated last; a ragged array) each simplified within
    ``tol`` (Douglas-Peucker), its start kept, as a ragged array."""
    lines = shapely.linestrings(loops, indices=np.repeat(np.arange(len(off) - 1), np.diff(off)))
    pts, index = shapely.get_coordinates(shapely.simplify(lines, tol, preserve_topology=False), return_index=True)
    return pts, np.concatenate([[0], np.cumsum(np.bincount(index, minlength=len(off) - 1))])


def gcode_text(result, prof, center_on_bed=True):
    """The G-code of a sliced model, as text (a line feed after each line), and the number
    of moves."""
    w = prof.extrusion_width
    shift = placement(result.bbox, prof, center_on_bed)
    plan = print_layers(result, prof.first_layer_height)
    eps = result.params.epsilon
    wall_tol, fit_tol = wall_tolerances(prof, eps)
    regions, exact = _regions(result, plan, shift, eps / 10, wall_tol)
    fil_area = np.pi * (prof.filament_diameter / 2) ** 2
    out = Writer(prof)
    out.emit(f"; generated by pointslice from {safe_text(result.model.source, ascii_only=True)}",
             f"; profile = {safe_text(prof.name, ascii_only=True)}",
             f"; layer_height = {result.params.layer_height:g}", f"; first_layer_height = {prof.first_layer_height:g}",
             f"; extrusion_width = {w:g}", f"; perimeters = {prof.perimeters}",
             f"; top_solid_layers = {prof.top_solid_layers}", f"; bottom_solid_layers = {prof.bottom_solid_layers}",
             f"; fill_density = {prof.infill_density:.0%}",
             f"; arcs = {int(prof.arcs)}, wall tolerance = {prof.arc_tolerance * eps:g} mm",
             f"; placed at x + {shift[0]:.4f}, y + {shift[1]:.4f}, z + {shift[2]:.4f}",
             "M107",
             f"M140 S{prof.bed_temperature:g}", f"M104 S{prof.nozzle_temperature:g}",
             f"M190 S{prof.bed_temperature:g}", f"M109 S{prof.nozzle_temperature:g}",
             prof.start_gcode.rstrip(),
             "G21 ; millimetres", "G90 ; absolute coordinates", "M83 ; relative extrusion", "G92 E0")
    # the layers' paths planned on a thread per core (no geometry is prepared that two of
    # them share: GEOS builds a prepared geometry's index lazily), written in order
    planned = map_layers(lambda i: _layer_paths(regions, exact, i, prof, 45 if i % 2 == 0 else -45), range(len(plan)))
    for i, ((_, z, height), paths) in enumerate(zip(plan, planned)):
        first = i == 0
        e_per_mm = bead_area(w, height) / fil_area
        out.emit(";LAYER_CHANGE", f";Z:{z:.4f}", f";HEIGHT:{height:.4f}")
        if i == prof.disable_fan_first_layers and prof.fan_speed > 0:
            out.emit(f"M106 S{round(prof.fan_speed * 2.55)}")
        walls, skins, (sparse_inside, sparse_lines, spacing) = paths
        out.emit(f";WIDTH:{w:g}")
        blocks = [_walls(out, walls, z, first, e_per_mm, fit_tol)]
        for kind, inside, lines in skins:
            blocks.append(_infill(out, inside, lines, w, kind, z, e_per_mm, _speed(prof, kind, first) * 60))
        blocks.append(_infill(out, sparse_inside, sparse_lines, spacing, Kind.SPARSE, z, e_per_mm,
                              _speed(prof, Kind.SPARSE, first) * 60))
        out.paths(z, blocks)
        out.flush()
        layers_done(i + 1, len(plan))
    if prof.retract_length > 0:
        out.emit(f"G1 E{-prof.retract_length:.5f} F{prof.retract_speed * 60:.0f}")
    top = plan[-1][1] if plan else 0.0
    out.emit(f"G1 Z{min(top + 5, prof.build_volume[2]):.4f} F{prof.travel_speed * 60:.0f}", "M107",
             prof.end_gcode.rstrip())
    out.flush()
    return "".join(out.chunks), out.moves


def gcode_lines(result, prof, center_on_bed=True):
    """The G-code of a sliced model, as a list of lines, and the number of moves."""
    text, moves = gcode_text(result, prof, center_on_bed)
    return text[:-1].split("\n"), moves


def write_gcode(result, outdir, options):
    prof = options.profile
    check_build_volume(result.bbox, prof, options.center_on_bed, layer_span(result)[0])
    text, _ = gcode_text(result, prof, options.center_on_bed)
    out = Path(outdir) / "layers.gcode"
    with atomic_write(out) as fh:
        fh.write(text)
    return [out]
