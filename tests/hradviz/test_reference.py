"""``hradviz.reference``: the path-traced truth of a chart, planned by a pilot, cached."""
from __future__ import annotations

import numpy as np
import pytest

from hradviz.reference import PILOT, cache_paths, plan, traced_reference
from solver import analytic
from solver.scene import ObjectImportance, ViewVolume

# A traced value must land within this many of its standard errors of the truth:
# by chance once in ~16,000 runs.
SIGMAS = 4.0
RHO = 0.5
EXACT = 1.0 / (1.0 - RHO) / np.pi  # the furnace's radiance, B / pi = E / (1 - rho) / pi

AUDIENCE = ViewVolume("audience", np.array([0.2, 0.2, 0.2]), np.array([0.8, 0.8, 0.8]), None,
                      None, 256)
WALL = ObjectImportance("wall", ("face0",))


@pytest.mark.parametrize("source", [AUDIENCE, WALL], ids=["volume", "object"])
def test_plan_scales_the_pilot_to_the_target(source):
    # the error falls as one over the square root of the paths: a target a quarter of the
    # pilot's error needs sixteen times its paths (the same seed: the same pilot)
    scene, pilot = analytic.furnace(RHO), PILOT["object" if source is WALL else "ray"]
    count, seconds, said = plan(scene, source, 0, 1.0)
    assert count == pilot, "a loose target: the pilot is enough"
    assert seconds > 0 and "pilot of" in said
    relative = float(said.rsplit("standard error ", 1)[1].rstrip("%")) / 100
    count, _, _ = plan(scene, source, 0, relative / 4)
    # the message rounds the pilot's error to 2 digits: 16 within (1 +- 0.05)^2
    assert 14 * pilot <= count <= 18 * pilot


def test_a_volume_is_traced_per_seed_and_cached(tmp_path):
    scene = analytic.furnace(RHO)
    told = []
    first = traced_reference(scene, AUDIENCE, 1, 0.01, tmp_path, True, say=told.append)
    assert abs(first.value - EXACT) < SIGMAS * first.stderr
    assert first.relative_stderr < 0.015  # the target, within the pilot's noise
    assert first.image is None and np.isnan(first.noise)  # no image but a camera's
    assert told[0].startswith("reference: path-tracing 'audience' to a standard error of 1%")
    record, _ = cache_paths(tmp_path, "audience", 1, True)
    assert record.name == "traced_audience_seed1.json" and record.is_file()
    # taken again with --reuse: nothing said, the same value; another seed is traced anew
    again = traced_reference(scene, AUDIENCE, 1, 0.01, tmp_path, True, reuse=True,
                             say=told.append)
    assert len(told) == 1 and again.value == first.value
    traced_reference(scene, AUDIENCE, 2, 0.01, tmp_path, True, reuse=True, say=told.append)
    assert len(told) == 2 and cache_paths(tmp_path, "audience", 2, True)[0].is_file()
