#!/usr/bin/env python
"""Solver benchmarks: Cornell box cost and accuracy, visibility, scaling, linear solve, memory.

Run from the repository root::

    python benchmarks/bench_solver.py            # the full report (a few minutes)
    python benchmarks/bench_solver.py --quick    # a smoke test (well under a minute)
    python benchmarks/bench_solver.py --sections linear   # some sections only

Prints a markdown report to stdout. Every solve runs in a fresh process
(multiprocessing "spawn"), so that its peak resident memory is its own (read
as VmHWM: see ``peak_rss_mb`` for why not ru_maxrss); the throughput measurements run in this process. The machines this runs
on are shared and noisy: compare the ratios printed here, which come from one
run, rather than absolute numbers across runs.
"""
from __future__ import annotations

import argparse
import datetime
import inspect
import os
import platform
import resource
import shlex
import statistics
import subprocess
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from multiprocessing import get_context
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

CORNELL = ROOT / "data" / "cornell.toml"
REFERENCE_TOL = 1e-5
# The reference also takes more rays per link: at the default ray count the
# visibility estimate itself is biased by 1-2% on the Cornell box.
REFERENCE_RAYS = 64


# --- Scenes ---------------------------------------------------------------------------


def grid_scene(n):
    """A closed 1 m room lit by one ceiling quad, with an n x n grid of small boxes.

    The room's six faces face inwards (reflectance 0.7); the light, 0.2 m x 0.2 m,
    1 mm under the ceiling, faces down (E = 10 W/m^2); each box, 0.08 x 0.08 x 0.1 m,
    rests on the floor and has five outward faces (reflectance 0.6), its centre on
    a regular grid of pitch 0.8 / n over the middle of the floor.

    Returns
    -------
    Scene
        6 + 1 + 5 n^2 input polygons.
    """
    from solver.analytic import box_faces
    from solver.scene import Scene
    from solver.scene_loader import make_surface

    room = box_faces((0, 0, 0), (1, 1, 1))
    z = 0.999
    light = np.array([[0.4, 0.4, z], [0.4, 0.6, z], [0.6, 0.6, z], [0.6, 0.4, z]])
    pitch, side, height = 0.8 / n, 0.08, 0.1
    boxes = []
    for i in range(n):
        for j in range(n):
            cx, cy = 0.1 + pitch * (i + 0.5), 0.1 + pitch * (j + 0.5)
            lo = (cx - side / 2, cy - side / 2, 0.0)
            hi = (cx + side / 2, cy + side / 2, height)
            # box_faces faces inwards: reverse each for outward fronts; drop the bottom
            boxes.extend(box_faces(lo, hi)[1:, ::-1])
    return Scene(f"grid{n}", (make_surface("room", list(room), 0.7),
                              make_surface("light", [light], 0.0, 10.0),
                              make_surface("boxes", boxes, 0.6)))


def build_scene(spec):
    """A scene from a picklable spec: ("file", path), ("grid", n) or
    ("mgf", (path, sides, eye, target, near)): an MGF file read with ``sides``
    as its default and a 45 degree 160 x 90 camera "view"."""
    kind, arg = spec
    if kind == "file":
        from solver.scene_loader import load_scene
        return load_scene(arg)
    if kind == "mgf":
        from dataclasses import replace

        from solver.mgf import load_mgf
        from solver.scene_loader import make_camera
        path, sides, eye, target, near = arg
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the MGF entities it skips, reported once each
            scene = load_mgf(path, default_sides=sides)
        return replace(scene, importance=(make_camera("view", eye, target, (0, 0, 1), 45.0,
                                                      (160, 90), near),))
    return grid_scene(arg)


def polygon_count(scene):
    """Input faces (quads and triangles as the scene stores them)."""
    return int(sum(len(s.faces) for s in scene.surfaces))


# --- One solve in a fresh process -----------------------------------------------------


def peak_rss_mb():
    """This process's peak resident memory, MiB: (VmHWM, ru_maxrss).

    VmHWM (/proc/self/status) is the high-water mark of this process's own
    address space. ru_maxrss is not, in a spawned child: Linux carries the
    high-water mark of the pre-exec copy of the parent into it, so a child
    spawned by a parent of 700 MB reports at least 700 MB. VmHWM is None off Linux.
    """
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0, maxrss
    except OSError:
        pass
    return None, maxrss


