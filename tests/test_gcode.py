"""G-code that prints, checked by a G-code interpreter written here from the RepRap spec
(G0/G1, G2/G3 in the XY plane with I/J centres, G90/G91, M82/M83, G92), not with the
writer's code."""

import numpy as np
import pytest
import shapely

from pointslice import Model, slice_model
from pointslice.errors import ParameterError
from pointslice.export.formats import ExportOptions, export
from pointslice.export.profiles import Profile
from pointslice.export.regions import layer_polygons
from pointslice.model import revolve

EPS = 0.05
LAM = 0.2
LIN = np.array([0, 0, 1, 1], float)


def wall(r, z0, z1):
    return revolve([[r, z0], [r, z1]], [1, 1], LIN, 1, f"wall r{r}")


def annulus(r0, r1, z):
    return revolve([[r0, z], [r1, z]], [1, 1], LIN, 1, f"flat {r0}-{r1}")


@pytest.fixture(scope="module")
def step():
    """A stepped cylinder: r 10 for z in [0, 2], r 5 for z in [2, 4] (walls and the step's
    flat ring), 20 layers of 0.2 mm."""
    m = Model([wall(10, 0, 2), annulus(10, 5, 2), wall(5, 2, 4)], source="step")
    return slice_model(m, layer_height=LAM, epsilon=EPS, jobs=1)


PROFILE = Profile(layer_height=LAM, first_layer_height=0.3, extrusion_width=0.45, perimeters=2,
                  top_solid_layers=3, bottom_solid_layers=3, infill_density=0.2,
                  retract_length=0.8, retract_lift=0.3, retract_before_travel=2.0)


class Move:
    __slots__ = ("start", "end", "de", "retracted", "kind", "arc")

    def __init__(self, start, end, de, retracted, kind, arc=False):
        self.start, self.end, self.de, self.retracted, self.kind, self.arc = start, end, de, retracted, kind, arc


def run_gcode(text):
    """Interpret G0/G1 moves: returns a list of Move (positions absolute, dE per move)."""
    pos = np.zeros(3)
    e = 0.0
    absolute_xyz, absolute_e = True, True
    retraction = 0.0  # filament pulled back and not yet pushed again
    kind = None
    moves = []
    for raw in text.splitlines():
        if raw.startswith(";TYPE:"):
            kind = raw[6:]
        code = raw.split(";", 1)[0].split()
        if not code:
            continue
        cmd, words = code[0], {w[0]: float(w[1:]) for w in code[1:] if w[0] in "XYZEFIJ"}
        if cmd == "G90":
            absolute_xyz = True
        elif cmd == "G91":
            absolute_xyz = False
        elif cmd == "M82":
            absolute_e = True
        elif cmd == "M83":
            absolute_e = False
        elif cmd == "G92":
            if "E" in words:
                e = words["E"]
            for i, a in enumerate("XYZ"):
                if a in words:
                    pos[i] = words[a]
        elif cmd in ("G0", "G1"):
            new = pos.copy()
            for i, a in enumerate("XYZ"):
                if a in words:
                    new[i] = words[a] if absolute_xyz else pos[i] + words[a]
            de = 0.0
            if "E" in words:
                de = words["E"] - e if absolute_e else words["E"]
                e += de
            moved = np.hypot(*(new[:2] - pos[:2])) > 0
            if not moved and de < 0:
                retraction += -de
            elif not moved and de > 0 and retraction > 0:
                retraction = max(retraction - de, 0.0)
            moves.append(Move(pos.copy(), new.copy(), de, retraction > 1e-9, kind))
            pos = new
        elif cmd in ("G2", "G3"):
            # an arc (XY plane, I J relative to the start): followed as chords of at most
            # 0.05 mm, each with its share of E, so the checks below see the arc's path
            end = pos.copy()
            for i, a in enumerate("XYZ"):
                if a in words:
                    end[i] = words[a] if absolute_xyz else pos[i] + words[a]
            c = pos[:2] + [words.get("I", 0.0), words.get("J", 0.0)]
            r = np.hypot(*(pos[:2] - c))
            a0 = np.arctan2(*(pos[:2] - c)[::-1])
            turn = np.mod(np.arctan2(*(end[:2] - c)[::-1]) - a0, 2 * np.pi)
            if cmd == "G2":
                turn -= 2 * np.pi
            de = words.get("E", 0.0) - (e if absolute_e else 0.0)
            e += de
            n = max(int(np.ceil(abs(turn) * r / 0.05)), 1)
            t = np.linspace(0, 1, n + 1)
            pts = c + r * np.column_stack([np.cos(a0 + turn * t), np.sin(a0 + turn * t)])
            pts[-1] = end[:2]
            for k in range(n):
                moves.append(Move(np.r_[pts[k], pos[2]], np.r_[pts[k + 1], end[2]], de / n, retraction > 1e-9,
                                  kind, True))
            pos = end
    return moves


