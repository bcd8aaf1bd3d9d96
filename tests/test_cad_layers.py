"""Issue 13's worst layers of the shared models, against OpenCascade's exact union section.

Each test slices only the planes it names (``slice_planes(heights=...)``) at lambda 0.1 mm,
eps 0.05 mm, the settings of ``benchmarks/models.py``, and checks the bounds issue 13 asks for:
region distance <= eps / 2 and curve distance <= eps, every contour closed on a closed solid.
"""


import numpy as np
import pytest

pytest.importorskip("OCP", reason="needs the cad extra: pip install 'pointslice[cad]'")
shapely = pytest.importorskip("shapely", reason="needs shapely (the cad extra)")

from pointslice.evaluation.accuracy import exact_statistics, placed_file_shape  # noqa: E402
from pointslice.evaluation.planes import slice_planes  # noqa: E402
from pointslice.evaluation.reference import ExactSections, Piece, build_reference, chain_pieces  # noqa: E402
from pointslice.params import SliceParams  # noqa: E402

EPS = 0.05


def checked(shared_model, name, scale, heights):
    """(result, ExactStatistics) of the planes nearest ``heights`` of shared model ``name``."""
    res = slice_planes(str(shared_model(name)), SliceParams(0.1, EPS, jobs=1), scale=scale, heights=heights)
    return res, exact_statistics(res, placed_file_shape(res))


def assert_within_bounds(stats, n):
    """Each of the ``n`` checked layers closed and within issue 13's bounds (region eps / 2, curve eps)."""
    assert len(stats.layers) == n and not stats.incomplete
    for row in stats.layers:
        assert row.open_contours == 0
        assert row.region <= EPS / 2, row
        assert row.curve <= EPS, row


def test_screw_cap_tips_and_slot_corner(shared_model):
    # z 42.25, the top layer: the cap's 34-degree tips where its dome meets the slot's walls
    # (they were cut 0.16 mm short: the dropped run at a tip wrapped around the chain's start,
    # and the sides' lines cross past the tip); z 40.45: the slot's corner, which an earlier
    # fix of the tips moved 1.4 eps
    res, stats = checked(shared_model, "screw.step", 1.0, [42.25, 40.45])
    assert_within_bounds(stats, 2)


def test_within_tolerance_joins_a_solid_chain_across_its_edges_tolerance():
    # a square cut in two pieces whose ends lie 0.03 mm apart at one corner
    a = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    b = np.array([[1.0, 1.0], [0.0, 1.0], [0.0, 0.03]])
    pieces = [Piece(a, 2.0, 2.0, 0), Piece(b, 2.0, 2.0, 0)]
    tight = build_reference(0.0, pieces, 0.025, tolerance=lambda p: 0.0)
    assert tight.loops == 0 and tight.solid_open == 1
    loose = build_reference(0.0, pieces, 0.025, tolerance=lambda p: 0.004 if np.linalg.norm(p) < 0.1 else 0.0)
    assert loose.loops == 1 and loose.solid_open == 0
    assert abs(loose.region.area - 1.0) < 1e-6  # closed along x = 0 by the chord


def test_spring_reference_closes_within_its_edges_tolerance(shared_model):
    # spring.igs: OpenCascade's face sections end 0.025-0.028 mm apart where they cross the
    # sweep's seam (its edges' tolerance reaches 0.08 mm); the reference closes them there and
    # keeps the same section as a layer where they meet within eps / 2
    res = slice_planes(str(shared_model("spring.igs")), SliceParams(0.1, EPS, jobs=1), heights=[0.05])
    sections = ExactSections(placed_file_shape(res))
    plain = sections.reference(30.5, EPS / 2)
    assert plain.solid_open == 0
    for z in (24.15, 37.15, 50.15):
        ref = sections.reference(z, EPS / 2)
        assert ref.solid_open == 0 and ref.loops == plain.loops
        assert abs(ref.region.area - plain.region.area) < 1e-3 * plain.region.area