def _solve_job(spec, method, tol, seed, settings):
    """Run in a spawned child: one warm-up solve of two squares, then the measured solve."""
    from solver.analytic import parallel_squares
    from solver.solve import solve

    scene = build_scene(spec)
    solve(parallel_squares(), method="hr")  # first-call costs (lazy imports, embree init)
    baseline, _ = peak_rss_mb()
    t0 = time.perf_counter()
    sol = solve(scene, method=method, tol=tol, seed=seed, **settings)
    wall = time.perf_counter() - t0
    peak, maxrss = peak_rss_mb()
    if peak is None:
        peak = maxrss
    st = sol.stats
    return {"wall": wall, "baseline_mb": baseline if baseline is not None else float("nan"),
            "peak_mb": peak, "ru_maxrss_mb": maxrss,
            "stats_peak_mb": st["peak_memory_mb"],
            "polygons": polygon_count(scene),
            **{k: st.get(k) for k in ("links", "leaves", "elements", "roots", "rays", "passes",
                                      "iterations", "budget_reached", "time_s", "surfaces",
                                      "sensors", "bytes_per_link")},
            "images": sol.images}


def solve_fresh(spec, method="hr", tol=None, seed=0, **settings):
    """``_solve_job`` in a new spawned process (so ru_maxrss is this solve's)."""
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        return pool.submit(_solve_job, spec, method, tol, seed, settings).result()


# --- Formatting -----------------------------------------------------------------------


def table(header, rows):
    """A markdown table: header list, rows of cells (already strings or numbers)."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def fmt_rate(x):
    return f"{x / 1e6:.2f} M/s"


def median_of(runs, key):
    return statistics.median(r[key] for r in runs)


def phase_medians(runs):
    """Median seconds of every phase named in any run's time_s."""
    names = []
    for r in runs:
        names += [k for k in r["time_s"] if k not in names]
    return {k: statistics.median(r["time_s"].get(k, 0.0) for r in runs) for k in names}


# --- 1. Cornell box -------------------------------------------------------------------


def relative_errors(surfaces, reference):
    """Per surface: (3,) |B - B_ref| / |B_ref| of the area-mean radiosity."""
    out = {}
    for name, ref in reference.items():
        b_ref = np.asarray(ref["radiosity"])
        b = np.asarray(surfaces[name]["radiosity"])
        out[name] = np.abs(b - b_ref) / np.where(b_ref != 0, np.abs(b_ref), 1.0)
    return out


