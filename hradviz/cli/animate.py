"""``hradviz animate SCENE --out FILE.gif|FILE.mp4``: the refinement, pass by pass, as a movie.

The scene is solved with an ``on_pass`` hook that keeps every refinement
pass's solution; each is drawn with its element mesh from one fixed camera, so
the viewer watches the mesh concentrate where the importance is. A pass's
radiance from a camera is its final gather there (gathered in the hook, while
the pass's links are the solution's), with one exposure over the passes; from
outside, the leaves with the final solution's exposure. With ``--path NAME`` the final solution
is then seen from each camera of that camera path: a walk-through, whose
radiance frames are the solver's final gather at each camera (``solve(...,
views=...)``), tone-mapped with one exposure and white point over the walk so
that the frames do not flicker.

GIFs are written by Pillow, MP4s (H.264) by the ffmpeg that imageio-ffmpeg
ships; either under a temporary name in the output folder, renamed once
complete.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from hradviz.errors import UsageError

from .options import add_view_options, parse_size, positive

#: Movie formats ``--out`` may name.
FORMATS = (".gif", ".mp4")
#: Fields only the importance method computes, pass by pass.
IMPORTANCE_FIELDS = ("importance", "direct_importance", "error")


def add_parser(subparsers):
    """Register the ``animate`` subcommand on ``subparsers`` (from add_subparsers)."""
    from hradviz.plotting import FIELDS
    from solver.config import SolverConfig


    fields = list(FIELDS)
    parser = subparsers.add_parser(
        "animate", help="a GIF or MP4 of the refinement, pass by pass (and a walk-through)",
        description="Solve SCENE and draw every refinement pass's solution with its element "
                    "mesh from one camera and one exposure, one frame per pass; with --path, "
                    "then the final solution from each camera of that camera path. FILE is "
                    "written under a temporary name and renamed once complete.")
    parser.add_argument("scene", help="scene file: .toml, or .obj with its .mtl")
    parser.add_argument("--out", required=True, metavar="FILE", help="FILE.gif or FILE.mp4")
    parser.add_argument("--method", choices=("importance", "hr"), default="importance")
    parser.add_argument("--tol", type=positive(float, 1e-300), default=None,
                        help="refinement tolerance (dimensionless); default per method")
    parser.add_argument("--field", default="radiosity", metavar="FIELD",
                        help=f"one of {', '.join(fields)} (default radiosity); "
                             f"{', '.join(IMPORTANCE_FIELDS)} with --method importance")
    add_view_options(parser, "the passes are seen from", "frame", "512x512")
    parser.add_argument("--fps", type=float, default=2.0, metavar="N",
                        help="frames per second, 0.1 to 50 (default 2)")
    parser.add_argument("--path", default=None, metavar="NAME",
                        help="camera path importance source: after the passes, frames of the "
                             "final solution from each of its cameras")
    parser.add_argument("--seed", type=int, default=SolverConfig.seed)
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


# --------------------------------------------------------------------------- checks

def movie_path(text):
    """The output Path, its suffix checked; UsageError for anything but .gif and .mp4."""
    out = Path(text)
    if out.suffix.lower() not in FORMATS:
        raise UsageError(f"{out}: unknown movie format {out.suffix or '(no suffix)'!r} "
                         f"(use {' or '.join(FORMATS)})")
    if out.is_dir():
        raise UsageError(f"{out}: is a folder, not a movie file")
    return out


def ffmpeg_exe():
    """The ffmpeg executable imageio-ffmpeg provides; UsageError when there is none."""
    try:
        import imageio_ffmpeg
        return imageio_ffmpeg.get_ffmpeg_exe()
    except (ImportError, RuntimeError) as error:
        raise UsageError(f"writing MP4 needs ffmpeg from imageio-ffmpeg "
                         f"(pip install imageio-ffmpeg): {error}") from None


def check_field(field, method):
    """UsageError for a field that cannot be drawn pass by pass with ``method``."""
    from hradviz.plotting import FIELDS

    if field not in FIELDS:
        raise UsageError(f"--field {field!r} cannot be animated: choose one of "
                         f"{', '.join(FIELDS)}")
    if field in IMPORTANCE_FIELDS and method != "importance":
        raise UsageError(f"--field {field} needs --method importance")


def scene_cameras(scene, camera, path):
    """The Camera the passes are seen from (None: outside view) and the path's cameras.

    Raises
    ------
    UsageError
        An unknown camera or camera path; the message lists the scene's.
    """
    from hradviz.plotting import camera_names, find_camera
    from hradviz.results import Result, ResultError

    probe = Result(None, None, sources=list(scene.importance))
    try:
        view = find_camera(probe, camera)
    except ResultError:
        available = ", ".join(camera_names(probe) + ["isometric"])
        raise UsageError(f"{scene.path or scene.name}: no camera named {camera!r} "
                         f"(available: {available})") from None
    walk = []
    if path is not None:
        # a path: a source that offers cameras without being one (its frames)
        paths = {s.name: s for s in scene.importance if s.cameras() and not s.makes_image}
        if path not in paths:
            raise UsageError(f"{scene.path or scene.name}: no camera path named {path!r} "
                             f"(available: {', '.join(paths) or 'none'})")
        walk = list(paths[path].cameras().values())
    return view, walk


# --------------------------------------------------------------------------- frames

def common_clim(results, field):
    """One colour range for a log-scaled field over every frame (None for other fields)."""
    from hradviz.plotting import FIELDS, log_clim, field_values

    if FIELDS[field].kind != "log":
        return None
    return log_clim(np.concatenate([field_values(r, field) for r in results]))


def draw(result, field, camera, size, exposure, clim, title, overlays=True):
    """One frame: the leaves with their mesh, its title in a band above; (h, w, 3) uint8.

    ``size`` is the whole frame's; the band takes its top.
    """
    from hradviz.figures import render_view, titled
    from hradviz.plotting import FIELDS, new_plotter, plot

    band = titled(np.zeros((16, size[0], 3), np.uint8), title).shape[0] - 16
    view_size = (size[0], max(16, size[1] - band))
    if clim is None:
        return titled(render_view(result, field, camera, view_size, edges=True,
                                  overlays=overlays, exposure=exposure), title)
    plotter = new_plotter(view_size, off_screen=True)
    try:
        plot(result, field=field, camera=camera if camera is not None else "isometric",
             edges=True, overlays=overlays, plotter=plotter, scalar_bar=True)
        # one colour range over every frame
        plotter.update_scalar_bar_range(clim, name=FIELDS[field].title)
        return titled(plotter.screenshot(return_img=True), title)
    finally:
        plotter.close()


def gathered_frames(final, cameras, size, title):
    """The final gather at each camera of a walk, as frames of ``size`` (with their band).

    Parameters
    ----------
    final : solver.Solution
        Solved with ``views`` holding ``cameras``.
    cameras : list of Camera
    size : (int, int)
        Each frame's width and height, pixels, the title band included; the
        image keeps its aspect, letterboxed in black.
    title : callable
        Camera -> its frame's title.

    Returns
    -------
    list of (h, w, 3) uint8
    """
    from hradviz.figures import titled
    from hradviz.tonemap import image_exposure, tone_map, white_point

    images = [final.images[camera.name] for camera in cameras]
    walk = np.concatenate([image.reshape(-1, 3) for image in images])[:, None]
    gain = image_exposure(walk)
    white = white_point(walk, gain)
    return [titled(letterbox(tone_map(image, gain, white), view_box(size, title(camera))),
                   title(camera)) for camera, image in zip(cameras, images)]


def view_box(size, title):
    """(width, height) pixels a frame of ``size`` leaves its picture under ``title``'s band."""
    from hradviz.figures import titled

    band = titled(np.zeros((16, size[0], 3), np.uint8), title).shape[0] - 16
    return size[0], max(16, size[1] - band)