def test_within_tolerance_joins_two_ends_on_one_tolerant_edge():
    # spring.igs's seam at the ground ends: the two faces' sections end 0.18 to 0.2 mm apart in
    # the plane, more than the join plus both ends' tolerance (0.025 + 2 x 0.079), each end
    # within the seam's tolerance in 3D (the seam rises slowly through the plane)
    a = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    b = np.array([[1.0, 1.0], [0.0, 1.0], [0.0, 0.2]])
    pieces = [Piece(a, 2.0, 2.0, 0), Piece(b, 2.0, 2.0, 0)]

    def tolerance(p):
        return 0.079 if np.linalg.norm(p - [0.0, 0.1]) < 0.11 else 0.0

    apart = build_reference(0.0, pieces, 0.025, tolerance=tolerance, edges=lambda p: {})
    assert apart.loops == 0 and apart.solid_open == 1
    seam = build_reference(0.0, pieces, 0.025, tolerance=tolerance,
                           edges=lambda p: {7: 0.079} if tolerance(p) else {})
    assert seam.loops == 1 and seam.solid_open == 0
    assert abs(seam.region.area - 1.0) < 1e-6


def _tolerant_cone(tolerance):
    """A cone frustum (radius 10 at z 0, 5 at z 5: 45 degrees), its base circle's edge and
    vertex given ``tolerance`` (mm), as a file's edges carry them."""
    from OCP.BRep import BRep_Builder, BRep_Tool
    from OCP.BRepAdaptor import BRepAdaptor_Curve
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeCone
    from OCP.TopAbs import TopAbs_EDGE, TopAbs_VERTEX
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    cone = BRepPrimAPI_MakeCone(10.0, 5.0, 5.0).Shape()
    builder = BRep_Builder()
    ex = TopExp_Explorer(cone, TopAbs_EDGE)
    while ex.More():
        edge = TopoDS.Edge(ex.Current())
        ex.Next()
        curve = BRepAdaptor_Curve(edge)
        if all(abs(curve.Value(t).Z()) < 1e-9 for t in np.linspace(curve.FirstParameter(), curve.LastParameter(), 5)):
            builder.UpdateEdge(edge, tolerance)
    ex = TopExp_Explorer(cone, TopAbs_VERTEX)
    while ex.More():
        vertex = TopoDS.Vertex(ex.Current())
        ex.Next()
        if abs(BRep_Tool.Pnt_s(vertex).Z()) < 1e-9:
            builder.UpdateVertex(vertex, tolerance)
    return cone


def test_edge_within_its_tolerance_of_the_plane_is_no_section():
    # spring.igs's ground ends: the flat end face lies 0.032 mm under the plane z 0.05, its
    # edges carry 0.074 mm, and OpenCascade's section gave those edges back (at the face's own
    # height) as the section of the end face and of the coil beside it: the reference stayed
    # 5 mm open. Here a cone's base circle (radius 10) with 0.08 mm, under the plane z 0.05,
    # where the exact section is the circle of radius 9.95 (old code: a second loop of radius
    # 10 on top of it, and the region between the two, area 0)
    sections = ExactSections(_tolerant_cone(0.08))
    ref = sections.reference(0.05, EPS / 2)
    assert ref.loops == 1 and ref.solid_open == 0
    assert abs(ref.region.area - np.pi * 9.95**2) < 1e-4 * np.pi * 9.95**2
    (ring,) = ref.outline
    assert np.abs(np.linalg.norm(ring, axis=1) - 9.95).max() < 1e-3


def test_sampled_section_chords_lie_on_the_section():
    # spring.igs face 5 at z 0.05: the sampled section's vertices lie on the face, but its
    # parameter grid steps 2.7 mm along the coil, and the chords cut 0.05 mm inside the wall
    # (1.2 eps: pointslice's layer looked that far outside). A sphere of radius 100 cut at
    # z 60, the circle of radius 80: its grid's chords are 1.7 mm, 0.0044 mm inside (old code)
    from OCP.BRepPrimAPI import BRepPrimAPI_MakeSphere
    from OCP.TopAbs import TopAbs_FACE
    from OCP.TopExp import TopExp_Explorer
    from OCP.TopoDS import TopoDS

    from pointslice.evaluation.reference import sampled_section

    face = TopoDS.Face(TopExp_Explorer(BRepPrimAPI_MakeSphere(100.0).Shape(), TopAbs_FACE).Current())
    deflection = 5e-4
    pieces = sampled_section(face, 60.0, -1, deflection)
    assert pieces
    for p in pieces:
        middles = 0.5 * (p.points[1:] + p.points[:-1])
        assert np.abs(np.linalg.norm(p.points, axis=1) - 80.0).max() < 1e-6
        assert (80.0 - np.linalg.norm(middles, axis=1)).max() <= deflection


