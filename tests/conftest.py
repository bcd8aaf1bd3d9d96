import os
from pathlib import Path

import numpy as np
import pytest

from pointslice import slice_model

# The shared models (../shared/models beside the checkout, or $POINTSLICE_MODELS). Tests take
# them only through the ``shared_model`` fixture: where the folder or a file is missing the test
# skips with the reason, and the run's summary says how many did; with
# POINTSLICE_REQUIRE_MODELS=1 (set by .ci/run) a missing model fails the test instead.
MODELS = Path(os.environ.get("POINTSLICE_MODELS") or Path(__file__).resolve().parents[2] / "shared" / "models")
REQUIRE_MODELS = os.environ.get("POINTSLICE_REQUIRE_MODELS", "") not in ("", "0")
_MISSING = []  # (test id, path) of each test that lacked a shared model


@pytest.fixture(scope="session")
def shared_model(request):
    """``shared_model(name)``: the path of a shared model file; skips (fails under
    POINTSLICE_REQUIRE_MODELS=1) with the reason when it is not there."""

    def find(name):
        path = MODELS / name
        if path.is_file():
            return path
        why = f"shared model {path} not present (set POINTSLICE_MODELS to the folder of the shared models)"
        _MISSING.append(why)
        if REQUIRE_MODELS:
            pytest.fail(f"{why}; POINTSLICE_REQUIRE_MODELS=1 makes this a failure", pytrace=False)
        pytest.skip(why)

    return find


# OpenCascade's exact answers (sections, distances) are kept between runs in $POINTSLICE_REF_CACHE,
# by default .cache/pointslice-refs in the checkout (kept by .ci/run, ignored by git)
REF_CACHE = Path(os.environ.get("POINTSLICE_REF_CACHE") or Path(__file__).resolve().parents[1] / ".cache" / "pointslice-refs")


@pytest.fixture(scope="session")
def exact_reference():
    """``exact_reference(result)``: the cached exact answers of a result's source file
    (:class:`pointslice.testing.references.ExactReference`)."""
    from pointslice.testing.references import ExactReference

    return lambda result: ExactReference(result, REF_CACHE)


def pytest_terminal_summary(terminalreporter):
    if _MISSING:
        terminalreporter.section("shared models missing", sep="!", red=True, bold=True)
        terminalreporter.line(f"{len(_MISSING)} test(s) lacked a shared model; the first: {_MISSING[0]}", red=True)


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