@pytest.fixture(scope="module")
def printed(step, tmp_path_factory):
    out = tmp_path_factory.mktemp("gcode")
    (path,) = export(step, out, ["gcode"], ExportOptions(PROFILE))["gcode"]
    return run_gcode(path.read_text())


def extrusions(moves):
    return [m for m in moves if m.de > 0 and np.hypot(*(m.end[:2] - m.start[:2])) > 0]


def test_extrusions_inside_the_bed_and_the_layer(step, printed):
    ext = extrusions(printed)
    assert len(ext) > 100
    xy = np.array([m.end[:2] for m in ext] + [m.start[:2] for m in ext])
    bv = PROFILE.build_volume
    assert (xy >= 0).all() and (xy[:, 0] <= bv[0]).all() and (xy[:, 1] <= bv[1]).all()
    # the part's box centre goes to the bed centre: the shift is known without the writer
    b = step.bbox
    shift = np.array([bv[0] / 2 - (b[0, 0] + b[1, 0]) / 2, bv[1] / 2 - (b[0, 1] + b[1, 1]) / 2])
    assert np.allclose([(xy[:, 0].min() + xy[:, 0].max()) / 2, (xy[:, 1].min() + xy[:, 1].max()) / 2], shift, atol=0.5)
    # each extrusion inside the region of the slice at its height (analytic here: r <= 10 below
    # z = 2, r <= 5 above), within one extrusion width
    w = PROFILE.extrusion_width
    for m in ext:
        z = m.end[2]
        r_out = 10 if z <= 2 + 1e-6 else 5
        seg = shapely.LineString([m.start[:2] - shift, m.end[:2] - shift])
        assert shapely.Point(0, 0).buffer(r_out + w, 256).covers(seg), (z, m.start, m.end)
    # and against the slices' own regions (shapely), layer by layer
    zs = np.array([m.end[2] for m in ext])
    for layer in step.layers[::4]:
        top = layer.z + LAM / 2
        mine = [m for m, z in zip(ext, zs) if abs(z - top) < 1e-6]
        if not mine:
            continue
        region = shapely.affinity.translate(layer_polygons(layer, EPS / 20), *shift).buffer(w)
        segs = shapely.linestrings([np.array([m.start[:2], m.end[:2]]) for m in mine])
        assert shapely.covers(region, segs).all()


def test_first_layer_at_the_profile_height(printed):
    ext = extrusions(printed)
    assert abs(ext[0].end[2] - PROFILE.first_layer_height) < 1e-9
    heights = np.unique(np.round([m.end[2] for m in ext], 6))
    assert heights[0] == pytest.approx(PROFILE.first_layer_height)
    # then one layer per slice above it: 0.4 ... 4.0 (0.3 is the thicker first layer's top)
    assert np.allclose(heights[1:], np.arange(0.4, 4.0 + 1e-9, LAM)), heights


def test_retraction_and_extrusion_order(printed):
    for m in printed:
        moved = np.hypot(*(m.end[:2] - m.start[:2]))
        if moved > 0 and m.de < 0:
            raise AssertionError("E runs backwards during a move")  # E is monotone between retractions
        if moved > 0 and m.de > 0:
            assert not m.retracted, "extruding while retracted"
        if moved > PROFILE.retract_before_travel and m.de == 0:
            assert m.retracted, f"a {moved:.2f} mm travel without retraction"
            assert m.start[2] >= m.end[2] - 1e-9 and m.end[2] > 0
    # z-hop: a long travel runs above the height of the next extrusion
    nxt, hops = None, 0
    for m in reversed(printed):
        moved = np.hypot(*(m.end[:2] - m.start[:2]))
        if moved > 0 and m.de > 0:
            nxt = m.end[2]
        elif moved > PROFILE.retract_before_travel and nxt is not None:
            assert m.end[2] >= nxt + PROFILE.retract_lift - 1e-9
            hops += 1
    assert hops > 10