def test_bridge_never_closes_a_face_on_itself():
    # faces in no solid: open ends are bridged by a chord that stays on the model, but not
    # two ends of one face's own section (the chord would run along its free edge)
    from pointslice.evaluation.reference import Chain, bridge_chains

    arc = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]])
    same = Chain(arc, False, 1.0, 1.0, -1, 2.0, (3, 3))
    assert not any(c.closed for c in bridge_chains([same], 10.0, lambda a, b: True))
    two = [Chain(arc[:2], False, 1.0, 1.0, -1, 1.1, (3, 3)), Chain(arc[1:][::-1] + [0.0, 0.001], False, 1.0, 1.0, -1, 1.1, (4, 4))]
    joined = bridge_chains(two, 10.0, lambda a, b: True)
    assert len(joined) == 1 and joined[0].closed


def test_lens_apex_is_an_open_curve_like_the_sheet(shared_model):
    # sunglasses_lens.igs z 19.95: the plane cuts the sheet near its apex in an arc whose ends
    # lie on the sheet's trimmed edge; the reference had closed it along that edge (a region
    # where the sheet encloses nothing); now it is the arc, and the candidate's open curve
    # follows it
    res, stats = checked(shared_model, "sunglasses_lens.igs", 1.0, [19.95])
    (row,) = stats.layers
    assert row.reference_loops == 0 and row.reference_open == 1
    assert row.curve <= EPS, row
    assert row.region == 0.0


def test_bearing_bottom_reference_is_not_closed_along_free_edges(shared_model):
    # bearing.iges x1000 z 0.05 (faces not sewn): the faces' sections end on their own trims
    # around six triangular holes; chords from each face back to itself had closed three of
    # them into loops (curve distance 802 eps, the reference's, not the slice's)
    res, stats = checked(shared_model, "bearing.iges", 1000.0, [0.05])
    (row,) = stats.layers
    assert row.curve <= EPS, row
    assert row.region <= EPS / 2, row


def test_hammer_face_nearly_on_the_plane(shared_model):
    # hammer.iges x0.005 z 192.15: a face 0.8 degrees off the plane crosses it between a RED
    # and a BLUE cell, both BLACK; the chain ran through the one it does not cross, whose
    # height fit found the crossing 0.9 cells away and was refused (region 0.89 eps)
    res, stats = checked(shared_model, "hammer.iges", 0.005, [192.15])
    (row,) = stats.layers
    assert row.open_contours == 0
    assert row.region <= EPS / 2, row
    assert row.curve <= EPS, row


def test_end_misses_counts_ends_off_the_faces_boundary():
    # a face's section ends where the plane crosses its boundary: one end 0.3 mm off is one
    # end and one crossing missed; a loop (ends joined) misses none
    from pointslice.evaluation.reference import _end_misses

    crossings = np.array([[0.0, 0.0], [1.0, 0.0]])
    on = [Piece(np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 0.0]]), 1.0, 1.0, -1)]
    off = [Piece(np.array([[0.0, 0.0], [0.5, 0.5], [1.0, 0.3]]), 1.0, 1.0, -1)]
    loop = [Piece(np.array([[2.0, 0.0], [3.0, 0.0], [3.0, 1.0], [2.0, 0.0]]), 1.0, 1.0, -1)]
    assert _end_misses(on, crossings, EPS / 2) == 0
    assert _end_misses(off, crossings, EPS / 2) == 2
    assert _end_misses(loop, np.zeros((0, 2)), EPS / 2) == 0
    assert _end_misses([], crossings, EPS / 2) == 2


