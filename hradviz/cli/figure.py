"""``hradviz figure DIR --out FILE``: a 2x2 figure of a solution for a paper."""
from __future__ import annotations

from .options import add_view_options, parse_exposure, parse_size


def add_parser(subparsers):
    """Register the ``figure`` subcommand on ``subparsers`` (from add_subparsers)."""
    from hradviz.figures import RASTER, TOP_LINKS, VECTOR

    parser = subparsers.add_parser(
        "figure", help="a 2x2 figure: radiance, importance, refinement, link error",
        description="Draw four panels of the solution in DIR from one view: the radiance "
                    "(the final gather from a camera the solver gathered), importance, the "
                    "refinement mesh and the bands of the link error (without importance "
                    "fields: radiance, level, element area, irradiance), with titles, colour "
                    "bars and the legend in margins, and write them to FILE "
                    f"({', '.join(RASTER + VECTOR)}; PDF, SVG and EPS with vector text). The "
                    "file is written under a temporary name and renamed once complete.")
    parser.add_argument("dir", help="result folder: solution.vtp and stats.json")
    parser.add_argument("--out", required=True, help="output image file")
    add_view_options(parser, "to view from", "figure (its height at most H)", "1200x1200")
    parser.add_argument("--exposure", default=None, metavar="E",
                        help="as for 'hradviz render' (default automatic)")
    parser.add_argument("--no-overlays", dest="overlays", action="store_false",
                        help="do not draw the importance sources")
    parser.add_argument("--links", type=int, default=TOP_LINKS, metavar="N",
                        help=f"draw the N links of largest error (default {TOP_LINKS}; 0: none)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


def run(args):
    """Load the result, draw the figure, write the file; returns the exit status."""
    from hradviz.errors import UsageError
    from hradviz.figures import check_output, figure, save_figure
    from hradviz.results import load_result

    size = parse_size(args.size)
    exposure = parse_exposure(args.exposure)
    if args.links < 0:
        raise UsageError(f"--links must be >= 0, not {args.links}")
    out = check_output(args.out)
    result = load_result(args.dir)
    fig = figure(result, size=size, camera=args.camera, exposure=exposure,
                 overlays=args.overlays, links=args.links, progress=not args.quiet)
    print(f"wrote {save_figure(fig, out)}")
    return 0
