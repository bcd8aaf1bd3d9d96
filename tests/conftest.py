import numpy as np
import pytest

from pointslice import slice_model


@pytest.fixture(scope="session")
def sphere_result():
    return slice_model("sphere", layer_height=0.1, epsilon=0.05, jobs=2)


@pytest.fixture(scope="session")
def torus_result():
    return slice_model("torus", layer_height=0.1, epsilon=0.05, jobs=2)


@pytest.fixture(scope="session")
def teapot_result():
    return slice_model("teapot", layer_height=0.1, epsilon=0.05, jobs=2)


def radial_errors(contour, centre, radius, count=4000):
    pts = contour.sample(count)
    return np.linalg.norm(pts - np.asarray(centre), axis=1) - radius