def bench_cornell(quick):
    spec = ("file", str(CORNELL))
    runs_n = 1 if quick else 3
    from solver.config import DEFAULT_TOL

    ref_tol = DEFAULT_TOL["hr"] / 3 if quick else REFERENCE_TOL
    lines = ["## 1. Cornell box, method hr, default tolerance", ""]
    ref = solve_fresh(spec, tol=ref_tol, seed=0, rays_per_link=REFERENCE_RAYS)
    runs = [solve_fresh(spec, seed=0) for _ in range(runs_n)]
    other_seeds = [] if quick else [solve_fresh(spec, seed=s) for s in (1, 2)]
    ref_check = None if quick else solve_fresh(spec, tol=ref_tol, seed=1,
                                               rays_per_link=REFERENCE_RAYS)

    same = all(r["links"] == runs[0]["links"] and r["rays"] == runs[0]["rays"] for r in runs)
    phases = phase_medians(runs)
    total = phases.get("total", 0.0)
    named = sum(v for k, v in phases.items() if k != "total")
    wall = median_of(runs, "wall")
    lines += [f"Default tolerance {DEFAULT_TOL['hr']:g}, seed 0; {runs_n} solve(s), each in a "
              "fresh spawned process after a warm-up solve of two squares; medians. "
              "`wall` is `solve()` timed around the call; the phases are `stats['time_s']`.",
              ""]
    rows = [["wall, solve() call", f"{wall:.3f} s"],
            ["time_s.total", f"{total:.3f} s"]]
    rows += [[f"time_s.{k}", f"{v:.3f} s ({100 * v / wall:.0f}% of wall)"]
             for k, v in phases.items() if k != "total"]
    rows += [["total - phases (0 within rounding: time_s.other is the time outside them)",
              f"{total - named:.3f} s"],
             ["wall - time_s.total (work after the timer's report)",
              f"{wall - total:.3f} s ({100 * (wall - total) / wall:.0f}% of wall)"],
             ["wall of each run", ", ".join(f"{r['wall']:.3f}" for r in runs) + " s"],
             ["links", runs[0]["links"]], ["leaves", runs[0]["leaves"]],
             ["elements", runs[0]["elements"]],
             ["rays (stats['rays'])", runs[0]["rays"]],
             ["refinement passes", runs[0]["passes"]],
             ["transport iterations", runs[0]["iterations"]],
             ["peak RSS of the solve process (VmHWM)", f"{median_of(runs, 'peak_mb'):.1f} MB"],
             ["peak RSS before the solve (imports + warm-up, VmHWM)",
              f"{median_of(runs, 'baseline_mb'):.1f} MB"],
             ["ru_maxrss of the solve process (includes the parent's peak at spawn)",
              f"{median_of(runs, 'ru_maxrss_mb'):.1f} MB"],
             ["stats['peak_memory_mb'] (ru_maxrss when the Solution is built)",
              f"{median_of(runs, 'stats_peak_mb'):.1f} MB"],
             ["runs identical (links, rays)", "yes" if same else "NO"]]
    lines += [table(["quantity", "value"], rows), ""]

    lines += [f"Reference: hr, tol {ref_tol:g}, {REFERENCE_RAYS} rays per link, seed 0: "
              f"{ref['links']} links, {ref['leaves']} "
              f"leaves, {ref['rays']} rays, {ref['passes']} passes, wall {ref['wall']:.2f} s "
              f"(time_s.total {ref['time_s']['total']:.2f} s), peak RSS (VmHWM) {ref['peak_mb']:.1f} MB"
              f"{', budget reached' if ref['budget_reached'] else ''}.", ""]

    err = relative_errors(runs[0]["surfaces"], ref["surfaces"])
    worst_name = max(err, key=lambda k: err[k].max())
    worst = float(err[worst_name].max())
    rows = []
    for name, e in err.items():
        b, b_ref = runs[0]["surfaces"][name]["radiosity"], ref["surfaces"][name]["radiosity"]
        rows.append([name, " ".join(f"{x:.4g}" for x in b_ref), " ".join(f"{x:.4g}" for x in b),
                     " ".join(f"{100 * x:.2f}" for x in e), f"{100 * e.max():.2f}"])
    lines += [f"**Accuracy: max relative error over surfaces and RGB channels = "
              f"{100 * worst:.2f}% ({worst_name})** (mean radiosity per surface, default tol "
              "seed 0 against the reference).", "",
              table(["surface", "reference B (R G B), W/m^2", "default-tol B", "rel. err. % (R G B)",
                     "max %"], rows), ""]
    if other_seeds:
        seed_rows = []
        for s, r in zip((1, 2), other_seeds):
            e = relative_errors(r["surfaces"], ref["surfaces"])
            w = max(e, key=lambda k: e[k].max())
            seed_rows.append([s, r["links"], f"{r['wall']:.3f} s", f"{100 * e[w].max():.2f}% ({w})"])
        lines += ["Other seeds at the default tolerance (same reference):", "",
                  table(["seed", "links", "wall", "max rel. error"], seed_rows), ""]
    if ref_check is not None:
        e = relative_errors(ref_check["surfaces"], ref["surfaces"])
        w = max(e, key=lambda k: e[k].max())
        lines += [f"Reference noise: the same reference with seed 1 ({ref_check['links']} links) "
                  f"differs from seed 0 by at most {100 * e[w].max():.2f}% ({w}).", ""]
    summary = {"wall": wall, "links": runs[0]["links"], "leaves": runs[0]["leaves"],
               "rays": runs[0]["rays"], "peak_mb": median_of(runs, "peak_mb"),
               "max_err": worst, "worst": worst_name, "ref_links": ref["links"],
               "ref_wall": ref["wall"]}
    return lines, summary


