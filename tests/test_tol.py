"""The tolerances object: frozen, and every value documented where it is defined."""

import dataclasses
import inspect

import pytest

from pointslice import tol as tol_module
from pointslice.tol import Tolerances, tol


def test_tolerances_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        tol.refine.min_slope = 1.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        tol.refine = None


def test_every_value_has_its_comment():
    """Each field of each group has a ``#:`` comment (its unit and why) right above it."""
    lines = inspect.getsource(tol_module).splitlines()
    groups = [f.type if isinstance(f.type, type) else type(getattr(tol, f.name)) for f in dataclasses.fields(Tolerances)]
    assert len(groups) >= 9
    for group in groups:
        start = next(i for i, ln in enumerate(lines) if ln.startswith(f"class {group.__name__}"))
        for f in dataclasses.fields(group):
            at = next(i for i in range(start, len(lines)) if lines[i].strip().startswith(f"{f.name}:"))
            above = lines[at - 1].strip()
            assert above.startswith("#:") or (above.startswith("#") and lines[at - 2].strip().startswith("#:")), (
                group.__name__, f.name)
