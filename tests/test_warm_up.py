"""The numba warm-up: on a cold cache the kernels compile in forked children."""

import multiprocessing as mp

import pytest

from pointslice import api
from pointslice.errors import ModelError


def test_groups_cover_every_module():
    names = [n for group in api.WARM_UP_GROUPS for n in group]
    # all but the surface evaluation, which the reading of the model compiles first
    assert sorted(names + ["surface"]) == sorted(api._warm_up_modules()) and len(set(names)) == len(names)


def test_warm_cache_starts_no_child():
    api.warm_up()  # compiles or loads, and writes numba's cache
    assert not api._cache_is_cold()
    assert api.start_warm_up(2) == 0


@pytest.mark.skipif("fork" not in mp.get_all_start_methods(), reason="needs fork")
def test_cold_cache_compiles_in_children(monkeypatch):
    monkeypatch.setattr(api, "_cache_is_cold", lambda: True)
    assert api.start_warm_up(1) == 0  # one worker asked for: no second process
    assert api.start_warm_up(2) == len(api.WARM_UP_GROUPS)
    children = list(api._compiling)
    assert api.start_warm_up(2) == 0  # not twice
    api.warm_up()
    assert not api._compiling
    assert [c.exitcode for c in children] == [0] * len(children)


@pytest.mark.skipif("fork" not in mp.get_all_start_methods(), reason="needs fork")
def test_refused_slice_stops_the_children(monkeypatch):
    monkeypatch.setattr(api, "_cache_is_cold", lambda: True)
    with pytest.raises(ModelError):
        api.slice_model("no such model", jobs=2)
    assert not api._compiling
