"""Real MGF scenes at scale: the importance method from RenderPark's example views.

For each scene of ../shared/scenes/mgf (cube, office2, classroom, graz), from
the view RenderPark's examples render (``VIEWS``: 45 degree vertical field,
16:9), an importance solve at the default tolerance in a
fresh process: wall time, peak memory (VmHWM), links, leaves, rays, and the
bytes the element and link arrays hold per link. Then the log-log slope of
time and links against the number of input faces, and each scene's sensor
against a path-traced reference (``--references DIR``: DIR/<scene>/reference.json,
written by ``--make-references DIR``: ``solver.path_tracing`` at 256 paths per
pixel, the exact sensor of the same diffuse scene with no elements, links or
clusters in it, and its standard error). Radiosity references solved at a
finer tolerance share the solver's biases: on graz one was 32% below the
path-traced value.

graz is read with two-sided surfaces: its faces face out of the room, and
RenderPark rendered it two-sided. Every view's eye is outside the room, behind
a wall RenderPark's OpenGL view does not show (culled, or in front of the near
plane): the camera's ``near`` plane clips that wall here.

Run from the repository root::

    python benchmarks/bench_scenes.py --make-references out/mgf_traced
    python benchmarks/bench_scenes.py [--scenes cube,office2] --references out/mgf_traced \
        [--plot docs/img/mgf_scaling.png]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_solver import header, solve_fresh, table  # noqa: E402

from solver.config import DEFAULT_TOL, SolverConfig  # noqa: E402

MGF = Path(__file__).resolve().parents[2] / "shared" / "scenes" / "mgf"
# eye, look-at point (up +z, 45 degrees vertical, 16:9) from ../shared/scenes/mgf/README.md;
# default sides; near plane (m): the eye is 10.7, 0.14, 1.25 and 0.011 m outside the room
VIEWS = {
    "cube": ((4.78, -10.7, 8.0), (4.8, -1.0, 5.62), 1, 11.2),
    "office2": ((1.43, 5.89, 2.0), (4.11, -3.7, 0.7), 1, 0.35),
    "classroom": ((3.2, 12.5, 2.3), (4.5, 2.9, 0.15), 1, 1.6),
    "graz": ((3.7311, -0.011, 2.3034), (1.0023, 8.9229, -1.113), 2, 0.05),
}


def view_spec(name):
    """The picklable spec of ``bench_solver.build_scene`` for a scene seen from its view."""
    eye, target, sides, near = VIEWS[name]
    return ("mgf", (str(MGF / f"{name}.mgf"), sides, eye, target, near))


# the image blocks of the spread (pixels a side), and the blocks left out as too dark to
# measure: those whose traced mean is below this share of the mean over all blocks
BLOCK = 5
SIGNAL = 0.1


def sensor_error(direct, reference):
    """Mean over RGB of |direct - reference| / reference."""
    d, r = np.asarray(direct, float), np.asarray(reference, float)
    return float(np.mean(np.abs(d - r) / r))


def block_means(image, block=BLOCK):
    """Means of ``block`` x ``block`` pixels of an image's mean over its channels.

    Parameters
    ----------
    image : (h, w, c) float64, W/(m^2 sr)
    block : int
        Pixels a side; the rows and columns past the last whole block are left out.

    Returns
    -------
    (h // block, w // block) float64, W/(m^2 sr)
    """
    grey = np.asarray(image, float).mean(axis=-1)
    rows, columns = (size - size % block for size in grey.shape)
    return grey[:rows, :columns].reshape(rows // block, block, columns // block,
                                         block).mean(axis=(1, 3))


def emitter_pixels(name, subpixels=4):
    """(h, w) bool: the pixels of a scene's view that see an emitter at one of their cells.

    Their block ratios measure the sampling of an edge 100-1000 times brighter
    than the rest (the solver's 2 x 2 cells per pixel against the tracer's
    256 points), not the solution: ``block_spread`` leaves their blocks out.
    """
    from bench_solver import build_scene

    from solver.cameras import pixel_means
    from solver.importance_sources import sensor_hits
    from solver.solve import prepare_state, configure

    scene = build_scene(view_spec(name))
    state = prepare_state(scene, configure(method="importance"))
    camera = state.sensors.sources[0]
    hits = sensor_hits(camera, state.scene, state.h, state.tris, state.occluders,
                       state.sensors.rng, subpixels)[0]
    emits = np.zeros((hits.n_rays, 1))
    emits[hits.ray, 0] = state.E[state.h.surface[hits.node]].max(axis=1) > 0
    return pixel_means(emits, camera, subpixels)[..., 0] > 0


def block_spread(image, traced, other, emitters=None):
    """How far an image's block ratios to a traced image spread, and the tracer's own.

    Over the ``BLOCK`` x ``BLOCK`` blocks where both traced images have signal
    (each block's mean at least ``SIGNAL`` times the traced image's mean
    block), the standard deviation of image / traced, and that of
    other / traced for the second, independent traced image of as many
    paths: the spread two path tracers show by noise alone. Blocks with an
    emitter pixel are left out. The ratios' standard deviation does not
    count a bias common to all blocks (``sensor_error`` does); ratios rather
    than their logs, so that a block the solution leaves black counts as a
    ratio of 0, not as minus infinity.

    Parameters
    ----------
    image, traced, other : (h, w, c) float64, W/(m^2 sr)
    emitters : (h, w) bool, optional
        Pixels whose blocks are left out (``emitter_pixels``).

    Returns
    -------
    spread, traced_spread : float
        Standard deviations of the ratios.
    blocks : int
        Blocks with signal.
    """
    a, t, o = (block_means(x) for x in (image, traced, other))
    keep = np.minimum(t, o) >= SIGNAL * t.mean()
    if emitters is not None:
        keep &= block_means(emitters[..., None]) == 0
    return float(np.std(a[keep] / t[keep])), float(np.std(o[keep] / t[keep])), int(keep.sum())


def accuracy(run, folder, emitters=None):
    """The accuracy columns of a solve of a scene's view against its references.

    Parameters
    ----------
    run : dict
        ``run_scene``'s result: ``sensors["view"]`` and ``images["view"]``.
    folder : pathlib.Path
        The scene's references (``make_references``).
    emitters : (h, w) bool, optional
        ``emitter_pixels`` of the view.

    Returns
    -------
    list of str
        The ``<S,B>``, the seen response's (``refinement.seen_response``) and
        the final gather's errors, % (the reference's relative standard
        error), and the block spreads of the gathered and
        of the second traced image, % (their ratio, the blocks).
    """
    ref = json.loads((folder / "reference.json").read_text())
    sensor = run["sensors"]["view"]
    spread = f" (± {100 * np.mean(np.divide(ref['stderr'], ref['mean'])):.2f})"
    errors = [f"{100 * sensor_error(sensor[k], ref['mean']):.2f}{spread}"
              for k in ("direct", "seen", "gathered")]
    gathered, traced, blocks = block_spread(run["images"]["view"],
                                            np.load(folder / "traced.npy"),
                                            np.load(folder / "traced_other.npy"), emitters)
    return [*errors, f"{100 * gathered:.1f} / {100 * traced:.1f} ({gathered / traced:.2f}x, "
            f"{blocks} blocks)"]


def run_scene(name, **settings):
    """One importance solve of a scene from its view, in a fresh process, with its seen
    response (the ``seen error`` column)."""
    return solve_fresh(view_spec(name), method="importance", seen_response=True, **settings)


def scaling(names, references=None, tol=None, seed=0, seen_share=None,
            corner_gather=SolverConfig.corner_gather):
    """The table and the log-log fits of time and links against input faces."""
    rows, runs = [], {}
    for name in names:
        r = runs[name] = run_scene(name, tol=tol, seed=seed, seen_share=seen_share,
                                   corner_gather=corner_gather)
        sensor = r["sensors"]["view"]
        errors = (["-"] * 4 if references is None else
                  accuracy(r, Path(references) / name, emitter_pixels(name)))
        rows.append([name, f"{r['polygons']:,}", f"{r['roots']:,}", f"{r['links']:,}",
                     f"{r['leaves']:,}", f"{r['rays']:,}", r["passes"], f"{r['wall']:.1f}",
                     f"{r['peak_mb']:.0f}", f"{r['bytes_per_link']:.0f}",
                     f"{np.mean(sensor['direct']):.5g}",
                     f"{abs(np.mean(sensor['direct']) / np.mean(sensor['adjoint']) - 1):.1e}",
                     f"{np.mean(sensor['gathered']):.5g}", *errors])
        print(f"{name}: {rows[-1]}", file=sys.stderr, flush=True)
    lines = ["## MGF scenes from RenderPark's views", "",
             f"importance at tol {tol or DEFAULT_TOL['importance']:g}"
             f"{'' if tol else ' (the default)'}, seed {seed}"
             f"{'' if seen_share is None else f', seen_share {seen_share:g}'}"
             f"{'' if corner_gather else ', no corner_gather'}, each solve in a fresh process "
             "(wall includes loading and preparing the scene's faces).", "",
             table(["scene", "input faces", "roots", "links", "leaves", "rays", "passes",
                    "wall s", "peak MB (VmHWM)", "bytes/link", "sensor <S,B>",
                    "|<S,B>/<I,E> - 1|", "final gather", "<S,B> error % (± reference)",
                    "seen error %", "final gather error %",
                    "block spread % gathered / traced"], rows), ""]
    if len(runs) >= 2:
        faces = np.log([r["polygons"] for r in runs.values()])
        for key, label in (("wall", "time"), ("links", "links")):
            slope = np.polyfit(faces, np.log([r[key] for r in runs.values()]), 1)[0]
            lines.append(f"- {label} ~ faces^{slope:.2f} (log-log least squares)")
        lines.append("")
    return lines, runs


def plot(runs, path, tol=None):
    """Time and links against input faces, log-log, one point per scene: a PNG at ``path``."""
    from matplotlib.figure import Figure

    faces = np.array([r["polygons"] for r in runs.values()], float)
    figure = Figure(figsize=(8, 3.6), layout="constrained")
    for axes, key, label in zip(figure.subplots(1, 2), ("wall", "links"),
                                ("wall time, s", "links")):
        values = np.array([r[key] for r in runs.values()], float)
        slope, intercept = np.polyfit(np.log(faces), np.log(values), 1)
        axes.loglog(faces, values, "o")
        axes.loglog(faces, np.exp(intercept) * faces ** slope, "--",
                    label=f"faces^{slope:.2f} (least squares)")
        axes.loglog(faces, values[0] * faces / faces[0], ":", label="linear")
        for name, x, y in zip(runs, faces, values):
            axes.annotate(name, (x, y), textcoords="offset points", xytext=(4, -10))
        axes.set(xlabel="input faces", ylabel=label)
        axes.legend(loc="upper left")
    figure.suptitle(f"importance from RenderPark's views, tol "
                    f"{tol or DEFAULT_TOL['importance']:g}, 2 cores")
    figure.savefig(path, dpi=100)


def _traced_image(scene, camera, seeds, batch):
    """The mean of ``trace_sensor`` runs of ``batch`` paths per pixel, one per seed.

    Returns
    -------
    image : (h, w, c) float64, W/(m^2 sr)
    mean, stderr : (c,) float64, W/(m^2 sr)
    paths, rays : int
    """
    from solver.path_tracing import trace_sensor

    runs = [trace_sensor(scene, camera, samples=batch, seed=seed) for seed in seeds]
    width, height = camera.resolution
    image = np.mean([r.image for r in runs], axis=0).reshape(height, width, -1)
    stderr = np.sqrt(np.sum([r.stderr ** 2 for r in runs], axis=0)) / len(runs)
    return (image, image.mean(axis=(0, 1)), stderr, sum(r.paths for r in runs),
            sum(r.rays for r in runs))


def make_references(names, out, samples=256, batch=64):
    """Path-trace each scene's view twice, independently, into ``out/<name>/``.

    ``solver.path_tracing``: the exact sensor of the scene's diffuse model
    with no elements, links or clusters in it. Two images of ``samples``
    paths per pixel each, in runs of ``batch`` (seeds 1 to k for the first,
    k + 1 to 2k for the second): ``traced.npy`` is the reference image,
    ``traced_other.npy`` the second, whose block spread against the first
    is the tracer's own (``block_spread``). ``reference.json`` holds the
    sensor, the mean of the two (2 ``samples`` paths per pixel), and its
    standard error.
    """
    from bench_solver import build_scene

    from solver.solution import json_bytes, npy_bytes, write_atomically

    k = samples // batch
    for name in names:
        t0 = time.perf_counter()
        scene = build_scene(view_spec(name))
        camera = scene.importance[0]
        first, second = (_traced_image(scene, camera, range(1 + i * k, 1 + (i + 1) * k), batch)
                         for i in range(2))
        folder = Path(out) / name
        folder.mkdir(parents=True, exist_ok=True)
        mean = (first[1] + second[1]) / 2
        stderr = np.hypot(first[2], second[2]) / 2
        record = {"mean": mean.tolist(), "stderr": stderr.tolist(), "samples": 2 * samples,
                  "images": {"traced.npy": samples, "traced_other.npy": samples},
                  "paths": int(first[3] + second[3]), "rays": int(first[4] + second[4]),
                  "seconds": time.perf_counter() - t0}
        contents = {"traced.npy": npy_bytes(first[0]), "traced_other.npy": npy_bytes(second[0]),
                    "reference.json": json_bytes(record)}
        write_atomically(folder, {file: lambda path, data=data: path.write_bytes(data)
                                  for file, data in contents.items()})
        print(f"{name} reference: {mean.round(6).tolist()} +- "
              f"{100 * np.mean(stderr / mean):.2f}%, {record['seconds']:.0f} s", file=sys.stderr)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default=",".join(VIEWS),
                        help="comma-separated scene names (default: all four)")
    parser.add_argument("--tol", type=float, default=None,
                        help="importance tolerance (default: the method's default)")
    parser.add_argument("--references", metavar="DIR",
                        help="folder of path-traced references, DIR/<scene>/reference.json")
    parser.add_argument("--seed", default="0",
                        help="the solver's seed, or comma-separated seeds: a table for each")
    parser.add_argument("--seen-share", type=float, default=None,
                        help="SolverConfig.seen_share (default: the solver's, off)")
    parser.add_argument("--corner-gather", action=argparse.BooleanOptionalAction,
                        default=SolverConfig.corner_gather,
                        help="SolverConfig.corner_gather (default: the solver's, off)")
    parser.add_argument("--plot", metavar="PNG", help="draw time and links against faces")
    parser.add_argument("--make-references", metavar="DIR",
                        help="path-trace the references into DIR and stop")
    args = parser.parse_args(argv)
    names = args.scenes.split(",")
    if args.make_references:
        make_references(names, args.make_references)
        return
    out = header(sys.argv if argv is None else ["benchmarks/bench_scenes.py", *argv])
    seeds = [int(seed) for seed in args.seed.split(",")]
    for seed in seeds:
        lines, runs = scaling(names, args.references, args.tol, seed, args.seen_share,
                              args.corner_gather)
        out += lines
        if args.plot and seed == seeds[0]:
            plot(runs, args.plot, args.tol)
    print("\n".join(out))


if __name__ == "__main__":
    main()
