"""Accuracy against the truth: every importance source of data/ against its path-traced sensor.

For each scene in ``data/`` and each of its importance sources, the sensor a
solve of that source alone reports (the final gather's ``gathered``: a camera's
image mean, an object's or a volume's points, a camera path's sample of its
frames' cells with its own standard error, ``solver.path_gather``; without a
final gather a path's ``frames_mean``, the mean of its frames' ``<S, B>``, else
``direct``, ``<S, B>``) against a path-traced reference of the same
sensor (``hradviz.reference.traced_reference``: a pilot, then enough paths for
a relative standard error of ``--ref-stderr``):

- ``importance`` at the default tolerance (``--seeds``, 0-2) and at a tenth of
  it (``--fine-seeds``, 0-2);
- ``hr`` at its default tolerance (``--hr-seeds``) and at a tenth of it
  (``--hr-fine-seeds``): that it converges to the same value.

The error is ``|mean_RGB sensor - reference| / reference``, as ``hradviz chart``
measures it. The references are traced once (a volume once per seed: its
viewers are drawn with the solve's seed) and kept in ``--references DIR/<scene>``
as ``hradviz chart`` keeps its own, so a chart run with ``--work`` there and
``--reuse`` takes them.

``--pixels`` adds the Cornell camera's per-pixel test: the gathered image of
``importance`` at its default tolerance (seed 0) against an image traced at
``--pixel-paths`` (1024) paths per pixel, leaving out the pixels that see an
emitter and their 8 neighbours; the RMSE over the rest against the traced
image's own noise floor, the RMS of its per-pixel standard errors there.

Run from the repository root::

    python benchmarks/bench_accuracy.py --references /work/refs/data \
        [--scenes cornell,museum] [--pixels] [--json out/accuracy.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from hradviz.reference import around, emitter_pixels, pixel_error, traced_reference  # noqa: E402
from solver import load_scene, solve  # noqa: E402
from solver.config import DEFAULT_TOL, SolverConfig  # noqa: E402
from solver.path_tracing import trace_sensor  # noqa: E402
from solver.solution import write_atomically  # noqa: E402

DATA = ROOT / "data"
SCENES = ("cornell", "museum", "theater", "gallery")
# paths per pixel of one chunk of the per-pixel reference
PIXEL_CHUNK = 128


def parse(argv):
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--sources", help="only these importance sources (comma-separated)")
    parser.add_argument("--references", type=Path, required=True)
    parser.add_argument("--ref-stderr", type=float, default=0.001,
                        help="relative standard error of the traced references")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--fine-seeds", default="0,1,2")
    parser.add_argument("--hr-seeds", default="0")
    parser.add_argument("--hr-fine-seeds", default="0")
    parser.add_argument("--pixels", action="store_true",
                        help="the Cornell camera's per-pixel RMSE against a traced image")
    parser.add_argument("--pixel-paths", type=int, default=1024)
    parser.add_argument("--corner-gather", action=argparse.BooleanOptionalAction,
                        default=SolverConfig.corner_gather,
                        help="SolverConfig.corner_gather (default: the solver's, off)")
    parser.add_argument("--references-only", action="store_true",
                        help="trace the missing references and stop")
    parser.add_argument("--json", type=Path, help="write the rows here too")
    parser.add_argument("--append", type=Path, help="append the table to this markdown file")
    return parser.parse_args(argv)


def reference(scene, source, args, seed):
    """The ``TracedReference`` of ``source`` (of the viewers of ``seed`` for a volume)."""
    return traced_reference(scene, source, seed if source.seeded else 0, args.ref_stderr,
                            args.references / scene.name, source.seeded, reuse=True)


def sensor_value(sensor):
    """(3,) float64, W/(m^2 sr): what a source shows, from its ``stats["sensors"]`` entry."""
    return np.array(sensor.get("gathered", sensor.get("frames_mean", sensor["direct"])))


def run(scene, source, method, tol, seed, corner_gather=SolverConfig.corner_gather):
    """One solve for one source: (Solution, seconds)."""
    start = time.perf_counter()
    solution = solve(scene, method=method, tol=tol, seed=seed, importance=(source.name,),
                     corner_gather=corner_gather)
    return solution, time.perf_counter() - start


def plan(args):
    """(method, tol, seed) of every solve per source."""
    seeds = {k: [int(s) for s in getattr(args, k).split(",") if s]
             for k in ("seeds", "fine_seeds", "hr_seeds", "hr_fine_seeds")}
    imp, hr = DEFAULT_TOL["importance"], DEFAULT_TOL["hr"]
    return ([("importance", imp, s) for s in seeds["seeds"]]
            + [("importance", imp / 10, s) for s in seeds["fine_seeds"]]
            + [("hr", hr, s) for s in seeds["hr_seeds"]]
            + [("hr", hr / 10, s) for s in seeds["hr_fine_seeds"]])


def pixel_reference(scene, camera, args):
    """The camera's image traced at ``--pixel-paths`` paths per pixel, kept in ``--references``.

    Traced in chunks of ``PIXEL_CHUNK`` paths per pixel, each on its own
    seed and kept as it ends, so that an interrupted trace resumes; the
    chunks' means are averaged, their variances added over the count squared.

    Returns
    -------
    image, image_stderr : (height, width, 3) float64, W/(m^2 sr)
    """
    work = args.references / scene.name
    width, height = camera.resolution
    chunks = []
    for k in range(max(1, args.pixel_paths // PIXEL_CHUNK)):
        path = work / f"pixels_{camera.name}_{PIXEL_CHUNK}_seed{100 + k}.npz"
        if not path.is_file():
            start = time.perf_counter()
            traced = trace_sensor(scene, camera, samples=PIXEL_CHUNK, seed=100 + k)
            print(f"traced {camera.name!r} at {PIXEL_CHUNK} paths per pixel (chunk {k}) in "
                  f"{time.perf_counter() - start:.0f} s", flush=True)
            arrays = {key: getattr(traced, key).reshape(height, width, -1)
                      for key in ("image", "image_stderr")}
            work.mkdir(parents=True, exist_ok=True)
            write_atomically(work, {path.name: lambda p, a=arrays: np.savez(p, **a)})
        chunks.append(np.load(path))
    image = np.mean([c["image"] for c in chunks], axis=0)
    stderr = np.sqrt(np.sum([c["image_stderr"] ** 2 for c in chunks], axis=0)) / len(chunks)
    return image, stderr


def pixel_rmse(scene, camera, image, args):
    """The per-pixel test of ``image`` (height, width, 3) float64, the gathered image:
    ``hradviz.reference.pixel_error`` off the emitters' pixels and their neighbours."""
    traced, stderr = pixel_reference(scene, camera, args)
    keep = ~around(emitter_pixels(scene, camera))
    return dict(pixel_error(image, traced, stderr, keep), pixels=int(keep.size))