def fit_size(aspect, box):
    """The largest (width, height) of ``aspect`` (width / height) inside ``box``, pixels."""
    scale = min(box[0] / aspect, box[1])
    return max(1, round(scale * aspect)), max(1, round(scale))


def letterbox(rgb, box):
    """``rgb`` (h, w, 3) uint8 resized (Lanczos) to fit ``box`` (width, height) at its aspect,
    centred on black: (box[1], box[0], 3) uint8."""
    from PIL import Image

    fit = fit_size(rgb.shape[1] / rgb.shape[0], box)
    if fit != rgb.shape[1::-1]:
        rgb = np.asarray(Image.fromarray(rgb).resize(fit, Image.LANCZOS))
    frame = np.zeros((box[1], box[0], 3), np.uint8)
    top, left = (box[1] - fit[1]) // 2, (box[0] - fit[0]) // 2
    frame[top:top + fit[1], left:left + fit[0]] = rgb
    return frame


def pass_view(view):
    """The camera each pass's final gather is made at: ``view`` renamed, since a view may
    not take an importance source's name (``solver.views``)."""
    from dataclasses import replace

    return replace(view, name=f"{view.name}, this pass")


def pass_exposure(results, camera):
    """One exposure over every pass's gathered image at ``camera``, m² sr/W: the frames
    do not flicker."""
    from hradviz.tonemap import image_exposure

    return image_exposure(np.concatenate(
        [r.images[camera.name].reshape(-1, 3) for r in results])[:, None])


def gathered_pass(result, camera, size, exposure, title):
    """One pass's frame: its final gather at ``camera``, its element mesh over it, letterboxed
    under its title; (h, w, 3) uint8 of ``size``."""
    from hradviz.figures import radiance_view, titled

    box = view_box(size, title)
    rgb, _ = radiance_view(result, camera, fit_size(camera.resolution[0] / camera.resolution[1],
                                                    box), exposure, edges=True)
    return titled(letterbox(rgb, box), title)