# --- 2. Visibility throughput ---------------------------------------------------------


def _cornell_roots():
    from solver.config import SolverConfig
    from solver.hierarchy import roots_from_scene
    from solver.prepare import prepare_scene
    from solver.scene_loader import load_scene
    from solver.visibility import Occluders

    prepared, _ = prepare_scene(load_scene(CORNELL))
    h, tris = roots_from_scene(prepared)
    return h, Occluders(tris.triangles, threads=SolverConfig().threads)


def _random_pairs(h, count, rng, facing_only):
    """``count`` random (receiver, source) pairs of distinct roots (of facing ones if asked)."""
    from solver.links import facing

    roots = np.flatnonzero(h.parent < 0)
    r, s = np.meshgrid(roots, roots, indexing="ij")
    r, s = r.ravel(), s.ravel()
    keep = facing(h, r, s) if facing_only else r != s
    r, s = r[keep], s[keep]
    pick = rng.integers(0, len(r), count)
    return r[pick], s[pick]


def _segment_inputs(occ, start, end, n_start, n_end):
    """The OCCLUDED inputs ``Occluders.segments_clear`` builds (same float32 arithmetic)."""
    d = end - start
    length = np.sqrt(np.einsum("...j,...j->...", d, d))[..., None]
    u = d / np.where(length > 0, length, 1)  # computed there even when normals are given
    a = start + occ.offset * (u if n_start is None else n_start)
    b = end - occ.offset * (u if n_end is None else -n_end)
    direction = (b - a).reshape(-1, 3)
    far = np.sqrt(np.einsum("ij,ij->i", direction, direction))
    direction /= np.where(far > 0, far, 1)[:, None]
    return (np.ascontiguousarray(a.reshape(-1, 3), dtype=np.float32),
            np.ascontiguousarray(direction, dtype=np.float32),
            np.ascontiguousarray(far, dtype=np.float32))