def test_solid_bottom_top_and_under_the_step(printed):
    w = PROFILE.extrusion_width
    ext = extrusions(printed)

    def layer(z):
        return [m for m in ext if abs(m.end[2] - z) < 1e-6]

    def length(ms, kind):
        return sum(np.hypot(*(m.end[:2] - m.start[:2])) for m in ms if m.kind == kind)

    area_core = np.pi * (10 - 2 * w) ** 2
    # the bottom layers are solid: the infill's length times the width fills the core
    for z in (0.3, 0.4, 0.6):
        assert length(layer(z), "Solid infill") * w == pytest.approx(area_core, rel=0.1)
        assert length(layer(z), "Internal infill") == 0
    # mid-height of the wide part: sparse, at the density
    mid = layer(1.0)
    assert length(mid, "Solid infill") == 0
    assert length(mid, "Internal infill") * w == pytest.approx(PROFILE.infill_density * area_core, rel=0.25)
    # just under the step: the ring 5 < r < 10 is a top skin (nothing over it), the middle is
    # covered by the narrow part above and stays sparse
    shift = np.array(PROFILE.bed_centre)
    under = layer(2.0)
    # PrusaSlicer's viewer names the surface with nothing over it "Top solid infill"
    assert length(under, "Top solid infill") > 0
    solid_r = [np.hypot(*(m.end[:2] - shift)) for m in under if m.kind in ("Solid infill", "Top solid infill")]
    top_r = [np.hypot(*(m.end[:2] - shift)) for m in under if m.kind == "Top solid infill"]
    assert min(top_r) > 5 - EPS / 10  # the region within eps/10 of the circle
    sparse_r = [np.hypot(*(m.end[:2] - shift)) for m in under if m.kind == "Internal infill"]
    assert solid_r and sparse_r
    assert min(solid_r) > 5 - 2 * w - 1e-6 and max(sparse_r) < 5 + 1e-6
    # the top layers of the narrow part are solid again
    assert length(layer(4.0), "Internal infill") == 0 and length(layer(4.0), "Solid infill") == 0
    assert length(layer(4.0), "Top solid infill") * w == pytest.approx(np.pi * (5 - 2 * w) ** 2, rel=0.1)
    assert length(layer(3.8), "Solid infill") > 0 and length(layer(3.8), "Top solid infill") == 0


def test_lines_without_arcs_are_not_samples(step, tmp_path):
    from dataclasses import replace

    (path,) = export(step, tmp_path, ["gcode"], ExportOptions(replace(PROFILE, arcs=False)))["gcode"]
    text = path.read_text()
    assert "G2 " not in text and "G3 " not in text
    walls = [m for m in extrusions(run_gcode(text)) if m.kind == "External perimeter"]
    lengths = np.array([np.hypot(*(m.end[:2] - m.start[:2])) for m in walls])
    # the sampled contours are 0.05 mm apart; lines within 0.4 eps/10 of a 10 mm circle
    # need chords of about sqrt(8 r 0.4 eps/10) = 0.4 mm (0.28 on the 5 mm one)
    assert np.median(lengths) > 0.2


def test_no_center_refuses_a_part_off_the_bed(step, tmp_path):
    # the step stands around (0, 0): kept there, half of it would be off the bed
    with pytest.raises(ParameterError, match="outside the generic-fdm bed"):
        export(step, tmp_path, ["gcode"], ExportOptions(Profile(), center_on_bed=False))
    assert not list(tmp_path.iterdir())


def test_no_center_inside_the_bed(tmp_path):
    m = Model([wall(10, 0, 1)], source="ring").transformed(translate=(50, 50, 0))
    r = slice_model(m, layer_height=LAM, epsilon=EPS, jobs=1)
    (path,) = export(r, tmp_path, ["gcode"], ExportOptions(PROFILE, center_on_bed=False))["gcode"]
    xy = np.array([m.end[:2] for m in extrusions(run_gcode(path.read_text()))])
    assert np.allclose([xy[:, 0].min(), xy[:, 0].max()], [50 - 10, 50 + 10], atol=0.5)


def test_order_open_is_order_paths():
    """The ragged-array order of open paths (the infill's) visits the same paths, from the
    same ends, as the ToolPath one."""
    from pointslice.export.toolpath import ToolPath, order_open, order_paths

    rng = np.random.default_rng(2)
    counts = rng.integers(2, 5, 300)
    pts = rng.uniform(0, 100, (counts.sum(), 2))
    off = np.concatenate([[0], np.cumsum(counts)])
    want, _ = order_paths([ToolPath(pts[a:b], "x", False) for a, b in zip(off[:-1], off[1:])], (50, 50))
    got, got_off = order_open(pts, off, (50, 50))
    assert len(got_off) == len(want) + 1
    for p, a, b in zip(want, got_off[:-1], got_off[1:]):
        np.testing.assert_array_equal(got[a:b], p.points)
