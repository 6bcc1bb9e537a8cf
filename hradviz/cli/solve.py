"""``hradviz solve SCENE --out DIR``: solve a scene and write solution.vtp and stats.json."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from solver import budget
from solver.config import METHODS, SolverConfig
from solver.errors import SceneError
from solver.scene_loader import load_scene, make_camera
from solver.solve import solve

from hradviz.errors import UsageError

from .options import positive

#: The camera options' destinations, in the order ``camera_arguments`` writes them.
#: --clusters: SolverConfig.clusters for each choice
CLUSTERS = {"auto": None, "on": True, "off": False}
CAMERA_OPTIONS = ("eye", "target", "up", "fov", "resolution", "near", "camera_name")
#: Defaults of the camera options, the same for every scene: z up (as in the MGF
#: scenes), 45 degrees of vertical field of view, 16:9 pixels.
CAMERA_DEFAULTS = {"up": (0.0, 0.0, 1.0), "fov": 45.0, "resolution": (160, 90), "near": 0.0,
                   "camera_name": "cli_camera"}


def add_parser(subparsers):
    """Register the ``solve`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "solve", help="solve a scene for radiosity",
        description="Solve SCENE and write DIR/solution.vtp (one cell per leaf element) and "
                    "DIR/stats.json. Earlier files in DIR are replaced only once the new ones "
                    "are complete.")
    parser.add_argument("scene", help="scene file: .toml, .obj with its .mtl, or .mgf")
    parser.add_argument("--out", required=True, help="output folder (created if missing)")
    parser.add_argument("--method", choices=METHODS, default="hr")
    parser.add_argument("--tol", type=positive(float, 1e-300), default=None,
                        help="refinement tolerance (dimensionless); default per method")
    parser.add_argument("--level", type=positive(int, 0), default=SolverConfig.level,
                        help="subdivision level of every root for --method uniform")
    parser.add_argument("--max-links", type=positive(int, 1), default=None,
                        help="stop refinement before the links exceed this")
    parser.add_argument("--min-area", type=positive(float, 0.0), default=None,
                        help="smallest element area split, m^2")
    parser.add_argument("--rays-per-link", type=positive(int, 1),
                        default=SolverConfig.rays_per_link)
    parser.add_argument("--seed", type=positive(int, 0), default=SolverConfig.seed)
    parser.add_argument("--memory-budget", type=positive(float, 1.0), default=None,
                        metavar="MB",
                        help="MiB the solve may use for its arrays and temporaries; a scene "
                             "that needs more fails before it starts, saying what to change "
                             f"(default: {budget.DEFAULT_SHARE:.0%}% of the available memory)")
    parser.add_argument("--importance", nargs="+", metavar="NAME", default=None,
                        help="importance sources to use (default: all in the scene, and the "
                             "camera of --eye and --target)")
    parser.add_argument("--clusters", choices=tuple(CLUSTERS), default="auto",
                        help="start hr and importance from a cluster tree above the faces "
                             "(auto: when the scene has more than "
                             f"{SolverConfig.cluster_roots} roots)")
    parser.add_argument("--no-final-gather", dest="final_gather", action="store_false",
                        help="camera images from the leaves' values instead of a final "
                             "gather at each pixel's hit point")
    parser.add_argument("--gather-rays", type=positive(int, 0),
                        default=SolverConfig.gather_rays,
                        help="final gather: rays from a hit point to each partly hidden source")
    parser.add_argument("--indirect-rays", type=positive(int, 0),
                        default=SolverConfig.indirect_rays,
                        help="final gather: cosine rays from a hit point into the reflected "
                             "light (0: over the links)")
    parser.add_argument("--subpixels", type=positive(int, 1), default=SolverConfig.subpixels,
                        help="a camera's pixels are each seen through N x N jittered rays, "
                             "for its importance and its images (1: one ray per pixel centre)")
    parser.add_argument("--hover", type=positive(float, 0), default=SolverConfig.hover,
                        metavar="F", help="a face within F of its longest edge in front of "
                        "another cuts its outline into it, the part behind on its own (0: off)")
    parser.add_argument("--seen-share", type=positive(float, 0), default=None, metavar="S",
                        help="importance: also refine the leaves the sensor sees and the links "
                             "into them until the rest hold at most S of its <S,B> (default off)")
    parser.add_argument("--corner-gather", action="store_true",
                        help="final gather: near hits take the radiosity of their own point, "
                             "not their leaf's mean (docs/design.md section 9; default off)")
    parser.add_argument("--seen-response", action="store_true",
                        help="report each camera's and volume's seen response in stats.json "
                             "(sensors NAME seen: <S,B> with each seen leaf's links gathered "
                             "where the rays see it; default off)")
    parser.add_argument("--links-max", type=positive(int, 1), default=None,
                        help="links.vtp keeps only the N links of largest error")
    parser.add_argument("--views", nargs="+", default=(), metavar="NAME",
                        help="also gather the final image at these cameras after the solve "
                             "(image_NAME.npy): PATH[i], frame i of a camera path, or PATH, "
                             "all its frames; a camera source is gathered anyway")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_camera_options(parser)
    parser.set_defaults(run=run)


def add_camera_options(parser):
    """--eye, --target, --up, --fov, --resolution and --camera-name: a camera importance
    source given on the command line (``option_camera`` reads them)."""
    d = CAMERA_DEFAULTS
    group = parser.add_argument_group(
        "camera importance source",
        f"--eye and --target add a camera named --camera-name (default {d['camera_name']}) "
        "to the scene's importance sources, in metres whatever the scene file's unit")
    xyz = ("X", "Y", "Z")
    group.add_argument("--eye", nargs=3, type=float, metavar=xyz, help="its position, m")
    group.add_argument("--target", nargs=3, type=float, metavar=xyz,
                       help="the point it looks at, m")
    group.add_argument("--up", nargs=3, type=float, metavar=xyz,
                       help=f"up direction (default {_words(d['up'])})")
    group.add_argument("--fov", type=float, metavar="DEGREES",
                       help=f"vertical field of view (default {d['fov']:g})")
    group.add_argument("--resolution", nargs=2, type=int, metavar=("W", "H"),
                       help=f"pixels (default {_words(d['resolution'])})")
    group.add_argument("--near", type=float, metavar="M",
                       help=f"near clipping distance (default {d['near']:g})")
    group.add_argument("--camera-name", metavar="NAME",
                       help="its name, as --importance and --sensor select it and "
                            f"stats.json reports it (default {d['camera_name']})")


def _option(dest):
    """The command-line spelling of an option's destination: camera_name -> --camera-name."""
    return "--" + dest.replace("_", "-")


def _words(values):
    """Numbers as command-line words, without exponents (argparse reads '-1e-05' as an
    option, '-0.00001' as a number): '0 -0.011 2.5'."""
    return " ".join(np.format_float_positional(v, trim="-") for v in np.atleast_1d(values))


def option_camera(args):
    """The Camera of the camera options, None without --eye and --target.

    Raises
    ------
    UsageError
        One line naming the option: only one of --eye and --target, another camera
        option without them, or a value a TOML camera could not have either.
    """
    given = [dest for dest in CAMERA_OPTIONS if getattr(args, dest) is not None]
    if (args.eye is None) != (args.target is None):
        raise UsageError(f"{_option('target' if args.target is None else 'eye')} is missing: "
                         "--eye and --target go together")
    if args.eye is None:
        if given:
            raise UsageError(f"{_option(given[0])} needs --eye and --target")
        return None
    values = {dest: getattr(args, dest) if dest in given else CAMERA_DEFAULTS[dest]
              for dest in CAMERA_OPTIONS}
    try:
        return make_camera(values["camera_name"], values["eye"], values["target"], values["up"],
                           values["fov"], values["resolution"], values["near"])
    except SceneError as error:
        dest = "camera_name" if error.field == "name" else error.field
        value = repr(values[dest]) if dest == "camera_name" else _words(values[dest])
        default = "" if dest in given else " (the default)"
        raise UsageError(f"{_option(dest)} {value}{default}: {error.message}") from None


def add_camera(scene, camera):
    """``scene`` with ``camera`` (from ``option_camera``; None: none) as its last importance
    source; UsageError if the scene already has a source of that name."""
    if camera is None:
        return scene
    if camera.name in {source.name for source in scene.importance}:
        raise UsageError(f"--camera-name {camera.name!r}: the scene already has an importance "
                         "source of that name")
    return replace(scene, importance=(*scene.importance, camera))


def camera_arguments(args):
    """The camera options given, as ``hradviz solve`` arguments (for solves in other
    processes): a list of str, empty without them."""
    words = []
    for dest in CAMERA_OPTIONS:
        value = getattr(args, dest)
        if value is not None:
            # --camera-name=NAME: a name may start with '-'
            words += ([f"{_option(dest)}={value}"] if dest == "camera_name" else
                      [_option(dest), *_words(value).split()])
    return words


def scene_views(scene, names):
    """The views ``--views`` names in ``scene``: a list of Camera and CameraPath.

    A camera source's name is left out (its image is gathered anyway), a camera
    path's name is the whole path, ``PATH[i]`` its frame i.

    Raises
    ------
    UsageError
        A name that is neither; the message lists the scene's cameras.
    """
    from hradviz.plotting import camera_names, find_camera
    from hradviz.results import Result, ResultError

    sources = {source.name: source for source in scene.importance}
    probe = Result(None, None, sources=list(scene.importance))
    views = []
    for name in names:
        source = sources.get(name)
        if source is not None and source.makes_image:
            continue  # a camera source's image is gathered anyway
        try:
            # a source offering cameras (a path: its frames) is a view as it is
            views.append(source if source is not None and source.cameras() else
                         find_camera(probe, name))
        except ResultError:
            raise UsageError(f"--views {name!r}: no camera or camera path of that name in "
                             f"{scene.path or scene.name} (available: "
                             f"{', '.join(camera_names(probe)) or 'none'})") from None
        if views[-1] is None:  # "isometric": an outside view is never gathered
            raise UsageError(f"--views {name!r}: an outside view has no image to gather")
    return views


def run(args):
    """Solve, save, print a summary; returns the exit status."""
    camera = option_camera(args)
    scene = add_camera(load_scene(args.scene, memory_budget_mb=args.memory_budget), camera)
    views = scene_views(scene, args.views)
    solution = solve(scene, method=args.method, tol=args.tol, level=args.level,
                     max_links=args.max_links, min_area=args.min_area,
                     rays_per_link=args.rays_per_link, seed=args.seed,
                     progress=not args.quiet, clusters=CLUSTERS[args.clusters],
                     final_gather=args.final_gather, gather_rays=args.gather_rays,
                     indirect_rays=args.indirect_rays, subpixels=args.subpixels,
                     hover=args.hover, seen_share=args.seen_share, corner_gather=args.corner_gather,
                     seen_response=args.seen_response,
                     memory_budget_mb=args.memory_budget,
                     importance=None if args.importance is None else tuple(args.importance),
                     views=views)
    files = solution.save(args.out, links_max=args.links_max)
    print(summary(solution.stats))
    for path in files.values():
        print(f"wrote {path}")
    return 0


def summary(stats):
    """A few lines for a person: size, convergence, time, and each surface's radiosity."""
    t = stats["time_s"]
    lines = [f"{stats['scene']}: method {stats['method']}, {stats['leaves']} leaves, "
             f"{stats['links']} links, {stats['rays']} rays, {stats['passes']} passes",
             f"residual {stats['residual']:.2e} after {stats['iterations']} iterations; "
             f"{t['total']:.2f} s, peak {stats['peak_memory_mb']:.0f} MB"]
    for name, s in stats.get("sensors", {}).items():
        direct, adjoint = np.mean(s["direct"]), np.mean(s["adjoint"])
        gathered = f"  final gather {np.mean(s['gathered']):.5g}" if "gathered" in s else ""
        lines.append(f"  sensor {name}: <S,B> {direct:.5g}  <I,E> {adjoint:.5g}{gathered}  "
                     f"error estimate {np.mean(s['error_estimate']):.3g} W/(m^2 sr)")
    width = max(len(name) for name in stats["surfaces"])
    for name, s in stats["surfaces"].items():
        rgb = " ".join(f"{v:9.4f}" for v in np.asarray(s["radiosity"]))
        lines.append(f"  {name:<{width}}  area {s['area']:8.4f} m^2  radiosity {rgb} W/m^2")
    return "\n".join(lines)