def test_bearing_face_sections_end_on_their_3d_edges(shared_model):
    # bearing.iges x1000 (faces not sewn): some faces' edges carry p-curves up to 2 mm off
    # their 3D curves (faces 2, 39, 43, 65, 181); OpenCascade's section of such a face ends
    # off the face's boundary and the reference's chains stayed open between the faces (z 11.25,
    # 12.05, 14.45: curve 138, 6.1, 33 eps). With each face's section ending where the plane
    # crosses the 3D edges, the neighbours' sections meet it within eps / 2: every chain closes
    # without a chord
    res = slice_planes(str(shared_model("bearing.iges")), SliceParams(0.1, EPS, jobs=1), scale=1000.0, heights=[14.45])
    shape = placed_file_shape(res)
    stats = exact_statistics(res, shape)
    (row,) = stats.layers
    assert row.reference_open == 0 and row.open_contours == 0
    assert row.curve <= EPS, row
    assert row.region <= EPS / 2, row
    sections = ExactSections(shape)
    pieces = sections.pieces(12.05, whole=True, boundary=EPS / 2)
    assert all(c.closed for c in chain_pieces(pieces, EPS / 2))


def test_soapbox_wedge_tips(shared_model):
    # z 15.95 and 15.35: a face 20 degrees off the plane meets the box's wall at 4 degrees in
    # plan, a wedge that tapers to its tip over a band one cell wide (cut as a spike, 17 eps
    # short at z 15.95); beside it, where the wall's top edge dips under the plane, a 2 x 2
    # block of the wall's points below the plane alone put samples on the wall (0.5 eps)
    res, stats = checked(shared_model, "soapbox.stp", 1.0, [15.95, 15.35])
    assert_within_bounds(stats, 2)



def test_soapbox_slot_tip_against_a_wall(shared_model):
    # z 16.05: a slot's end tapers to its tip against a wall standing on a grid line (0.3
    # cells wide six cells from the tip); its two passes lie on two faces, apart, but the
    # stretch enclosed too little area and was cut as a sheet's spike, 0.3 mm short (5.9 eps)
    res, stats = checked(shared_model, "soapbox.stp", 1.0, [16.05])
    assert_within_bounds(stats, 1)
    assert res.layers[0].spikes == 0


def test_soapbox_wall_edge_at_two_degrees(shared_model):
    # z 19.15 and 19.25: a cylinder's (face 84) top edge meets the plane at 2 degrees; its
    # converted p-curve ran 0.012 mm off the edge, so the wall's section ran on 0.3 mm past
    # face 85's (region 0.64 and 0.70 eps)
    res, stats = checked(shared_model, "soapbox.stp", 1.0, [19.15, 19.25])
    assert_within_bounds(stats, 2)


def test_soapbox_notch_in_the_wall(shared_model):
    # z 7.15: a notch 0.07 mm deep (1.4 cells) in the wall at x = -16.5, its riser a plane
    # across the end of a face 13 degrees off the wall's line: no step of two parallel sides,
    # and the fit cut across it (curve and region 0.98 eps). z 7.25: the corner where the
    # notch's end face x = -18.5 (4.6 cells long, two samples) meets the wall was bridged by
    # nothing, the side before it not four samples on a line (1.5 eps); and the fit's corner
    # at its foot took that face's side through the corner above it (1.1 eps)
    res, stats = checked(shared_model, "soapbox.stp", 1.0, [7.15, 7.25])
    assert_within_bounds(stats, 2)
    ref = ExactSections(placed_file_shape(res)).reference(res.layers[1].z, EPS / 2)
    corner = np.array([-18.5, 60.67])
    outline = np.vstack(ref.outline)
    exact = outline[np.argmin(np.linalg.norm(outline - corner, axis=1))]
    assert np.linalg.norm(exact - corner) < 0.01  # the notch's end meets the wall there
    ours = np.vstack([c.sample(spacing=EPS / 20) for c in res.layers[1].contours])
    assert np.linalg.norm(ours - exact, axis=1).min() <= EPS / 2


def test_soapbox_wall_corner_at_18_degrees(shared_model):
    # z 14.15: the wall x = 16.5 meets face 68, 18 degrees off it in plan, at (16.5, 51.69),
    # where face 68's edge dips under the plane. Of two faces side by side, a sample went on
    # the trace farthest out: face 68's, 1.1 cells before the corner, which runs on past the
    # face's edge outside the wall (its points below the plane 1.3 cells off): a bump
    # 0.017 mm out (0.34 eps). Near the corner the curve stays within eps / 4 of the section.
    res, stats = checked(shared_model, "soapbox.stp", 1.0, [14.15])
    assert_within_bounds(stats, 1)
    ref = ExactSections(placed_file_shape(res)).reference(res.layers[0].z, EPS / 2)
    corner = np.array([16.5, 51.6924])
    outline = np.vstack(ref.outline)
    assert np.linalg.norm(outline - corner, axis=1).min() < 0.001  # the section's corner
    ours = np.vstack([c.sample(spacing=EPS / 20) for c in res.layers[0].contours])
    near = ours[np.linalg.norm(ours - corner, axis=1) < 0.1]
    assert len(near)
    exact = shapely.MultiLineString([shapely.LineString(o) for o in ref.outline])
    assert shapely.distance(shapely.points(near), exact).max() <= EPS / 4


