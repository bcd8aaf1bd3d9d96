"""The thresholds of the slicing, the fit and the exports, in one place (as trimesh's ``tol``).

Every decision the pipeline takes on a number it did not get from the user is here, with its
unit and the reason for its value. The modules that use a value read it from :data:`tol`
(most keep a module-level alias of the same name, which numba's compiled kernels need).
Changing a value here changes the output; the defaults are those every result so far was
made with.

Units: *cells* are the sides of the layer's grid, eps (the printer's addressability) in mm;
*eps* the same length named from the user's side; *samples* count boundary samples along a
chain; *tolerance* is the fit's hard tolerance (eps); degrees are degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass(frozen=True)
class RefineTol:
    """Sub-cell sample placement from the points (:mod:`pointslice.slicing.refine`)."""

    #: points: a 3 x 3 box with fewer gives a plane no better than the cell centre
    min_points: int = 6
    #: |n_xy| of the fitted plane's unit normal: below, the plane is nearly parallel to the
    #: slicing plane and its trace moves far for a tiny tilt
    min_slope: float = 0.02
    #: smallest over middle eigenvalue of the points' covariance: above, the points are not on
    #: one plane (a crease or two walls run through the box)
    max_flatness: float = 0.05
    #: cells: a trace farther than this from the cell centre is another surface's
    max_shift: float = 1.5
    #: middle eigenvalue of one surface's points' covariance over its trace: below, they lie
    #: within about a tenth of a cell (rms) of one line (a face's single row of samples at the
    #: edge of a 3 x 3 box), which fixes no plane, so no trace (propeller.rle x0.1 z 2.45: such
    #: a row, 0.0046, put a sample of the hub's reflex corner 1.3 cells off)
    min_plane_spread: float = 0.01
    #: cells: a by-surface trace needs its surface's points above and below the plane within
    #: this of the sample (in the plane); beyond a face's edge its plane's trace runs on, the
    #: face not (screw.step z 41.95: the dome's trace 0.67 cells past its edge into the slot's
    #: tip, its nearest points above 0.91 cells off; on faces crossing the plane, at most 0.68
    #: in the 40-layer checks of the screw, the bottle, the propeller and 20 of the teapot)
    max_trace_gap: float = 0.8
    #: surfaces per 3 x 3 box the by-surface fit looks at (a budget: more are ignored)
    max_surfaces: int = 8
    #: 1 / cells: above this curvature the chain's own estimate is too rough to correct by
    max_bend_curvature: float = 1 / 1.5
    #: cells: the bend correction (curvature x spread / 2) is clipped to this
    max_bend: float = 0.25
    #: cells, rms of the points off a fitted height field: above, the field is not trusted
    max_height_residual: float = 0.03
    #: |n_xy| of the 3 x 3 box's fitted plane below which the height field places the sample,
    #: where it fits: a plane's height bias on a curved surface (curvature x variance / 2, a
    #: thousandth of a cell) moves its trace by that over the slope (bearing.iges x1000
    #: z 31.35, a face 1 to 2 degrees off the plane: 0.34 cells)
    height_slope: float = 0.1
    #: cells: a corner cell the chain steps past diagonally gets a sample of its own where its
    #: height-field crossing lies farther than this off the step's chord (teapot z 49.15, the
    #: spout lip's rounded loop end, a cell in radius, lay in such a cell: cut 0.9 eps short)
    tip_gap: float = 0.25
    #: degrees: the turn of the samples across such a step (before it to after it) above which
    #: its corner cell is looked at (a loop's end turns back: 130 to 150 at the lip's)
    tip_turn: float = 90.0
    #: cells per cell: a flatter height field's zero set is not a curve
    min_gradient: float = 1e-3
    #: cells: a height-field crossing must lie in the sample's own cell give or take this (the
    #: cell is BLACK because the surface crosses there)
    cell_margin: float = 0.1
    #: degrees: two surfaces whose traces through a 3 x 3 box are closer than this in direction
    #: run side by side there (a sliver between them), where more is a crease between them
    sliver_angle: float = 20.0
    #: cells: a sliver's tip (its two traces' crossing) lies in its cell give or take this
    tip_margin: float = 0.25
    #: cells: two traces closer than this (1 micrometre at eps 0.05 mm) are one surface's
    sliver_gap: float = 0.02


@dataclass(frozen=True)
class CornersTol:
    """Fillets, steps and creases from the faces (:mod:`pointslice.slicing.corners`)."""

    #: samples before and after a corner whose lines carry its two sides
    side: tuple = (2, 6)
    #: cells: the largest fillet looked for (a larger one has samples of its own)
    max_radius: float = 3.0
    #: cells: below this radius the sharp corner is as good as the arc
    min_radius: float = 0.1
    #: radii tried between min_radius and max_radius: 0.01 cells apart
    fillet_radii: int = 291
    #: cells, rms of the fillet's points off its circle: above, it is not a circle
    max_residual: float = 0.15
    #: cells: only points this close to the plane are moved onto it (the cell's plane of a
    #: curved fillet is only good near its centre)
    near: float = 0.5
    #: cells between samples on a fillet's arc (a quarter cell: well within the fit tolerance)
    arc_step: float = 0.25
    #: cells between the two parallel sides of a step: closer is noise, farther is sampled
    step_offset: tuple = (0.2, 1.5)
    #: degrees between the chords into and out of a sample next to a step
    step_turn: float = 15.0
    #: degrees: a turn this sharp between two different faces is a crease
    crease_angle: float = 20.0
    #: of the sample spacing: samples closer than this to one circle are a tangent join, bending
    crease_bend: float = 0.04


@dataclass(frozen=True)
class LayerTol:
    """The layer driver's repairs (:mod:`pointslice.slicing.layer`)."""

    #: samples: a run of samples whose placement was refused at most this long is dropped (the
    #: fit bridges it); a longer run is kept at the cell centres
    max_dropped_run: int = 8
    #: cells: samples closer than this but far apart along the chain are a fold
    fold_radius: float = 0.3
    #: cells^2 per sample: a folded stretch enclosing less is a zero-width spike
    spike_width: float = 0.25
    #: cells: a folded stretch whose two passes lie apart by more than this (the median over
    #: the stretch) is material thinner than a cell, a wedge tapering to its tip, not a sheet
    spike_apart: float = 0.05
    #: cells: |dz| below this is on the plane
    on_plane: float = 1e-7
    #: of its length: an open curve whose ends are closer than this is a loop with a gap (the
    #: teapot's tube ends inside the body: 0.69 and more; a wall with a face missing: 0.01)
    nearly_closed: float = 0.1