def measure(name, args, rows, pixels):
    """Solve and compare every planned run of scene ``name``; rows and pixel results appended."""
    scene = load_scene(DATA / f"{name}.toml")
    for source in scene.importance:
        if args.sources and source.name not in args.sources.split(","):
            continue
        if args.references_only:
            for seed in sorted({seed for _, _, seed in plan(args)}) if source.seeded else [0]:
                reference(scene, source, args, seed)
            if args.pixels and source.makes_image and name == "cornell":
                pixel_reference(scene, source, args)
            continue
        for method, tol, seed in plan(args):
            ref = reference(scene, source, args, seed)
            solution, seconds = run(scene, source, method, tol, seed, args.corner_gather)
            sensor = solution.stats["sensors"][source.name]
            value = float(np.mean(sensor_value(sensor)))
            rows.append({"scene": name, "source": source.name, "method": method, "tol": tol,
                         "seed": seed, "links": solution.stats["links"], "seconds": seconds,
                         "sensor": next(k for k in ("gathered", "frames_mean", "direct")
                                        if k in sensor),
                         "value": value, "reference": ref.value,
                         "error": abs(value - ref.value) / ref.value,
                         "reference_stderr": ref.relative_stderr,
                         # the sampled gather's own (a camera path's), relative
                         "sensor_stderr": float(np.mean(sensor.get("gathered_stderr", 0.0))
                                                / ref.value),
                         # the estimate is of <S, B> (a path's of its frames' sum): taken
                         # relative to it, over the relative error of what the source shows
                         "estimate_ratio": float(np.mean(sensor["error_estimate"])
                                                 / np.mean(sensor["direct"]))
                         / max(abs(value - ref.value) / ref.value, 1e-300)})
            print(row_text(rows[-1]), flush=True)
            if (args.pixels and source.makes_image and name == "cornell"
                    and (method, tol, seed) == ("importance", DEFAULT_TOL["importance"], 0)):
                pixels.append(pixel_rmse(scene, source, solution.images[source.name], args))
                print(pixels[-1], flush=True)


def row_text(r):
    """One markdown table row."""
    return (f"| {r['scene']} | {r['source']} | {r['method']} | {r['tol']:g} | {r['seed']} | "
            f"{r['links']} | {r['seconds']:.1f} | {r['sensor']} | {100 * r['error']:.2f}% | "
            f"{100 * r['reference_stderr']:.2f}% | {100 * r['sensor_stderr']:.3f}% | "
            f"{r['estimate_ratio']:.3g} |")


def main(argv=None):
    """Measure and print the tables; exit status 0."""
    args = parse(argv)
    rows, pixels = [], []
    for name in args.scenes.split(","):
        measure(name, args, rows, pixels)
    table = "\n".join(["| scene | source | method | tol | seed | links | time (s) | sensor | "
                       "error | reference stderr | sensor stderr | estimate / error |",
                       "|---|---|---|---|---|---|---|---|---|---|---|---|"]
                      + [row_text(r) for r in rows])
    for p in pixels:
        table += (f"\n\nCornell camera, gathered image against {args.pixel_paths} paths per "
                  f"pixel ({p['kept']:,} of {p['pixels']:,} pixels kept): RMSE "
                  f"{p['rmse']:.4g} W/(sr m^2) ({100 * p['relative_rmse']:.2f}% of the mean), "
                  f"noise floor {p['noise_floor']:.4g}, ratio {p['ratio']:.2f} (target < 2)")
    print(table)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        write_atomically(args.json.parent, {args.json.name: lambda p: p.write_text(
            json.dumps({"rows": rows, "pixels": pixels}, indent=1))})
    if args.append:
        with open(args.append, "a") as out:
            out.write("\n" + table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
