"""``hradviz demo``: the main job on the example scenes, one per kind of importance source.

For each scene: an importance solve (solution.vtp, stats.json, links.vtp and
the cameras' final-gather images, as ``hradviz solve`` writes them), the 2x2
figure for print (``hradviz figure``) as PNG and PDF, the radiance from the
scene's view (the final gather where the view is a camera the solver
gathered) and the importance from outside with the importance sources drawn.
The scenes ship with the package (installed under ``<prefix>/share/hradviz/data``) or are read from
``data/`` of a clone.
"""
from __future__ import annotations

import functools
import os
import site
import sys
import sysconfig
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hradviz.errors import UsageError

#: Environment variable naming a folder of scenes to use instead.
DATA_ENV = "HRADVIZ_DATA"


def _camera(name, eye, target, fov):
    """A view (not an importance source) with +z up."""
    from solver.scene import Camera

    return Camera(name, np.array(eye, float), np.array(target, float), np.array([0.0, 0, 1]),
                  float(fov), (320, 240))


@dataclass(frozen=True)
class Demo:
    """One example scene and how the demo solves and shows it.

    Attributes
    ----------
    name : str
        Scene file stem and output folder.
    mode : str
        The kind of importance source it shows: camera, object, volume or path.
    tol, quick_tol : float
        Importance tolerance of the demo and of ``--quick``.
    about : str
    figure_view, radiance_view, importance_view : str or callable
        Where figure.png, radiance.png and importance.png are seen from: a
        camera source name, ``PATH[i]``, ``"isometric"``, or a function
        returning a Camera (a view that is not an importance source).
    gathered : tuple of str or callable
        The views above, not camera sources, that the solve gathers the final
        image at (``solve(views=...)``), as the scene's viewer sees it: a
        function's Camera or a frame ``PATH[i]``. Outside views are not among
        them: they show the leaves, interpolated.
    aspect : float
        Width / height of the figure's panels.
    """

    name: str
    mode: str
    tol: float
    quick_tol: float
    about: str
    figure_view: object = None
    radiance_view: object = None
    importance_view: object = "isometric"
    gathered: tuple = ()
    aspect: float = 1.0


#: The theatre from the back wall, above the last row; the gallery from above its
#: south-west corner, outside; the theatre from the front left, outside.
BALCONY = functools.partial(_camera, "balcony", (10, 0.3, 7), (10, 22, 3.5), 55)
ABOVE = functools.partial(_camera, "above", (2, -16, 17), (15, 2, 0.5), 36)
OUTSIDE = functools.partial(_camera, "outside", (-30, -22, 28), (10, 15, 3), 38)


#: The demo scenes, in order; those whose file is missing are left out with a message.
DEMOS = (
    Demo("cornell", "camera", 1e-4, 3e-2, "the Cornell box seen by its camera",
         figure_view="camera", radiance_view="camera"),
    Demo("museum", "object", 3e-4, 3e-2,
         "a museum: the sculpture (object importance) and a visitor's camera",
         figure_view="visitor", radiance_view="visitor"),
    Demo("theater", "volume", 1e-4, 3e-2, "a theatre: the audience's eyes (volume importance)",
         figure_view=BALCONY, radiance_view=BALCONY, importance_view=OUTSIDE,
         gathered=(BALCONY,)),
    Demo("gallery", "path", 3e-4, 3e-2,
         "a gallery corridor: a walk down it (camera-path importance)",
         # the radiance as the walker sees it
         figure_view=ABOVE, radiance_view="walk[6]", importance_view=ABOVE,
         gathered=("walk[6]",), aspect=1.75),
)


