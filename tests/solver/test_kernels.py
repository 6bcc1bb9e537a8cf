"""``kernels.compiled_loops``: which calls take the compiled loop of a kernel.

A call below its threshold runs numpy while numba is not loaded (its import costs
more than the call); from its ``loaded`` size once something else has loaded it.
"""
from __future__ import annotations

import sys

import pytest

from solver import kernels

THRESHOLD, LOADED = 1_000_000, 10_000


@pytest.mark.parametrize("size", [0, 1, LOADED, THRESHOLD - 1])
@pytest.mark.parametrize("loaded", [None, LOADED])
def test_a_call_below_the_threshold_runs_numpy_before_numba_is_loaded(monkeypatch, size,
                                                                       loaded):
    monkeypatch.delitem(sys.modules, "solver.compiled", raising=False)
    assert kernels.compiled_loops(size, THRESHOLD, loaded) is None
    assert "solver.compiled" not in sys.modules


@pytest.mark.parametrize("loaded", [None, LOADED])
def test_a_call_at_the_threshold_takes_the_loops(loaded):
    compiled = pytest.importorskip("solver.compiled")
    assert kernels.compiled_loops(THRESHOLD, THRESHOLD, loaded) is compiled


@pytest.mark.parametrize("size, loaded, loops", [(LOADED, LOADED, True),
                                                 (LOADED - 1, LOADED, False),
                                                 (LOADED, None, False),
                                                 (THRESHOLD - 1, None, False)])
def test_once_numba_is_loaded_a_call_from_its_loaded_size_takes_the_loops(size, loaded, loops):
    compiled = pytest.importorskip("solver.compiled")
    assert (kernels.compiled_loops(size, THRESHOLD, loaded) is compiled) is loops
