"""``time_s``: every second of a solve charged to one named phase, so the phases add up.

The clock of the unit tests is a list of readings, so their sums are exact; the
solves' sums are held to the rounding of stats.json (0.5 ms per phase).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from solver import analytic, load_scene, solve
from solver.scene_loader import make_camera
from solver.timing import PhaseTimer


def _clock(*readings):
    ticks = iter(readings)
    return lambda: next(ticks)


def test_nested_phases_take_their_time_from_the_outer_one():
    # readings: start, enter a, enter b, leave b, leave a, enter b, leave b, report
    timer = PhaseTimer(_clock(0.0, 1.0, 3.0, 7.0, 8.0, 10.0, 11.0, 15.0))
    with timer("a"):
        with timer("b"):
            pass
    with timer("b"):
        pass
    assert timer.report() == {"total": 15.0, "a": 3.0, "b": 5.0, "other": 7.0}


def test_a_report_inside_a_phase_charges_it_up_to_now():
    timer = PhaseTimer(_clock(0.0, 2.0, 5.0, 6.0))
    with timer("a"):
        assert timer.report() == {"total": 5.0, "a": 3.0, "other": 2.0}


def _box_with_camera(box_mgf):
    camera = make_camera("view", (0.5, 0.5, 0.9), (0.5, 0.5, 0.0), (0.0, 1.0, 0.0), 60.0,
                         (16, 9))
    scene = load_scene(box_mgf)
    return replace(scene, importance=(*scene.importance, camera))


@pytest.mark.parametrize("method", ["uniform", "hr", "importance"])
def test_the_phases_of_a_solve_add_up_to_its_total(box_mgf, method):
    scene = _box_with_camera(box_mgf)
    t = solve(scene, method=method, tol=0.05, level=1, progress=False).stats["time_s"]
    phases = {k: v for k, v in t.items() if k != "total"}
    # the camera is seen by every method: its direct importance and final gather
    expected = {"prepare", "links", "transport", "solve", "importance", "gather", "results",
                "other"} | ({"error"} if method != "uniform" else set())
    assert expected <= set(phases)
    assert all(v >= 0 for v in phases.values())
    # each of len(t) values is rounded to the millisecond
    assert_allclose(sum(phases.values()), t["total"], rtol=0, atol=0.0005 * len(t) + 1e-12)


def test_the_phases_add_up_with_a_snapshot_every_pass():
    seen = []
    solution = solve(analytic.parallel_squares(), method="hr", tol=0.01, progress=False,
                     on_pass=seen.append)
    t = solution.stats["time_s"]
    assert seen and "results" in t
    assert_allclose(sum(v for k, v in t.items() if k != "total"), t["total"], rtol=0,
                    atol=0.0005 * len(t) + 1e-12)
    # each snapshot's report is of the solve so far: totals grow
    totals = np.array([s.stats["time_s"]["total"] for s in seen] + [t["total"]])
    assert (np.diff(totals) >= 0).all()
