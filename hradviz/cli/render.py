"""``hradviz render DIR --field F --out FILE``: one picture of a solution (PNG, PDF, SVG, EPS)."""
from __future__ import annotations

from .options import add_picture_options, add_view_options, parse_exposure, parse_size


def add_parser(subparsers):
    """Register the ``render`` subcommand on ``subparsers`` (from add_subparsers)."""
    from hradviz.figures import RASTER, VECTOR
    from hradviz.plotting import FIELDS

    parser = subparsers.add_parser(
        "render", help="render one field of a solution to an image",
        description="Draw one field of the solution in DIR (written by 'hradviz solve') off "
                    f"screen and write it to FILE ({', '.join(RASTER + VECTOR)}). Radiance "
                    "seen from a camera the solver gathered is its final-gather image "
                    "(image_CAMERA.npy), tone-mapped; from other views the leaves, "
                    "interpolated. A radiance PNG is the bare picture; other fields get "
                    "their colour bar, and vector formats their text, in a margin. The file "
                    "is written under a temporary name and renamed once complete.")
    parser.add_argument("dir", help="result folder: solution.vtp and stats.json")
    parser.add_argument("--field", default="radiosity", metavar="FIELD",
                        help=f"one of {', '.join(FIELDS)} (default radiosity: tone-mapped "
                             "radiance)")
    parser.add_argument("--out", required=True, help="output image file")
    add_view_options(parser, "to view from", "image", "800x800")
    add_picture_options(parser)
    parser.set_defaults(run=run)


def run(args):
    """Load the result, draw the field, write the image; returns the exit status."""
    from hradviz.figures import check_output, write_picture
    from hradviz.results import load_result

    size = parse_size(args.size)
    exposure = parse_exposure(args.exposure)
    out = check_output(args.out)
    result = load_result(args.dir)
    path = write_picture(result, args.field, out, camera=args.camera, size=size,
                         edges=args.edges, flat=args.flat, overlays=args.overlays,
                         exposure=exposure)
    print(f"wrote {path}")
    return 0