def bench_visibility(quick):
    from solver import geometry
    from solver.config import TOLERANCES, SolverConfig
    from solver.links import evaluate, evaluate_batches

    config = SolverConfig()
    h, occ = _cornell_roots()
    rng = np.random.default_rng(12345)
    per_link = config.rays_per_link
    n_links = (2_000_000 if not quick else 200_000) // per_link
    reps = 5 if not quick else 2
    f32 = np.float32

    r, s = _random_pairs(h, n_links, rng, facing_only=True)
    start = geometry.random_points(h.vertices[r], per_link, rng, TOLERANCES.sample_shrink, f32)
    end = geometry.random_points(h.vertices[s], per_link, rng, TOLERANCES.sample_shrink, f32)
    n_r, n_s = h.normal[r].astype(f32)[:, None], h.normal[s].astype(f32)[:, None]
    n_rays = start.shape[0] * start.shape[1]
    o, d, t = _segment_inputs(occ, start, end, n_r, n_s)

    def project():
        return occ.segments_clear(start, end, n_r, n_s)

    def raw():
        return occ.scene.run(o, d, dists=t.copy(), query="OCCLUDED")

    halves = np.array_split(np.arange(n_rays), 2)
    parts = [(o[i], d[i], t[i]) for i in halves]  # copies made outside the timing

    def raw_two_threads():
        with ThreadPoolExecutor(2) as pool:
            return np.concatenate(list(pool.map(
                lambda p: occ.scene.run(p[0], p[1], dists=p[2].copy(), query="OCCLUDED"),
                parts)))

    def prep_only():
        return _segment_inputs(occ, start, end, n_r, n_s)

    raw()  # commits the scene
    times = {"project": [], "raw": [], "raw2": [], "prep": []}
    results = {}
    for _ in range(reps):  # interleaved, so that load changes hit every variant alike
        for key, fn in (("project", project), ("raw", raw), ("raw2", raw_two_threads),
                        ("prep", prep_only)):
            t0 = time.perf_counter()
            results[key] = fn()
            times[key].append(time.perf_counter() - t0)
    med = {k: statistics.median(v) for k, v in times.items()}
    clear_project = results["project"]
    clear_raw = results["raw"] == -1
    mismatch = int((clear_project != clear_raw).sum())
    ratio = med["raw"] / med["project"]

    lines = ["## 2. Visibility throughput", "",
             f"{n_rays:,} segments: {per_link} between uniform random points (float32, kept "
             f"{TOLERANCES.sample_shrink:g} of the polygon off its edges, "
             "`geometry.random_points` as `links.evaluate` calls it) on each of "
             f"{n_links:,} random pairs of facing Cornell roots (with replacement from "
             f"{len(np.unique(np.stack([r, s]), axis=1).T)} distinct pairs); start/end arrays "
             f"(L, {per_link}, 3) float32 and normals (L, 1, 3) float32, as `links.evaluate` "
             f"passes them. Median of {reps} interleaved repetitions; "
             f"Occluders.threads = {occ.threads}. {100 * clear_raw.mean():.1f}% of the segments "
             f"are clear; project and raw results differ on {mismatch} segments.", "",
             table(["path", "median time", "rays/s", "vs raw embreex (1 call)"], [
                 ["`Occluders.segments_clear` (project path)", f"{med['project']:.3f} s",
                  fmt_rate(n_rays / med["project"]), f"{ratio:.2f}"],
                 ["raw embreex OCCLUDED, one call", f"{med['raw']:.3f} s",
                  fmt_rate(n_rays / med["raw"]), "1.00"],
                 ["raw embreex OCCLUDED, 2 threads on halves (as `Occluders._map`)",
                  f"{med['raw2']:.3f} s", fmt_rate(n_rays / med["raw2"]),
                  f"{med['raw'] / med['raw2']:.2f}"],
                 ["numpy preparation of the segments alone (offsets, normalise, float32)",
                  f"{med['prep']:.3f} s", "", ""],
                 ["project - preparation - raw 2 threads (pool, index copies, commit call)",
                  f"{med['project'] - med['prep'] - med['raw2']:.3f} s", "", ""]]), "",
             f"**Ratio project / raw (one call) = {ratio:.2f}** (target >= 0.5).", ""]

    # whole links.evaluate: form factors + visibility, root-pair links of the Cornell box
    n_eval = 100_000 if not quick else 10_000
    re_, se_ = _random_pairs(h, n_eval, np.random.default_rng(7), facing_only=False)
    vis_time = [0.0]
    inner = occ.segments_clear

    def timed_segments(*args, **kwargs):
        t0 = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            vis_time[0] += time.perf_counter() - t0

    occ.segments_clear = timed_segments  # this instance only: the share spent in visibility
    # evaluate(..., rng, rays_per_link, quadrature_level) or evaluate(..., rng, config)
    evaluate_settings = ((config,) if "config" in inspect.signature(evaluate).parameters
                         else (config.rays_per_link, config.quadrature_level))
    rows = []
    for label, call in (
            (f"`links.evaluate`, one batch of {n_eval:,}",
             lambda g: evaluate(h, re_, se_, occ, g, *evaluate_settings)),
            (f"`links.evaluate_batches`, link_chunk {config.link_chunk}",
             lambda g: evaluate_batches(h, re_, se_, occ, g, config))):
        ts, vis, rays = [], [], []
        for k in range(reps):
            g = np.random.default_rng(k)
            vis_time[0], rays0 = 0.0, occ.rays
            t0 = time.perf_counter()
            links = call(g)
            ts.append(time.perf_counter() - t0)
            vis.append(vis_time[0])
            rays.append(occ.rays - rays0)
        tm = statistics.median(ts)
        rows.append([label, f"{tm:.3f} s", f"{n_eval / tm / 1e3:.1f} k/s",
                     f"{rays[0] / tm / 1e6:.2f} M/s", f"{rays[0]:,}",
                     f"{len(links):,}", f"{100 * statistics.median(vis) / tm:.0f}%"])
    occ.segments_clear = inner
    lines += [f"Whole `links.evaluate` (includes the facing cull, quadrature, clipping, the "
              f"closed-form point-to-polygon form factors, ray-end sampling, visibility and the "
              f"kernel weighting) on {n_eval:,} random ordered pairs of distinct Cornell roots "
              f"(non-facing pairs are culled before any ray), {config.rays_per_link} rays per "
              f"link (partly visible links: {getattr(config, 'partial_rays', 1)} times as many), "
              f"quadrature level {config.quadrature_level}; median of {reps}:", "",
              table(["call", "median time", "pairs/s", "rays/s", "rays", "links kept",
                     "share in segments_clear"], rows), ""]
    summary = {"project": n_rays / med["project"], "raw": n_rays / med["raw"],
               "raw2": n_rays / med["raw2"], "ratio": ratio, "eval_rows": rows}
    return lines, summary


