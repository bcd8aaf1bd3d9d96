"""slicing/repair: the sides a dropped run's bridge is built on."""

import numpy as np

from pointslice.slicing.repair import _straight_side


def test_short_face_between_two_corners_is_a_side():
    # from the dropped run on: two samples on a face x = 32 (a notch's end face shorter than
    # four samples), then the floor y = 40.873 after a second corner
    pts = np.array([[32.0, 43.5], [32.0, 42.5], [30.5, 40.873], [29.5, 40.873]])
    centre, d, rms = _straight_side(pts)
    assert rms < 1e-9
    assert abs(centre[0] - 32.0) < 1e-9 and abs(d[0]) < 1e-9  # the face's own line


def test_mixed_first_sample_is_no_short_side():
    # four samples on a line 57.6 degrees up, the first (next to the dropped run) 0.4 cells
    # off it, mixing the two faces at the corner: two samples are not a side, and the whole
    # run is no straight side either (the bridge takes no crossing from it)
    d = np.array([np.cos(np.radians(57.6)), np.sin(np.radians(57.6))])
    pts = np.array([10.0, 20.0]) + np.arange(4.0)[:, None] * 1.3 * d
    pts[0] += 0.4 * np.array([-d[1], d[0]])
    assert _straight_side(pts)[2] > 0.1


def test_straight_run_is_the_whole_side():
    pts = np.c_[np.arange(4.0), 0.5 * np.arange(4.0)]
    centre, d, rms = _straight_side(pts)
    assert rms < 1e-9 and abs(abs(d @ np.array([2.0, 1.0]) / np.sqrt(5.0)) - 1.0) < 1e-12
