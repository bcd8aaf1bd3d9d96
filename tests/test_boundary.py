"""The traced border is exactly the paper's flood-fill boundary, in order."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from pointslice.slicing.boundary import order_curve, remove_corners, trace_outer


def blob(seed):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[:40, :40]
    th = np.arctan2(yy - 20, xx - 20)
    rr = np.hypot(yy - 20, xx - 20)
    rad = rng.uniform(6, 14) + rng.uniform(0, 4) * np.cos(rng.integers(1, 6) * th + rng.uniform(0, 6))
    m = np.pad(np.abs(rr - rad) < rng.uniform(0.6, 2.0), 2)
    lab, n = ndimage.label(m, structure=np.ones((3, 3)))
    return lab == (np.argmax(np.bincount(lab.ravel())[1:]) + 1) if n else m


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000))
def test_trace_equals_flood_fill_boundary(seed):
    m = blob(seed)
    if m.sum() < 3:
        return
    out, _ = ndimage.label(~m)  # 4-connected fill of the outside, from the corner
    outside = out == out[0, 0]
    reference = m & ndimage.binary_dilation(outside, structure=ndimage.generate_binary_structure(2, 1))
    traced = trace_outer(np.argwhere(m)[:, ::-1])
    assert set(map(tuple, traced)) == set(map(tuple, np.argwhere(reference)[:, ::-1]))
    # consecutive cells are 8-neighbours, the last one next to the first
    steps = np.abs(np.diff(np.vstack([traced, traced[:1]]), axis=0)).max(axis=1)
    assert steps.max() <= 1


def test_corner_removal_on_a_staircase_keeps_it_connected():
    stair = np.array([[0, 0], [1, 0], [1, 1], [2, 1], [2, 2], [3, 2], [3, 3], [2, 3], [1, 3], [0, 3], [0, 2], [0, 1]])
    out = remove_corners(stair)
    assert len(out) < len(stair)
    steps = np.abs(np.diff(np.vstack([out, out[:1]]), axis=0)).max(axis=1)
    assert steps.max() <= 1


def test_open_band_is_reported_open():
    x = np.arange(60)
    cells = np.column_stack([x, (10 + 8 * np.sin(x / 10)).astype(int)])
    cells = np.unique(np.vstack([cells, cells + [0, 1]]), axis=0)
    chain, closed = order_curve(cells + 5)
    assert not closed
    assert {tuple(chain[0] - 5)[0], tuple(chain[-1] - 5)[0]} == {0, 59}


def test_transitions_read_the_original_colours():
    from pointslice.slicing.cells import BLACK, BLUE, RED, classify

    # a RED cell with a BLUE right neighbour and a BLUE neighbour above: all three turn BLACK
    w = 10
    ix = np.array([2, 3, 2])
    iy = np.array([2, 2, 3])
    above = np.array([True, False, False])
    cells = classify(ix, iy, above, w)
    colours = dict(zip(cells.keys.tolist(), cells.colour.tolist()))
    assert colours[2 * w + 2] == BLACK and colours[2 * w + 3] == BLACK and colours[3 * w + 2] == BLACK
    # cells with no neighbour of the other colour keep their own: above only RED, below only BLUE
    cells = classify(np.array([2, 7]), np.array([2, 7]), np.array([True, False]), w)
    colours = dict(zip(cells.keys.tolist(), cells.colour.tolist()))
    assert colours[2 * w + 2] == RED and colours[7 * w + 7] == BLUE


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 100_000), st.floats(0.05, 0.6))
def test_curves_are_the_8_connected_components(seed, fill):
    # separate()'s union-find against scipy.ndimage.label with the 3 x 3 mask: the same
    # partition, numbered the same way (by each component's first cell in key order)
    from pointslice.slicing.cells import separate

    rng = np.random.default_rng(seed)
    m = np.pad(rng.random((30, 37)) < fill, 1)
    width = m.shape[1]
    iy, ix = np.nonzero(m)
    keys = np.sort(iy * width + ix)
    labels = separate(keys, width)
    ref, _ = ndimage.label(m, structure=np.ones((3, 3)))
    ref = ref[keys // width, keys % width]
    _, first = np.unique(ref, return_index=True)
    renumber = np.empty(ref.max() + 1, int)
    renumber[ref[np.sort(first)]] = np.arange(len(first))
    assert np.array_equal(labels, renumber[ref])


def test_splice_matches_the_loop_it_replaced():
    """The vectorised splice gives what walking the chain sample by sample gives (random runs,
    inserted points given as arrays or lists, replaced samples overlapping)."""
    from pointslice.slicing.corners import _splice_loop, splice

    rng = np.random.default_rng(3)
    for _ in range(500):
        n = int(rng.integers(1, 40))
        xy, chain = rng.random((n, 2)), rng.integers(0, 100, (n, 2))
        marks = rng.integers(0, 3, n).astype(np.int8)
        runs = []
        for _ in range(int(rng.integers(0, 4))):
            k = int(rng.integers(0, 4))
            pts = rng.random((k, 2)) if rng.random() < 0.5 else [rng.random(2) for _ in range(k)]
            runs.append((int(rng.integers(0, n)), rng.integers(0, n, int(rng.integers(0, 5))), pts,
                         np.r_[2, np.ones(max(k - 2, 0)), 2][:k]))
        start = int(rng.integers(0, n))
        for got, want in zip(splice(xy, chain, marks, runs, start), _splice_loop(xy, chain, marks, runs, start)):
            assert got.dtype == want.dtype and np.array_equal(got, want)


def test_classify_matches_unique_and_lookups():
    """classify's compiled pass gives the cells, colours and point cells of np.unique and a
    sorted lookup of each cell's +x and +y neighbour."""
    from pointslice.slicing.cells import BLACK, BLUE, RED, classify

    rng = np.random.default_rng(5)
    for _ in range(100):
        n, w = int(rng.integers(1, 3000)), int(rng.integers(5, 60))
        ix, iy = rng.integers(1, w - 1, n), rng.integers(1, int(rng.integers(2, 60)), n)
        above = rng.random(n) < rng.random()
        c = classify(ix, iy, above, w)
        keys = iy * w + ix
        uk, inv = np.unique(keys, return_inverse=True)
        assert np.array_equal(c.keys, uk) and np.array_equal(c.point_cell, inv)
        colour = np.zeros(len(uk), np.uint8)
        np.bitwise_or.at(colour, inv, np.where(above, RED, BLUE).astype(np.uint8))
        want = colour.copy()
        for step in (1, w):
            pos = np.searchsorted(uk, uk + step)
            hit = pos < len(uk)
            hit[hit] = uk[pos[hit]] == uk[hit] + step
            a, b = np.nonzero(hit)[0], pos[hit]
            t = (colour[a] | colour[b]) == BLACK
            t &= (colour[a] != BLACK) & (colour[b] != BLACK)
            want[a[t]] = want[b[t]] = BLACK
        assert np.array_equal(c.colour, want) and np.array_equal(c.first_black, colour == BLACK)