# --- 3. Scaling -----------------------------------------------------------------------


def bench_scaling(quick):
    sizes = [1, 2] if quick else [1, 2, 4, 6, 8]
    reps = 1 if quick else 3
    rows, P, T, Lk, Lv = [], [], [], [], []
    for n in sizes:
        runs = [solve_fresh(("grid", n)) for _ in range(reps)]
        wall = median_of(runs, "wall")
        r0 = runs[0]
        P.append(r0["polygons"])
        T.append(wall)
        Lk.append(r0["links"])
        Lv.append(r0["leaves"])
        rows.append([n, r0["polygons"], f"{r0['links']:,}", f"{r0['leaves']:,}",
                     f"{r0['rays']:,}", r0["passes"], f"{wall:.3f}",
                     f"{statistics.median(r['time_s'].get('links', 0.0) for r in runs):.3f}",
                     f"{median_of(runs, 'peak_mb'):.0f}",
                     "yes" if r0["budget_reached"] else "no"])
    lines = ["## 3. Scaling", "",
             "A closed 1 m room (6 inward quads, reflectance 0.7) lit by one 0.2 m ceiling quad "
             "(E = 10 W/m^2), with an n x n grid of 0.08 x 0.08 x 0.1 m boxes resting on the floor "
             "(5 outward quads each, reflectance 0.6, pitch 0.8/n): 7 + 5 n^2 input polygons. "
             f"hr at the default tolerance, seed 0; each solve in a fresh process; wall is the "
             f"median of {reps}.", "",
             table(["n", "polygons", "links", "leaves", "rays", "passes", "wall s",
                    "time_s.links s", "peak RSS MB (VmHWM)", "budget reached"], rows), ""]
    fits = {}
    if len(P) >= 2:
        x = np.log(P)
        for name, y in (("time", T), ("links", Lk), ("leaves", Lv)):
            fits[name] = float(np.polyfit(x, np.log(y), 1)[0])
        lines += [f"Log-log least-squares exponents against input polygons "
                  f"({P[0]} to {P[-1]}): **time ~ P^{fits['time']:.2f}, links ~ "
                  f"P^{fits['links']:.2f}**, leaves ~ P^{fits['leaves']:.2f}.", ""]
    return lines, {"polygons": P, "time": T, "links": Lk, "fits": fits}


# --- 4. The linear solve --------------------------------------------------------------


def fixed_point_sweeps(bounce, b, x0, rtol, max_iterations):
    """``x = b + bounce(x)`` by sweeps ``x <- b + bounce(x)`` (Jacobi on the whole
    hierarchical operator), the alternative GMRES is measured against.

    Arguments and returns as ``transport.solve_fixed_point``: each sweep's
    update is the residual of the iterate it starts from, so the stopping test
    costs no bounce; the residual returned is that of the last iterate.
    """
    norm_b = np.linalg.norm(b)
    if norm_b == 0:
        return np.zeros(b.shape), 0, 0.0
    x, sweeps, residual = (b.copy() if x0 is None else x0.copy()), 0, np.inf
    while residual > rtol and sweeps < max_iterations:
        nxt = b + bounce(x)
        x, sweeps, residual = nxt, sweeps + 1, np.linalg.norm(nxt - x) / norm_b
    return x, sweeps, float(np.linalg.norm(x - b - bounce(x)) / norm_b)


