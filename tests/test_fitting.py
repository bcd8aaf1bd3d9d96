"""The fit keeps its tolerance; it gets cheaper as the tolerance grows."""

import numpy as np
import pytest
from scipy.interpolate import BSpline

from pointslice.fitting import fit_chain


def circle(n, r=30.0, noise=0.0, seed=0):
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    p = np.c_[np.cos(th), np.sin(th)] * r
    return p + np.random.default_rng(seed).normal(0, noise, p.shape)


@pytest.mark.parametrize("tol", [0.002, 0.01, 0.05])
def test_tolerance_holds_on_noisy_circle(tol):
    q = circle(3000, noise=0.005)
    c = fit_chain(q, True, tol)
    assert c.max_error <= tol
    # the stored curve, evaluated by scipy, passes within tol of every sample
    k = c.degree
    s = BSpline(c.knots, c.control_points, k)(np.linspace(c.knots[k], c.knots[-k - 1], 200000))
    from scipy.spatial import cKDTree

    step = np.linalg.norm(np.diff(s, axis=0), axis=1).max()
    assert cKDTree(s).query(q)[0].max() <= tol + step


def test_periodic_curve_closes_smoothly():
    c = fit_chain(circle(800), True, 0.001)
    sp = BSpline(c.knots, c.control_points, c.degree)
    a, b = c.knots[3], c.knots[-4]
    assert np.allclose(sp(a), sp(b))
    assert np.allclose(sp(a, 1), sp(b, 1))


def test_control_points_drop_as_tolerance_grows():
    th = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    r = 30 + 5 * np.cos(5 * th)  # a five-petal flower, samples as noisy as refined ones
    q = np.c_[np.cos(th) * r, np.sin(th) * r] + np.random.default_rng(0).normal(0, 0.0005, (4000, 2))
    counts = [fit_chain(q, True, tol).n_control for tol in (0.002, 0.01, 0.05)]
    assert counts[0] > counts[1] > counts[2]
    assert counts[2] <= len(q) / 10


def test_open_chain():
    q = circle(1000)[:400]
    c = fit_chain(q, False, 0.001)
    assert not c.closed
    ends = c.spline()([c.knots[3], c.knots[-4]])
    assert np.linalg.norm(ends - q[[0, -1]], axis=1).max() < 0.001


def test_tiny_chains_fall_back_to_polylines():
    c = fit_chain(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), True, 0.01)
    assert c.degree == 1 and c.max_error == 0.0
    pts = c.sample(7)
    assert np.allclose(pts[0], pts[-1])


def square_chain(side=10.0, step=0.05, noise=0.0, seed=0):
    t = np.arange(0, side, step)
    z = np.zeros_like(t)
    pts = np.vstack([np.c_[t, z], np.c_[z + side, t], np.c_[side - t, z + side], np.c_[z, side - t]])
    return pts + np.random.default_rng(seed).normal(0, noise, pts.shape)


def test_corners_stay_sharp():
    q = square_chain(noise=0.001)
    c = fit_chain(q, True, 0.005, corner_angle=40)
    assert c.closed and c.max_error <= 0.005
    p = c.sample(40000)
    assert np.allclose(p[0], p[-1])
    # the curve reaches every corner of the square, and never leaves it by more than tol
    from scipy.spatial import cKDTree

    tree = cKDTree(p)
    corners = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    assert tree.query(corners)[0].max() < 0.01
    assert p.min() > -0.01 and p.max() < 10.01
    # without corner handling the same tolerance needs many more control points
    smooth = fit_chain(q, True, 0.005, corner_angle=None)
    assert c.n_control < smooth.n_control


def test_smooth_circle_has_no_corners():
    from pointslice.fitting.bspline import find_corners

    q = np.round(circle(3000, r=5.0) / 0.05) * 0.05  # staircase of cells on a 5 mm circle
    q = q[np.r_[True, np.any(np.diff(q, axis=0) != 0, axis=1)]]
    assert len(find_corners(q, True, 40)) == 0
    assert len(find_corners(square_chain(), True, 40)) == 4


def test_corners_turning_opposite_ways_a_few_samples_apart():
    # a step (a thread's flank): a 90-degree left turn, a side 5 samples long, then a
    # 60-degree right turn. The chords at the sample after the first corner turn 72 degrees,
    # more than the second corner's 60, but the other way: both corners are found
    from pointslice.fitting.bspline import find_corners

    a = np.radians(60)
    run_in = np.c_[np.arange(0, 21.0), np.zeros(21)]
    flank = np.c_[np.full(5, 20.0), np.arange(1, 6.0)]
    run_out = np.array([20.0, 5.0]) + np.arange(1, 16.0)[:, None] * [np.sin(a), np.cos(a)]
    q = np.vstack([run_in, flank, run_out])
    assert find_corners(q, False, 40).tolist() == [20, 25]


def test_tight_bend_is_not_a_corner():
    # refined samples one cell apart on a circle 4 cells across turn by 57 degrees over the
    # corner window, as a crease would; they lie on one circle, which a crease's do not
    from pointslice.fitting.bspline import find_corners

    t = np.arange(0, 2 * np.pi, 0.25)
    bend = 4.0 * np.c_[np.cos(t), np.sin(t)] + np.random.default_rng(1).normal(0, 0.01, (len(t), 2))
    assert len(find_corners(bend, True, 40)) == 0
    for turn in (45, 90, 135):  # a crease between straight sides, at any angle past the limit
        a = np.radians(turn)
        side = np.arange(1, 9.0)[:, None]
        q = np.r_[-side[::-1] * [1, 0], [[0, 0]], side * [np.cos(a), np.sin(a)]]
        assert list(find_corners(q, False, 40)) == [8], turn


def test_short_face_between_two_corners_sharpens_both():
    # a step: a wall y = 0, a face x = 15 4.6 samples long (three samples between its two
    # corners, fewer than the corner window), a floor y = -4.6; each corner sample rounded
    # off. Each corner's side along the face stops short of the other corner: both go to the
    # faces' crossings (15, 0) and (15, -4.6)
    from pointslice.fitting.bspline import _sharpen, find_corners

    wall = np.c_[np.arange(0, 14.0), np.zeros(14)]
    face = np.c_[np.full(3, 15.0), [-1.2, -2.3, -3.4]]
    floor = np.c_[np.arange(16, 31.0), np.full(15, -4.6)]
    q = np.vstack([wall, [[14.7, -0.3]], face, [[15.3, -4.3]], floor])
    assert find_corners(q, False, 40).tolist() == [14, 18]
    s = _sharpen(q, [14, 18], False)
    assert np.linalg.norm(s[14] - [15.0, 0.0]) < 1e-9
    assert np.linalg.norm(s[18] - [15.0, -4.6]) < 1e-9
