"""A walk-through: one solve with camera-path importance and a final gather per frame,
against path tracing each frame to the same per-pixel error.

For each scene (the gallery with its path ``walk`` at ``--frames`` frames;
graz, ../shared/scenes/mgf, read two-sided, with the path ``TOUR`` through
its room):

1. **solve** once, ``importance`` at the default tolerance, the path the only
   importance source (its importance rays through the pixel centres,
   ``subpixels=1``);
2. **gather** every frame (``solver.gather_views``, ``--subpixels`` cells per
   pixel side): the frames' total time is the solve plus the gathers;
3. on a few frames (``--check``), **path-trace** (``solver.path_tracing``):
   a reference of ``--reference-spp`` paths per pixel, against which the
   gathered frame's per-pixel RMSE is measured (the reference's own variance,
   from its per-pixel standard errors, taken off the mean squared difference);
   a pilot of ``--pilot-spp`` paths, whose per-pixel standard errors give the
   tracer's RMSE of one path per pixel, s1; the paths per pixel the tracer
   needs for the gather's RMSE, n = (s1 / RMSE)^2; and a frame traced at n
   paths, timed, with its RMSE against the reference measured too.

The traced walk's time is the mean time of the frames traced at their n,
times the frames: extrapolated from the checked frames to the rest. RMSEs
are relative to the reference frame's mean radiance.

Run from the repository root (2 cores, shared: ``nice``)::

    nice -n 5 python benchmarks/bench_walkthrough.py --out /tmp/walk \\
        [--scenes gallery,graz] [--append docs/benchmarks.md]
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_solver import header, table  # noqa: E402

from solver import gather_views, load_scene, solve  # noqa: E402
from solver.cameras import CameraPath, path_cameras  # noqa: E402
from solver.mgf import load_mgf  # noqa: E402
from solver.path_tracing import trace_sensor  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MGF = ROOT.parent / "shared" / "scenes" / "mgf"
# through graz's office at eye height, round the desks (its room spans x 0-5 m, y 0-4.4 m,
# z 0-2.65 m; every frame's eye is at least 0.17 m from any surface)
TOUR = {"eyes": [[4.6, 0.4, 1.6], [3.5, 2.2, 1.6], [1.2, 3.6, 1.6], [0.5, 0.8, 1.7]],
        "targets": [[1.0, 4.0, 0.8], [0.0, 3.0, 0.9], [2.5, 0.0, 0.8], [4.5, 3.0, 0.9]]}


def parse(argv):
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", default="gallery,graz")
    parser.add_argument("--frames", type=int, default=60)
    parser.add_argument("--subpixels", type=int, default=8,
                        help="cells per pixel side of the gathered frames")
    parser.add_argument("--check", default="0,30", help="frames checked against path tracing")
    parser.add_argument("--pilot-spp", type=int, default=16)
    parser.add_argument("--reference-spp", type=int, default=512)
    parser.add_argument("--out", type=Path, required=True,
                        help="folder for the frames (frames_SCENE.npz) and the references")
    parser.add_argument("--append", type=Path, help="append the tables to this markdown file")
    return parser.parse_args(argv)


def walk_scene(name, frames):
    """The scene of ``name`` with one importance source, its camera path of ``frames``."""
    if name == "graz":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the MGF entities it skips
            scene = load_mgf(str(MGF / "graz.mgf"), default_sides=2)
        path = CameraPath("tour", np.array(TOUR["eyes"]), np.array(TOUR["targets"]),
                          np.array([0.0, 0.0, 1.0]), 60.0, (160, 90), frames)
    else:
        scene = load_scene(ROOT / "data" / f"{name}.toml")
        path = replace(next(s for s in scene.importance if isinstance(s, CameraPath)),
                       frames=frames)
    return replace(scene, importance=(path,)), path


def traced(scene, camera, samples, seed):
    """A frame path-traced at ``samples`` paths per pixel: image and per-pixel standard
    error, (h, w, 3) float64 W/(m^2 sr) each, and the seconds it took."""
    start = time.perf_counter()
    result = trace_sensor(scene, camera, samples=samples, seed=seed)
    width, height = camera.resolution
    return (result.image.reshape(height, width, 3), result.image_stderr.reshape(height, width, 3),
            time.perf_counter() - start)


def rmse(image, reference, variance):
    """Per-pixel RMSE of ``image`` against a noisy reference whose per-pixel variance
    is ``variance``, relative to the reference's mean."""
    excess = np.mean((image - reference) ** 2) - np.mean(variance)
    return float(np.sqrt(max(excess, 0.0)) / reference.mean())