def bench_linear(quick):
    """Every linear solve of a Cornell box solve, by GMRES and by sweeps from the same start.

    ``transport.solve_fixed_point`` is wrapped where ``solve`` and ``sensors`` call it:
    each call (radiosity and importance, each refinement pass's warm start and
    tolerance, the final solve) also runs ``fixed_point_sweeps``; the solve goes on
    with GMRES's answer, so the passes are those of an ordinary solve.
    """
    from importlib import import_module

    from solver import load_scene, sensors
    from solver.transport import solve_fixed_point

    # the module, not the function ``solver.solve`` that the package re-exports
    solve_module = import_module("solver.solve")

    calls = []

    def both(bounce, b, x0, rtol, max_iterations):
        out = {}
        for name, method in (("gmres", solve_fixed_point), ("sweeps", fixed_point_sweeps)):
            t0 = time.perf_counter()
            x, count, residual = method(bounce, b, x0, rtol, max_iterations)
            out[name] = (x, count, residual, time.perf_counter() - t0)
        g, w = out["gmres"][0], out["sweeps"][0]
        calls.append((rtol, x0 is not None, out,
                      float(np.linalg.norm(g - w) / max(np.linalg.norm(g), 1e-300))))
        return out["gmres"][:3]

    lines = ["## 4. The linear solve: GMRES against sweeps", ""]
    methods = ("importance",) if quick else ("importance", "hr")
    for method in methods:
        calls.clear()
        originals = solve_module.solve_fixed_point, sensors.solve_fixed_point
        solve_module.solve_fixed_point = sensors.solve_fixed_point = both
        try:
            sol = solve_module.solve(load_scene(CORNELL), method=method, seed=0)
        finally:
            solve_module.solve_fixed_point, sensors.solve_fixed_point = originals
        rows = [[i + 1, f"{rtol:g}", "warm" if warm else "cold",
                 *(f"{out[m][1]} / {out[m][3] * 1e3:.1f} ms / {out[m][2]:.1e}"
                   for m in ("gmres", "sweeps")), f"{diff:.1e}"]
                for i, (rtol, warm, out, diff) in enumerate(calls)]
        total = {m: (sum(c[2][m][1] for c in calls), sum(c[2][m][3] for c in calls))
                 for m in ("gmres", "sweeps")}
        lines += [f"Cornell box, `{method}`, seed 0: {sol.stats['links']:,} links, "
                  f"{len(sol.leaves):,} leaves; solve total {sol.stats['time_s']['total']:.2f} s "
                  f"(time_s.solve {sol.stats['time_s']['solve']:.2f} s). Per call: bounces / "
                  "time / relative residual reached; the last column is |x_gmres - x_sweeps| "
                  "/ |x_gmres|.", "",
                  table(["call", "rtol", "start", "GMRES", "sweeps", "difference"], rows), "",
                  f"All calls: GMRES {total['gmres'][0]} bounces in {total['gmres'][1]:.3f} s, "
                  f"sweeps {total['sweeps'][0]} bounces in {total['sweeps'][1]:.3f} s.", ""]
    return lines, calls


# --- 5. Memory ------------------------------------------------------------------------