def test_bearing_line_into_tight_arc_is_no_crease(shared_model):
    # bearing.iges x1000 z 10.45 near (-5.01, -30.63): face 168's straight trace runs into face
    # 5's, which bends at once (both faces 7 to 9 degrees off the plane); the turn over the
    # window looked like a crease between two faces, and the corner sample moved 0.037 mm out
    # to where the two sides' lines cross (curve 0.73, region 0.67 eps)
    res = slice_planes(str(shared_model("bearing.iges")), SliceParams(0.1, EPS, jobs=1), scale=1000.0, heights=[10.45])
    (row,) = exact_statistics(res, placed_file_shape(res)).layers
    assert row.reference_open == 0 and row.open_contours == 0
    assert row.curve <= EPS, row
    assert row.region <= EPS / 2, row


def test_tangent_junction_against_a_crease():
    # a line running into a circle tangent to it meets it at 0 degrees; the same line into
    # a line turned 30 degrees is a crease
    from pointslice.slicing.corners import _tangent

    spacing, r = 0.05, 0.3
    line = np.column_stack([np.arange(-5, 0) * spacing, np.zeros(5)])
    a = np.arange(1, 6) * spacing / r
    arc = np.column_stack([r * np.sin(a), r * (np.cos(a) - 1)])
    turn = np.radians(30)
    bent = np.column_stack([np.arange(1, 6) * spacing * np.cos(turn), -np.arange(1, 6) * spacing * np.sin(turn)])
    assert _tangent(line, arc)
    assert not _tangent(line, bent)


def test_spring_ground_ends(shared_model):
    # z 0.05 and 72.45, the planes next to the ground flat ends (left out before: the reference
    # stayed 5 mm open). The end faces lie 0.03 and 0.07 mm from the planes and their edges
    # carry 0.074 to 0.079 mm: OpenCascade's section gave those edges back as sections (z 0.05)
    # or stopped at a vertex whose tolerance reaches the plane (z 72.45, 7 to 10 mm short); the
    # seam's two faces' sections end 0.1 to 0.3 mm apart, each within the seam's tolerance
    res, stats = checked(shared_model, "spring.igs", 1.0, [0.05, 72.45])
    assert_within_bounds(stats, 2)


def test_bearing_face_a_degree_off_the_plane(shared_model):
    # bearing.iges x1000 z 31.35 near (13.79, 11.39): face 23, 1 to 2 degrees off the plane,
    # rises to the flat face 35, 0.0013 mm above the plane; the 3 x 3 boxes' planes put the
    # samples 0.34 eps inside, and a false step squared off between them one 0.77 eps inside
    # (curve 0.76, region 0.63 eps)
    res, stats = checked(shared_model, "bearing.iges", 1000.0, [31.35])
    assert_within_bounds(stats, 1)


def test_hammer_claw_tip(shared_model):
    # hammer.iges z 187.35: the claw's tip, two planar faces meeting at 14 degrees; its samples
    # stop where the wedge is 1.2 cells wide, 0.25 mm short of the tip (the far lines' crossing,
    # on the tip, lay just past the 5-sample reach: curve 5.1 eps)
    res, stats = checked(shared_model, "hammer.iges", 0.005, [187.35])
    assert_within_bounds(stats, 1)


def test_screw_slot_corners_below_the_top(shared_model):
    # z 41.75: the slot's corner under the cap's dome; a base knot a fraction of a sample
    # after the corner left a span holding no sample, and the curve swung out 0.03 mm past
    # the corner and back (region 0.74 eps)
    res, stats = checked(shared_model, "screw.step", 1.0, [41.75])
    assert_within_bounds(stats, 1)