def check_frame(scene, camera, gathered, args, seed):
    """The path-traced measurements of one frame: a dict of the table's numbers."""
    ref, ref_err, ref_s = traced(scene, camera, args.reference_spp, seed)
    _, pilot_err, _ = traced(scene, camera, args.pilot_spp, seed + 1)
    s1 = float(np.sqrt(np.mean(pilot_err ** 2) * args.pilot_spp) / ref.mean())
    error = rmse(gathered, ref, ref_err ** 2)
    need = max(1, int(np.ceil((s1 / max(error, 1e-12)) ** 2)))
    image, _, seconds = traced(scene, camera, need, seed + 2)
    return {"rmse": error, "s1": s1, "spp": need, "trace_s": seconds,
            "trace_rmse": rmse(image, ref, ref_err ** 2), "ref_noise":
            float(np.sqrt(np.mean(ref_err ** 2)) / ref.mean()), "ref_s": ref_s,
            "bias": float(gathered.mean() / ref.mean() - 1)}


def run_scene(name, args):
    """Solve, gather every frame, check some: (per-scene row, per-frame rows)."""
    scene, path = walk_scene(name, args.frames)
    start = time.perf_counter()
    solution = solve(scene, method="importance", subpixels=1)
    solve_s = time.perf_counter() - start
    cameras = path_cameras(path)
    start = time.perf_counter()
    images = gather_views(solution, cameras, subpixels=args.subpixels)
    gather_s = time.perf_counter() - start
    args.out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(args.out / f"frames_{name}.npz", **images)
    print(f"{name}: solve {solve_s:.1f} s, {len(cameras)} gathers {gather_s:.1f} s", flush=True)
    checks = {}
    for k in (int(k) for k in args.check.split(",")):
        checks[k] = check_frame(scene, cameras[k], images[cameras[k].name], args, 100 * k)
        print(f"  frame {k}: {checks[k]}", flush=True)
    traced_s = np.mean([c["trace_s"] for c in checks.values()]) * len(cameras)
    total = solve_s + gather_s
    row = [name, f"{solution.stats['leaves']:,}", f"{solution.stats['links']:,}",
           f"{solve_s:.1f}", f"{gather_s:.1f} ({gather_s / len(cameras):.2f}/frame)",
           f"{total:.1f}", f"{np.mean([c['spp'] for c in checks.values()]):.0f}",
           f"{traced_s:.0f}", f"**{traced_s / total:.1f}x**"]
    frames = [[name, k, f"{100 * c['rmse']:.2f}", f"{100 * c['bias']:+.2f}", f"{c['s1']:.3f}",
               c["spp"], f"{c['trace_s']:.1f}", f"{100 * c['trace_rmse']:.2f}",
               f"{100 * c['ref_noise']:.2f} ({args.reference_spp} spp, {c['ref_s']:.0f} s)"]
              for k, c in checks.items()]
    return row, frames


def main(argv=None):
    """Measure, print and optionally append the tables; exit status 0."""
    args = parse(argv)
    lines = header(sys.argv if argv is None else ["benchmarks/bench_walkthrough.py", *argv])
    rows, frames = [], []
    for name in args.scenes.split(","):
        row, checked = run_scene(name, args)
        rows.append(row)
        frames += checked
    lines[0] = "## Walk-through: " + lines[0].removeprefix("# Solver benchmarks")
    lines += [f"{args.frames} frames of 160 x 90 pixels, gathered at {args.subpixels} x "
              f"{args.subpixels} cells per pixel; importance at the default tolerance.", "",
              table(["scene", "leaves", "links", "solve s", "gathers s", "solve + gathers s",
                     "tracer paths/pixel for the same RMSE", "traced frames s (extrapolated)",
                     "ratio"], rows), "",
              table(["scene", "frame", "gather RMSE %", "gather mean bias %",
                     "tracer RMSE of 1 path/pixel", "paths/pixel n", "trace s at n",
                     "trace RMSE % at n", "reference noise %"], frames), "",
              "Load average at the end (1, 5, 15 min): "
              + ", ".join(f"{x:.2f}" for x in os.getloadavg()), ""]
    text = "\n".join(lines)
    print(text)
    if args.append:
        with open(args.append, "a") as out:
            out.write("\n" + text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
