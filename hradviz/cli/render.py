"""``hradviz render DIR --field F --out FILE``: one picture of a solution (PNG, SVG, PDF, EPS)."""
from __future__ import annotations

from pathlib import Path

from solver.solution import write_atomically

#: Output suffixes written from the rendered pixels, and as vector graphics (gl2ps).
RASTER = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")
VECTOR = (".svg", ".pdf", ".eps", ".ps", ".tex")


def add_view_options(parser, what, picture, size):
    """--camera and --size, shared by ``render`` and ``animate``."""
    parser.add_argument("--camera", default=None,
                        help=f"camera importance source {what} (PATH[i]: frame i of a camera "
                             "path; 'isometric': an outside view); default the first camera, "
                             "else isometric")
    parser.add_argument("--size", default=size, metavar="WxH",
                        help=f"{picture} width x height in pixels (default {size})")


def add_parser(subparsers):
    """Register the ``render`` subcommand on ``subparsers`` (from add_subparsers)."""
    from hradviz.plotting import FIELDS

    parser = subparsers.add_parser(
        "render", help="render one field of a solution to an image",
        description="Render one field of the solution in DIR (written by 'hradviz solve') off "
                    "screen and write it to FILE: .png (or another raster format) from the "
                    "pixels, .svg/.pdf/.eps as vector graphics. The file is written under a "
                    "temporary name and renamed once complete.")
    parser.add_argument("dir", help="result folder: solution.vtp and stats.json")
    parser.add_argument("--field", default="radiosity", metavar="FIELD",
                        help=f"one of {', '.join(FIELDS)} (default radiosity: tone-mapped "
                             "radiance)")
    parser.add_argument("--out", required=True, help="output image file")
    add_view_options(parser, "to view from", "image", "800x800")
    parser.add_argument("--edges", action="store_true", help="draw the element mesh")
    parser.add_argument("--smooth", action="store_true",
                        help="interpolate to vertices (crack-free) instead of flat elements")
    parser.add_argument("--exposure", default=None, metavar="E",
                        help="radiance times E is shown as white (default: automatic)")
    parser.add_argument("--no-overlays", dest="overlays", action="store_false",
                        help="do not draw the importance sources")
    parser.set_defaults(run=run)


def parse_size(text):
    """``"WxH"`` -> (W, H), each a whole number from 16 to 16384; UsageError otherwise."""
    from hradviz.cli import UsageError

    parts = text.lower().split("x")
    try:
        size = tuple(int(p) for p in parts)
    except ValueError:
        size = ()
    if len(size) != 2 or not all(16 <= s <= 16384 for s in size):
        raise UsageError(f"--size must be WIDTHxHEIGHT in pixels, each 16 to 16384, "
                         f"not {text!r}")
    return size


def parse_exposure(text):
    """A positive finite float from ``--exposure``, None if not given; UsageError otherwise."""
    from hradviz.cli import UsageError

    if text is None:
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and value != float("inf")):
        raise UsageError(f"--exposure must be a positive number, not {text!r}")
    return value


def output_path(text):
    """The output Path, its suffix checked; UsageError for a format that cannot be written."""
    from hradviz.cli import UsageError

    out = Path(text)
    if out.suffix.lower() not in RASTER + VECTOR:
        raise UsageError(f"{out}: unknown image format {out.suffix or '(no suffix)'!r} "
                         f"(use one of {', '.join(RASTER + VECTOR)})")
    if out.is_dir():
        raise UsageError(f"{out}: is a folder, not an image file")
    return out


def save(plotter, out):
    """Write the plotter's picture to ``out`` atomically: a temporary file, then a rename.

    Raster formats come from ``plotter.screenshot``, vector ones from
    ``plotter.save_graphic``; the plotter is closed afterwards.
    """
    out.parent.mkdir(parents=True, exist_ok=True)
    vector = out.suffix.lower() in VECTOR

    def write(path):
        if vector:
            plotter.save_graphic(str(path), title=out.stem)
        else:
            plotter.screenshot(str(path))

    try:
        return write_atomically(out.parent, {out.name: write})[out.name]
    finally:
        plotter.close()


def run(args):
    """Load the result, draw the field, write the image; returns the exit status."""
    from hradviz.plotting import new_plotter, plot
    from hradviz.results import load_result

    size = parse_size(args.size)
    exposure = parse_exposure(args.exposure)
    out = output_path(args.out)
    result = load_result(args.dir)
    plotter = new_plotter(size, off_screen=True)
    try:
        plot(result, field=args.field, camera=args.camera, edges=args.edges, smooth=args.smooth,
             overlays=args.overlays, exposure=exposure, plotter=plotter)
    except BaseException:
        plotter.close()
        raise
    print(f"wrote {save(plotter, out)}")
    return 0