@dataclass(frozen=True)
class BoundaryTol:
    """Tracing the boundary cells (:mod:`pointslice.slicing.boundary`)."""

    #: cells per border cell: a traced border enclosing less area is an open band
    open_area_per_cell: float = 1.0
    #: cells: curves no wider are always closed (too small to tell a band from a ring)
    small_extent: int = 6
    #: cells: a closed chain whose mean width (2 area / perimeter) is below this is flat
    flat_width: float = 0.05


@dataclass(frozen=True)
class GapsTol:
    """Open curves and the gaps between them (:mod:`pointslice.slicing.gaps`)."""

    #: eps: ends no farther apart belong to faces that meet at the printer's resolution
    same_surface: float = 1.0
    #: eps past an open curve's last sample its face is looked for (the chain stops at the last
    #: BLACK cell, up to a cell or so before the face ends)
    end_reach: float = 2.0
    #: eps: points this far from the curve's tangent line are another stretch of the face
    end_lateral: float = 0.5
    #: eps: where a face's points lie all on one side of the plane, those within this height
    #: still say where it ends
    end_dz: float = 0.25


@dataclass(frozen=True)
class BodiesTol:
    """Overlapping bodies sliced apart and united (:mod:`pointslice.slicing.bodies`)."""

    #: eps: bodies whose points come this close share cells or their neighbours
    near: float = 3.0
    #: eps: a ring of the union within this of a body's contour is that contour, kept as fitted
    same_ring: float = 0.25
    #: eps: gaps and notches narrower than twice this where bodies touch are closed
    close: float = 0.5
    #: eps: slivers thinner than twice this sticking out of the union are cut off
    open: float = 0.1
    #: eps: spacing of the samples a refitted ring is fitted to
    spacing: float = 0.5
    #: eps: where two outlines come this close the union runs through a junction, where each
    #: body's corner is a little off and together they leave a notch neither body has
    junction: float = 0.5
    #: eps: a run of samples in a junction at most this long is bridged by the fit; a longer
    #: one is where two outlines run together, and is kept
    bridge: float = 4.0
    #: mitre limit of the closing's offsets: corners down to about 11 degrees stay sharp
    mitre_limit: float = 10.0