def add_parser(subparsers):
    """Register the ``demo`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "demo", help="solve and draw the example scenes (the main job)",
        description="Solve the example scenes with importance (" + "; ".join(
            f"{d.name}: {d.about}" for d in DEMOS) + ") and write, for each, "
            "DIR/SCENE/ with the solution files, figure.png and figure.pdf (radiance, "
            "importance, refinement, link error), radiance.png (from the scene's view: the "
            "final gather from a camera) and importance.png (from outside, with the importance "
            "sources drawn). Prints every file it writes.")
    parser.add_argument("--out", default="out/demo", metavar="DIR",
                        help="output folder (default out/demo)")
    parser.add_argument("--size", default=None, metavar="WxH",
                        help="largest size of each picture in pixels (default 1200x1200, "
                             "with --quick 320x320; the gallery's is lower, to fit the "
                             "corridor)")
    parser.add_argument("--quick", action="store_true",
                        help="coarse tolerances and small pictures (seconds, for tests)")
    parser.add_argument("--scenes", nargs="+", default=None, metavar="NAME",
                        help=f"only these ({', '.join(d.name for d in DEMOS)})")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


# --------------------------------------------------------------------------- scenes

def data_candidates():
    """Folders where the example scenes may be, in the order they are tried."""
    here = Path(__file__).resolve()
    folders = []
    if os.environ.get(DATA_ENV):
        folders.append(Path(os.environ[DATA_ENV]))
    folders.append(here.parents[2] / "data")  # a clone, or an editable install
    share = Path("share") / "hradviz" / "data"
    for prefix in (sys.prefix, sysconfig.get_path("data"), site.getuserbase(),
                   sys.base_prefix):
        if prefix:
            folders.append(Path(prefix) / share)
    seen, unique = set(), []
    for folder in folders:
        if folder not in seen:
            seen.add(folder)
            unique.append(folder)
    return unique


def data_folder():
    """The folder holding the example scenes (cornell.toml, ...).

    Raises
    ------
    UsageError
        None of ``data_candidates()`` has them.
    """
    folders = data_candidates()
    for folder in folders:
        if (folder / "cornell.toml").is_file():
            return folder
    raise UsageError("the example scenes are not installed (looked in "
                     f"{', '.join(map(str, folders))}; set {DATA_ENV} to a folder with them)")


def view_of(view):
    """A Demo view as ``plot`` takes it: a name, "isometric" or a Camera."""
    return view() if callable(view) else view


def gathered_views(demo, scene):
    """The Cameras of ``demo.gathered`` in ``scene``: list of Camera, for ``solve(views=)``."""
    from hradviz.plotting import find_camera
    from hradviz.results import Result

    probe = Result(None, None, sources=list(scene.importance))
    return [find_camera(probe, view_of(view)) for view in demo.gathered]


# --------------------------------------------------------------------------- pictures

def draw_demo(demo, result, folder, size, progress=False):
    """figure.png, figure.pdf, radiance.png and importance.png of one solved demo; their paths.

    ``size`` bounds each picture; an outside view's height is its width over
    ``demo.aspect``, a camera's follows its resolution. ``progress``: the
    figure's "drawing" bar.
    """
    from hradviz.figures import figure, save_figure, write_picture

    fig = figure(result, size=size, camera=view_of(demo.figure_view), aspect=demo.aspect,
                 progress=progress)
    written = [save_figure(fig, folder / "figure.png"), save_figure(fig, folder / "figure.pdf")]
    picture_size = (size[0], max(16, round(size[1] / demo.aspect)))
    written.append(write_picture(result, "radiosity", folder / "radiance.png",
                                 camera=view_of(demo.radiance_view), size=picture_size,
                                 overlays=False))
    written.append(write_picture(result, "importance", folder / "importance.png",
                                 camera=view_of(demo.importance_view), size=picture_size,
                                 edges=True))
    return written


# --------------------------------------------------------------------------- command

def run(args):
    """Solve and draw every demo scene, printing each file written; returns the exit status."""
    from hradviz.results import Result
    from solver.scene_loader import load_scene
    from solver.solve import solve

    from .options import parse_size
    from .solve import summary

    size = parse_size(args.size or ("320x320" if args.quick else "1200x1200"))
    names = [d.name for d in DEMOS]
    if args.scenes:
        unknown = [s for s in args.scenes if s not in names]
        if unknown:
            raise UsageError(f"no demo scene {unknown[0]!r} (choose from {', '.join(names)})")
    chosen = [d for d in DEMOS if not args.scenes or d.name in args.scenes]
    data = data_folder()
    out = Path(args.out)
    print(f"scenes from {data}")
    for demo in chosen:
        path = data / f"{demo.name}.toml"
        if not path.is_file():
            print(f"{demo.name}: skipped ({path} is missing)")
            continue
        start = time.perf_counter()
        tol = demo.quick_tol if args.quick else demo.tol
        print(f"{demo.name}: {demo.about}; importance solve at tol {tol:g}", flush=True)
        scene = load_scene(str(path))
        solution = solve(scene, method="importance", tol=tol, progress=not args.quiet,
                         views=gathered_views(demo, scene))
        folder = out / demo.name
        files = list(solution.save(folder).values())
        print(summary(solution.stats))
        print(f"{demo.name}: drawing figure.png, figure.pdf, radiance.png, importance.png",
              flush=True)
        files += draw_demo(demo, Result.from_solution(solution), folder, size,
                           progress=not args.quiet)
        for written in files:
            print(f"wrote {written}")
        print(f"{demo.name}: {time.perf_counter() - start:.1f} s", flush=True)
    return 0