# --------------------------------------------------------------------------- writers

def write_gif(path, frames, fps):
    """An endlessly looping GIF of ``frames`` ((h, w, 3) uint8 each) at ``fps``."""
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:],
                   duration=max(20, round(1000 / fps)), loop=0)


def write_mp4(path, frames, fps):
    """An H.264 MP4 (yuv420p, so frames are padded to even sizes) of ``frames`` at ``fps``."""
    import imageio_ffmpeg

    h, w = frames[0].shape[:2]
    even = (h + h % 2, w + w % 2)
    writer = imageio_ffmpeg.write_frames(str(path), (even[1], even[0]), fps=fps,
                                         codec="libx264", pix_fmt_in="rgb24",
                                         pix_fmt_out="yuv420p", quality=8,
                                         macro_block_size=1, ffmpeg_log_level="error")
    writer.send(None)
    try:
        for frame in frames:
            frame = np.pad(frame, ((0, even[0] - h), (0, even[1] - w), (0, 0)), mode="edge")
            writer.send(np.ascontiguousarray(frame, np.uint8))
    finally:
        writer.close()


# --------------------------------------------------------------------------- command

def run(args):
    """Solve with an on_pass hook, draw the frames, write the movie; returns the exit status."""
    from tqdm import tqdm

    from hradviz.plotting import result_exposure
    from hradviz.results import Result
    from solver.scene_loader import load_scene
    from solver.solution import write_atomically
    from solver.solve import solve
    from solver.views import gather_views

    out = movie_path(args.out)
    size = parse_size(args.size)
    if not 0.1 <= args.fps <= 50:
        raise UsageError(f"--fps must be from 0.1 to 50 frames per second, not {args.fps:g}")
    check_field(args.field, args.method)
    mp4 = out.suffix.lower() == ".mp4"
    if mp4:
        ffmpeg_exe()
    scene = load_scene(args.scene)
    view, walk = scene_cameras(scene, args.camera, args.path)

    passes = []
    # a pass's radiance from a camera is its final gather there
    at = pass_view(view) if args.field == "radiosity" and view is not None else None
    with tqdm(desc="refining", unit="pass", file=sys.stderr, disable=args.quiet,
              leave=False) as bar:
        def on_pass(solution):
            if at is not None:  # while the pass's links are the snapshot's
                gather_views(solution, [at])
            # the hierarchy grows in place: take the leaves' mesh now
            passes.append(Result.from_solution(solution))
            bar.update(1)
            bar.set_postfix(elements=solution.stats["leaves"], links=solution.stats["links"])

        # the walk's radiance is the final gather at each of its cameras
        gathered = walk if args.field == "radiosity" else []
        final = solve(scene, method=args.method, tol=args.tol, seed=args.seed, on_pass=on_pass,
                      views=gathered)
    if not passes:  # cannot happen for hr and importance; keep the movie non-empty
        on_pass(final)
    shown, final_result = passes, Result.from_solution(final)
    exposure = result_exposure(final_result) if args.field == "radiosity" else None
    if at is not None:
        exposure = pass_exposure(shown, at)
    clim = common_clim(shown + ([final_result] if walk else []), args.field)

    def walk_title(cam):
        how = "final gather" if gathered else "final solution"
        return f"{cam.name}: {how}, {final.stats['leaves']} elements"

    frames = []
    n = len(shown)
    with tqdm(total=n + len(walk), desc="drawing", unit="frame", file=sys.stderr,
              disable=args.quiet, leave=False) as bar:
        for k, result in enumerate(shown):
            title = (f"pass {k + 1} of {n}: {result.stats['leaves']} elements, "
                     f"{result.stats['links']} links")
            frames.append(gathered_pass(result, at, size, exposure, title) if at is not None
                          else draw(result, args.field, view, size, exposure, clim, title))
            bar.update(1)
        if gathered:
            frames += gathered_frames(final, walk, size, walk_title)
            bar.update(len(walk))
        else:
            for cam in walk:
                frames.append(draw(final_result, args.field, cam, size, exposure, clim,
                                   walk_title(cam), overlays=False))
                bar.update(1)

    out.parent.mkdir(parents=True, exist_ok=True)
    writer = write_mp4 if mp4 else write_gif
    path = write_atomically(out.parent, {out.name: lambda p: writer(p, frames, args.fps)})
    path = path[out.name]
    along = f" + {len(walk)} along {args.path}" if walk else ""
    print(f"{scene.name}: {final.stats['passes']} passes, {final.stats['leaves']} elements, "
          f"{final.stats['links']} links")
    print(f"wrote {path} ({len(frames)} frames: {n} refinement passes{along}; "
          f"{args.fps:g} frames/s)")
    return 0