def test_bearing_layers_of_the_denser_check(shared_model):
    # bearing.iges x1000, the layers out of issue 13's bounds in the 160-layer check at
    # e0dc02d. The reference was wrong at z 14.65: its outer chain stayed open 6.6 mm and a
    # 26 mm loop near (-27.7, 6.8) closed through a point 0.16 mm off every face (BRepExtrema),
    # a region of 404 mm^2 where the faces (and the slice) enclose 2313 (region 903 eps extra);
    # at z 14.85 an open piece 10 mm long stood 0.76 mm off every face (curve 63 eps, 70 at
    # z 15.05); at z 8.55 near (-39.63, 28.42) its points lay up to 0.024 mm off the faces
    # (region 0.52 eps missed; now 0.0001 mm). The slice was wrong at z 13.85 near
    # (27.20, 16.56), where the reference is on the faces both ways: curve 2.2, region 1.3 eps
    res, stats = checked(shared_model, "bearing.iges", 1000.0, [8.55, 13.85, 14.65, 14.85, 15.05])
    assert_within_bounds(stats, 5)


def test_propeller_hub_reflex_corner(shared_model):
    # z 2.45 and 3.85, propeller.rle at scale 0.1: the hub's reflex corner, where a face's one
    # row of samples at the edge of a sample's 3 x 3 box was fitted as a plane by itself and
    # put the sample 1.3 cells off on a trace it does not have (region 0.52 eps)
    res, stats = checked(shared_model, "propeller.rle", 0.1, [2.45, 3.85])
    assert_within_bounds(stats, 2)


def test_bottle_thread_flank_meets_the_neck(shared_model):
    # occ_bottle.brep: where the thread's flank (a B-spline face, nearly radial in the plane,
    # 0.375 mm long from the neck's cylinder r 7.5 to the crest's r 7.875) meets the neck, the
    # section has a sharp reflex corner (OpenCascade's classifier: material on both sides of
    # it within 0.5 degrees). Its convex corner at the crest, a few samples away, hid it from
    # the corner search (z 51.45), or the sample next to it mixed both faces and the near
    # sides' crossing was refused (z 52.85, 53.25): the fit cut the corner 0.06 mm (curve
    # 1.2 to 1.3 eps, region 0.85 to 0.94 eps extra)
    res, stats = checked(shared_model, "occ_bottle.brep", 1.0, [51.45, 52.85, 53.25])
    assert_within_bounds(stats, 3)


def test_screw_dome_trace_ends_at_the_dome(shared_model):
    # z 41.95: where the slot's wall meets the cap's dome at the slot's tip, the by-surface fit
    # (the box's points on one plane refused) took the dome's own plane, whose trace runs on
    # 0.67 cells past the dome's edge into the tip; the cells near the sample held the dome's
    # edge points, so the cell test let it through (region 0.73 eps extra)
    res, stats = checked(shared_model, "screw.step", 1.0, [41.95])
    assert_within_bounds(stats, 1)


def test_teapot_spout_lip_loop_ends():
    # the built-in teapot at z 49.15 and 49.45: the plane runs just under the crest of the
    # spout's lip, whose section is a thin loop with rounded ends about a cell in radius. The
    # end lay in a corner cell the chain steps past diagonally (the paper's corner removal),
    # and the samples either side cut it short by most of a cell (curve 0.88 and 0.62 eps)
    from pointslice.evaluation.accuracy import surfaces_to_shape

    res = slice_planes("teapot", SliceParams(0.1, EPS, jobs=1), heights=[49.15, 49.45])
    stats = exact_statistics(res, surfaces_to_shape(res.model))
    assert_within_bounds(stats, 2)


def test_teapot_spout_top_tiny_loop_is_closed():
    # the built-in teapot at z 49.55, 57 nm under the spout's highest point (on the seam of
    # patches 18 and 19): the exact section is a loop about 0.02 x 0.16 mm, inside one column
    # of four cells. It came out open (a 0.15 mm gap): its band too short for a sliver's
    # middle line, and the crest a tenth of the height fits' residual above the plane
    from pointslice.evaluation.accuracy import surfaces_to_shape

    res = slice_planes("teapot", SliceParams(0.1, EPS, jobs=1), heights=[49.55])
    stats = exact_statistics(res, surfaces_to_shape(res.model))
    assert_within_bounds(stats, 1)
