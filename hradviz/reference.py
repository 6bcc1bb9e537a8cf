"""The path-traced truth a chart measures against: a pilot, the time it will take, a cache.

``solver.path_tracing`` estimates any importance source's sensor for the
scene's exact diffuse model, with a standard error that falls as one over the
square root of the paths. A short pilot measures that error and the time per
path, so that the paths a target error needs, and how long they will take,
are known (and said) before the real trace starts. The result is kept in the
chart's work folder (``traced_<sensor>[_seed<S>].json`` and, for a camera,
``traced_<sensor>[_seed<S>].npy``) to be taken again by ``--reuse``.
"""
from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Paths per ray (per point for an object) of the pilot: two per ray is the fewest
#: whose spread gives a standard error.
PILOT = {"ray": 2, "object": 4096}


@dataclass
class TracedReference:
    """A path-traced sensor value and what a chart needs of it.

    Attributes
    ----------
    value : float, W/(m^2 sr)
        RGB mean of the traced sensor.
    stderr : float, W/(m^2 sr)
        Its standard error: the mean of the channels' (they share their
        paths, so this is the correlated bound).
    image : (height, width, 3) float64 or None, W/(m^2 sr)
        A camera's traced image.
    noise : float
        The image's own RMS standard error over its mean (NaN without an
        image): an image RMS error below it is not resolved.
    description : str
    solver : None
        No solver version: the truth owes nothing to the solver.
    """

    value: float
    stderr: float
    image: np.ndarray | None
    noise: float
    description: str
    solver: None = None

    @property
    def relative_stderr(self):
        """``stderr / value``: float."""
        return self.stderr / abs(self.value) if self.value else math.nan


def _kind(source):
    """"object" for a sensor over surfaces' area (points), "ray" for the sensors with rays."""
    return "object" if source.over_area else "ray"


def _trace(scene, source, seed, count):
    """``path_tracing.trace_source`` with ``count`` paths per ray (points for an object)."""
    from solver.path_tracing import trace_source

    setting = "points" if _kind(source) == "object" else "samples"
    return trace_source(scene, source, seed=seed, **{setting: count})


def plan(scene, source, seed, target):
    """The paths a relative standard error of ``target`` needs, from a pilot trace.

    Returns
    -------
    count : int
        Paths per ray (points for an object), at least the pilot's.
    seconds : float
        The time they will take, scaled from the pilot's (setting the scene
        up is in it too: an over-estimate).
    pilot : str
        What the pilot found, for the message.
    """
    pilot_count = PILOT[_kind(source)]
    start = time.perf_counter()
    pilot = _trace(scene, source, seed, pilot_count)
    seconds = time.perf_counter() - start
    value, stderr = float(np.mean(pilot.mean)), float(np.mean(pilot.stderr))
    relative = stderr / abs(value) if value else math.inf
    count = max(pilot_count, math.ceil(pilot_count * (relative / target) ** 2))
    unit = "points" if _kind(source) == "object" else "paths per ray"
    return count, seconds * count / pilot_count, (
        f"pilot of {pilot_count} {unit}: {seconds:.1f} s, standard error {100 * relative:.2g}%")


def cache_paths(work, sensor, seed, per_seed):
    """The cache's JSON and image files for a sensor (and seed, where each has its own)."""
    stem = f"traced_{sensor}" + (f"_seed{seed}" if per_seed else "")
    return Path(work) / f"{stem}.json", Path(work) / f"{stem}.npy"


def traced_reference(scene, source, seed, target, work, per_seed, reuse=False, say=print):
    """Path-trace ``source`` to a relative standard error of ``target``, or take it again.

    Parameters
    ----------
    scene : Scene
    source : Camera, CameraPath, ViewVolume or ObjectImportance
    seed : int
        The paths' seed; for an audience volume also its viewers' (the
        solver's draw with the same seed).
    target : float
        Relative standard error to reach.
    work : path-like
        The folder of the cache.
    per_seed : bool
        Each seed has its own sensor (a volume): the cache is per seed.
    reuse : bool
        Take a cached trace of the same scene, sensor, seed and target.
    say : callable
        Where the plan is told before the trace starts.

    Returns
    -------
    TracedReference
    """
    from solver.solution import write_atomically

    record_path, image_path = cache_paths(work, source.name, seed, per_seed)
    key = {"scene": scene.name, "sensor": source.name, "seed": seed, "target": target}
    if reuse and record_path.is_file():
        record = json.loads(record_path.read_text())
        if record.get("key") == key:
            image = np.load(image_path) if image_path.is_file() else None
            return _reference(record, image)
    count, seconds, pilot = plan(scene, source, seed, target)
    say(f"reference: path-tracing {source.name!r} to a standard error of {100 * target:g}%: "
        f"{count:,} {'points' if _kind(source) == 'object' else 'paths per ray'}, about "
        f"{seconds:.0f} s ({pilot})")
    start = time.perf_counter()
    traced = _trace(scene, source, seed, count)
    seconds = time.perf_counter() - start
    record = {"key": key, "mean": traced.mean.tolist(), "stderr": traced.stderr.tolist(),
              "count": count, "paths": traced.paths, "rays": traced.rays, "seconds": seconds}
    writers = {record_path.name: lambda path: path.write_text(json.dumps(record, indent=1))}
    image = None
    if source.makes_image:
        width, height = source.resolution
        image = traced.image.reshape(height, width, -1)
        record["noise"] = float(np.sqrt(np.mean(traced.image_stderr ** 2)) / np.mean(image))
        writers[image_path.name] = lambda path: np.save(path, image)
    Path(work).mkdir(parents=True, exist_ok=True)
    write_atomically(Path(work), writers)
    return _reference(record, image)