@dataclass(frozen=True)
class FlatsTol:
    """Slivers under ridges and over flat faces (:mod:`pointslice.slicing.flats`)."""

    #: of the band's cells that must show two crossings for it to be a sliver
    min_two_crossings: float = 0.8
    #: cells: a closed curve is tried as a sliver where all its cells lie this close to its
    #: longest path ...
    band_half_width: float = 2.5
    #: cells: ... and that path is at least this long
    min_band_length: int = 8
    #: cells^2 per border cell: a band w cells wide encloses about (w - 1) / 2; one enclosing
    #: more is too wide for a sliver
    max_area_per_border_cell: float = 2.0
    #: cells from the line of its neighbours at which an end crossing is askew
    outlier: float = 0.3
    #: strips read first, evenly along the band, before the band is read whole
    probes: int = 12
    #: cells: half-length of the strip across the band in which each cell's points are read
    strip_half: float = 1.0
    #: cells: crossings farther than this from the band's cell centre are another curve's
    reach: float = 1.6
    #: cells: a surface spanning less than this across the band, on both sides of the plane,
    #: stands in it (a wall, crossing where it stands)
    wall_spread: float = 0.25
    #: points of one surface a strip needs for a fit
    min_points: int = 4
    #: cells: crossings closer than this are one (two patches meeting on the same line)
    same_crossing: float = 0.15
    #: cells: spread across the band from which a surface is fitted with curvature
    quad_spread: float = 0.6
    #: cells: how far beyond its outermost point in the strip a surface's crossing may lie
    beyond: float = 0.25
    #: cells, rms residual above which a height-field fit of one surface is not trusted
    max_residual: float = 0.05
    #: cells: points of one surface this close across the band are one column of its profile
    column_gap: float = 0.2
    #: cells: a closed curve shorter than min_band_length is read as a straight band from
    #: this length on
    min_short_band: int = 3


@dataclass(frozen=True)
class FitTol:
    """The B-spline fit (:mod:`pointslice.fitting.bspline`)."""

    #: cells over which the chain is smoothed to measure its turning
    smooth: int = 4
    #: radians of turning per initial knot span (sixteen spans a full turn)
    turn_per_span: float = math.pi / 8
    #: samples: at least one initial knot span per this many
    max_samples_per_span: int = 400
    #: samples before and after a corner candidate between which its turn is measured
    corner_window: int = 4
    #: samples back from an acute corner whose lines place its tip
    long_window: int = 16
    #: samples: an acute wedge's samples stop where it is about this wide (the cells cannot
    #: enter it), width / sin(angle) short of its tip; its far lines may reach that far
    wedge_width: float = 1.5
    #: of the sample spacing, rms of a smooth bend's samples off their circle (a crease of 40
    #: degrees between straight sides is 0.13 off its best circle, 90 degrees 0.31)
    bend_residual: float = 0.1
    #: tolerance^2: loops of a chain's samples enclosing less are defects
    loop_area: float = 1.0
    #: tolerance: self-crossings are checked on points this far apart ...
    check_spacing: float = 0.5
    #: ... and on this many points in every knot span however short (a loop smaller than the
    #: spacing lies in a short span)
    check_per_span: int = 16
    #: mm: points closer are one (a clamped closed curve ends within rounding of its start)
    same_point: float = 1e-9


@dataclass(frozen=True)
class ExportTol:
    """Curves as polylines and regions (:mod:`pointslice.export`)."""

    #: curves are sampled to polylines within eps / this where a format has no splines (a
    #: twentieth of the printer's resolution: invisible in any print)
    polyline_divisor: int = 20
    #: eps: a closed contour whose mean width (2 area / perimeter) is below this is flat (a ring
    #: folded out and back is near 0; a real sliver under a ridge is a few microns wide)
    zero_width: float = 0.02
    #: eps: spacing of the polyline a contour's validity is checked on
    check_spacing: float = 0.1


@dataclass(frozen=True)
class Tolerances:
    """All the thresholds, by stage. Use the shared instance :data:`tol`."""

    refine: RefineTol = field(default_factory=RefineTol)
    corners: CornersTol = field(default_factory=CornersTol)
    layer: LayerTol = field(default_factory=LayerTol)
    boundary: BoundaryTol = field(default_factory=BoundaryTol)
    gaps: GapsTol = field(default_factory=GapsTol)
    bodies: BodiesTol = field(default_factory=BodiesTol)
    flats: FlatsTol = field(default_factory=FlatsTol)
    fit: FitTol = field(default_factory=FitTol)
    export: ExportTol = field(default_factory=ExportTol)


#: The thresholds every module reads.
tol = Tolerances()


def polyline_tolerance(eps):
    """mm: how far a polyline drawn for a curve may stray from it, at ``eps``
    (eps / :attr:`ExportTol.polyline_divisor`)."""
    return eps / tol.export.polyline_divisor
