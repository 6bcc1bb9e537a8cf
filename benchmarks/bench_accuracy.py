"""Accuracy against the truth: every importance source of data/ against its path-traced sensor.

For each scene in ``data/`` and each of its importance sources, the sensor a
solve reports (the final gather's ``gathered`` where there is one, else
``direct``, ``<S, B>``) against a path-traced reference of the same sensor,
and that reference's standard error:

- ``importance`` at the default tolerance, seeds 0-2 (``--seeds``);
- ``importance`` at a tenth of the default tolerance (``--fine-seeds``);
- ``hr`` at its default tolerance (``--hr-seeds``).

The references are path-traced once per source (and seed, for a volume,
whose viewers are drawn with it) and kept in ``--references DIR``. The
error is the mean over RGB of |sensor / reference - 1|.

Run from the repository root::

    python benchmarks/bench_accuracy.py --references out/accuracy_refs \
        [--scenes cornell,museum] [--append docs/audit.md]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from solver import load_scene, solve
from solver.config import DEFAULT_TOL
from solver.path_tracing import trace_surfaces

DATA = Path(__file__).resolve().parents[1] / "data"
SCENES = ("cornell", "museum", "theater", "gallery")


def parse(argv):
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--sources", help="only these importance sources (comma-separated)")
    parser.add_argument("--references", type=Path, required=True)
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--fine-seeds", default="0")
    parser.add_argument("--hr-seeds", default="0")
    parser.add_argument("--samples", type=int, default=16, help="paths per camera pixel")
    parser.add_argument("--points", type=int, default=32768,
                        help="points per surface for an object's reference")
    parser.add_argument("--append", type=Path, help="append the table to this markdown file")
    return parser.parse_args(argv)


def reference(scene, source, args, seed):
    """The path-traced sensor of ``source``: (mean, stderr), (3,) float64 each, or None.

    A volume's viewers are drawn with the solve's seed: its references are one
    per seed, ``<scene>_<source>_seed<k>.json``, made by ``trace_volume``.
    """
    name = f"{scene.name}_{source.name}" + (f"_seed{seed}" if source.seeded else "")
    path = args.references / f"{name}.json"
    if path.exists():
        stored = json.loads(path.read_text())
        return np.array(stored["mean"]), np.array(stored["stderr"])
    if source.makes_image:
        from solver.path_tracing import trace_sensor
        traced = trace_sensor(scene, source, samples=args.samples)
        mean, stderr = traced.mean, traced.stderr
    elif source.over_area:
        traced = trace_surfaces(scene, points=args.points, samples=1, seed=11)
        on = [traced.names.index(n) for n in source.surfaces]
        area = np.array([_area(scene, n) for n in source.surfaces])[:, None]
        mean = (area * traced.B[on]).sum(axis=0) / area.sum() / np.pi
        # the radiosity's error is rho times the irradiance's
        rho = np.array([scene.surfaces[k].rho for k in on])
        stderr = np.sqrt(((area * rho * traced.stderr[on]) ** 2).sum(axis=0)) / area.sum() / np.pi
    else:
        return None
    args.references.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"mean": mean.tolist(), "stderr": stderr.tolist()}))
    tmp.replace(path)
    return mean, stderr


def _area(scene, name):
    """The area of a named surface, m^2 (both sides of a two-sided one)."""
    s = next(s for s in scene.surfaces if s.name == name)
    poly = s.vertices[s.faces]
    a = 0.5 * np.linalg.norm(np.cross(poly[:, 1] - poly[:, 0], poly[:, 2] - poly[:, 0]), axis=1)
    quad = s.faces[:, 3] != s.faces[:, 2]
    a[quad] += 0.5 * np.linalg.norm(np.cross(poly[quad, 2] - poly[quad, 0],
                                             poly[quad, 3] - poly[quad, 0]), axis=1)
    return float(a.sum()) * (2 if s.two_sided else 1)


def run(scene, source, method, tol, seed):
    """One solve for one source: (sensor (3,), links, seconds)."""
    start = time.perf_counter()
    solution = solve(scene, method=method, tol=tol, seed=seed, importance=(source.name,))
    sensor = solution.stats["sensors"][source.name]
    value = np.array(sensor.get("gathered", sensor["direct"]))
    return value, solution.stats["links"], time.perf_counter() - start, "gathered" in sensor


def main(argv=None):
    """Measure and print the table; exit status 0."""
    args = parse(argv)
    seeds = {k: [int(s) for s in getattr(args, k).split(",") if s]
             for k in ("seeds", "fine_seeds", "hr_seeds")}
    rows = ["| scene | source | method | tol | seed | links | time (s) | sensor | error | "
            "reference stderr |", "|---|---|---|---|---|---|---|---|---|---|"]
    for name in args.scenes.split(","):
        scene = load_scene(DATA / f"{name}.toml")
        for source in scene.importance:
            if args.sources and source.name not in args.sources.split(","):
                continue
            plan = ([("importance", DEFAULT_TOL["importance"], s) for s in seeds["seeds"]]
                    + [("importance", DEFAULT_TOL["importance"] / 10, s)
                       for s in seeds["fine_seeds"]]
                    + [("hr", DEFAULT_TOL["hr"], s) for s in seeds["hr_seeds"]])
            for method, tol, seed in plan:
                ref = reference(scene, source, args, seed)
                if ref is None:
                    rows.append(f"| {name} | {source.name} | {method} | {tol:g} | {seed} | - | - "
                                "| - | no path-traced reference | - |")
                    continue
                mean, stderr = ref
                value, links, seconds, gathered = run(scene, source, method, tol, seed)
                error = np.mean(np.abs(value / mean - 1))
                rows.append(f"| {name} | {source.name} | {method} | {tol:g} | {seed} | {links} | "
                            f"{seconds:.1f} | {'gathered' if gathered else 'direct'} | "
                            f"{100 * error:.2f}% | {100 * np.mean(stderr / mean):.2f}% |")
                print(rows[-1], flush=True)
    table = "\n".join(rows)
    print(table)
    if args.append:
        with open(args.append, "a") as out:
            out.write("\n" + table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