def _reference(record, image):
    """The ``TracedReference`` of a cache record."""
    value, stderr = float(np.mean(record["mean"])), float(np.mean(record["stderr"]))
    description = (f"path-traced ({record['paths']:,} paths, {record['seconds']:.3g} s, "
                   f"standard error {100 * stderr / abs(value):.2g}%)")
    return TracedReference(value, stderr, image, record.get("noise", math.nan), description)


# --------------------------------------------------------------------------- per-pixel test

# cell rays per pixel side for finding the pixels that see an emitter; a light's outline
# pixel whose covered part holds no cell centre is the neighbour of one that does, and
# ``around`` takes it in
EMITTER_GRID = 4


def emitter_pixels(scene, camera, grid=EMITTER_GRID):
    """The pixels of a camera through which an emitter is seen.

    Parameters
    ----------
    scene : Scene
        Prepared here as the solver and the path tracer prepare it.
    camera : Camera
    grid : int
        A pixel sees an emitter when any ray through the centres of its
        grid x grid cells first hits the emitting side of a surface.

    Returns
    -------
    (height, width) bool

    Examples
    --------
    >>> keep = ~around(emitter_pixels(scene, scene.importance[0]))  # doctest: +SKIP
    """
    from solver.cameras import camera_rays
    from solver.hierarchy import roots_from_scene
    from solver.prepare import prepare_scene
    from solver.scene import materials
    from solver.visibility import Occluders

    prepared, _ = prepare_scene(scene)
    h, tris = roots_from_scene(prepared)
    E = materials(prepared, grey_channels=False)[1][h.surface]
    origin, direction = camera_rays(camera, subpixels=grid)
    prim, _ = Occluders(tris.triangles).first_hits(origin, direction)
    hit = np.flatnonzero(prim >= 0)
    root = tris.seen_root(prim[hit], direction[hit])
    seen = np.zeros(len(prim), bool)
    seen[hit[root >= 0]] = E[root[root >= 0]].max(axis=1) > 0
    width, height = camera.resolution
    return seen.reshape(height, grid, width, grid).any(axis=(1, 3))


def around(mask):
    """(H, W) bool: ``mask`` (H, W) bool grown by one pixel into its 8 neighbours."""
    padded = np.pad(mask, 1)
    H, W = mask.shape
    return np.logical_or.reduce([padded[1 + dy:1 + dy + H, 1 + dx:1 + dx + W]
                                 for dy in (-1, 0, 1) for dx in (-1, 0, 1)])


def pixel_error(image, traced, stderr, keep):
    """A gathered image's per-pixel error against a traced one, over the kept pixels.

    Parameters
    ----------
    image, traced : (H, W, c) float64, W/(m^2 sr)
        The image under test and the path-traced one.
    stderr : (H, W, c) float64, W/(m^2 sr)
        The traced image's per-pixel standard error.
    keep : (H, W) bool
        The pixels compared (e.g. all but the emitters' and their neighbours').

    Returns
    -------
    dict
        ``rmse`` (RMS over the kept pixels and channels of image - traced),
        ``noise_floor`` (the RMS of ``stderr`` there: the RMSE of an exact
        image), ``ratio`` (rmse / noise_floor), ``relative_rmse`` (rmse over
        the traced mean there) and ``kept`` (pixels).
    """
    rmse = float(np.sqrt(np.mean((image[keep] - traced[keep]) ** 2)))
    floor = float(np.sqrt(np.mean(stderr[keep] ** 2)))
    return {"rmse": rmse, "noise_floor": floor, "ratio": rmse / floor if floor else math.inf,
            "relative_rmse": rmse / float(np.mean(traced[keep])), "kept": int(keep.sum())}