def bench_memory(quick):
    """Where a Cornell box solve's memory goes: arrays, temporaries per phase, libraries.

    One solve per method in this process under ``tracemalloc`` (numpy reports its
    buffers to it): the peak of traced memory inside each ``time_s`` phase, above
    what was held when the phase began; the element, link and operator arrays
    (``stats.memory_bytes``); and the resident memory of the process before the
    solve (the libraries) and at its peak.
    """
    import tracemalloc
    from contextlib import contextmanager
    from importlib import import_module

    from solver import load_scene
    from solver.timing import PhaseTimer, peak_memory_mb

    solve_module = import_module("solver.solve")
    peaks = {}

    class TracedTimer(PhaseTimer):
        """A PhaseTimer that also keeps each phase's peak of traced memory."""

        @contextmanager
        def __call__(self, phase):
            held = tracemalloc.get_traced_memory()[0]
            tracemalloc.reset_peak()
            with super().__call__(phase):
                yield
            top = tracemalloc.get_traced_memory()[1] - held
            peaks[phase] = max(peaks.get(phase, 0), top)
            tracemalloc.reset_peak()

    lines = ["## 5. Memory: arrays, temporaries, libraries", ""]
    rows = []
    for method in ("importance",) if quick else ("importance", "hr"):
        peaks.clear()
        scene = load_scene(CORNELL)
        before = peak_memory_mb()
        solve_module.PhaseTimer = TracedTimer
        tracemalloc.start()
        try:
            sol = solve_module.solve(scene, method=method, seed=0)
        finally:
            tracemalloc.stop()
            solve_module.PhaseTimer = PhaseTimer
        st, mb = sol.stats, 2.0 ** -20
        sizes = st["memory_bytes"]
        top = max(peaks, key=peaks.get)
        rows.append([method, f"{st['links']:,}", f"{st['elements']:,}",
                     f"{sizes['elements'] * mb:.2f}", f"{sizes['links'] * mb:.2f}",
                     f"{sizes['transport'] * mb:.2f}", st["bytes_per_link"],
                     ", ".join(f"{k} {v * mb:.0f}" for k, v in sorted(peaks.items(),
                                                                      key=lambda kv: -kv[1])[:4]),
                     f"{top}", f"{before:.0f}", f"{st['peak_memory_mb']:.0f}"])
    lines += ["Cornell box, seed 0, in one process (the peak RSS is the process's so far, "
              "the earlier solves' included). MiB but for bytes per link.", "",
              table(["method", "links", "elements", "element arrays", "link arrays",
                     "operators", "bytes per link", "largest phase peaks of temporaries",
                     "largest", "RSS before the solve", "peak RSS"], rows), ""]
    return lines, rows


# --- Header and main ------------------------------------------------------------------


def _git(*args):
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return ""


def _load():
    try:
        return ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def header(argv):
    import embreex

    try:
        from importlib.metadata import version
        embree_version = version("embreex")
    except Exception:  # noqa: BLE001 - a version string is all this is for
        embree_version = getattr(embreex, "__version__", "?")
    changed = _git("diff", "--name-only", "HEAD", "--", "solver")
    return ["# Solver benchmarks", "",
            f"Command: `{shlex.join(['python', *argv])}` (run from the repository root)  ",
            f"Date: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}  ",
            f"Machine: processor `{platform.processor() or '?'}`, {os.cpu_count()} CPUs, "
            f"{platform.platform()}, Python {platform.python_version()}  ",
            f"Versions: numpy {np.__version__}, embreex {embree_version}  ",
            f"Load average at start (1, 5, 15 min): {_load()} (other work on the machine "
            "shares its cores)  ",
            f"Commit: {_git('rev-parse', '--short', 'HEAD') or '? (not a git checkout)'}"
            + (f" with uncommitted changes to {', '.join(changed.split())}" if changed else ""),
            ""]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shrink everything (smoke test)")
    parser.add_argument("--sections", default="cornell,visibility,scaling,linear,memory",
                        help="comma-separated sections to run (default: all)")
    args = parser.parse_args(argv)
    sections = {"cornell": bench_cornell, "visibility": bench_visibility,
                "scaling": bench_scaling, "linear": bench_linear, "memory": bench_memory}
    unknown = sorted(set(args.sections.split(",")) - set(sections))
    if unknown:
        parser.error(f"--sections: unknown section {unknown[0]!r} (known: {', '.join(sections)})")
    t0 = time.perf_counter()
    out = header(sys.argv if argv is None else ["benchmarks/bench_solver.py", *argv])
    if args.quick:
        out += ["**--quick: smoke-test sizes, not the benchmark's numbers.**", ""]
    for bench in (sections[name] for name in args.sections.split(",")):
        lines, _ = bench(args.quick)
        out += lines
        print("\n".join(lines), file=sys.stderr, flush=True)  # progress while it runs
    out += [f"Benchmark wall time: {time.perf_counter() - t0:.0f} s; load average at the "
            f"end: {_load()}.", ""]
    print("\n".join(out))


if __name__ == "__main__":
    main()
