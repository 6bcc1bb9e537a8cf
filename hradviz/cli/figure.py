"""``hradviz figure DIR --out FILE``: a 2x2 figure of a solution for a paper."""
from __future__ import annotations

from .render import RASTER, VECTOR, output_path, parse_size, save


def add_parser(subparsers):
    """Register the ``figure`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "figure", help="a 2x2 figure: radiance, importance, refinement, link error",
        description="Draw four linked panels of the solution in DIR from one camera: radiance, "
                    "importance, the refinement mesh and the link error (without importance "
                    "fields: radiance, level, element area, irradiance) and write them to "
                    f"FILE ({', '.join(RASTER + VECTOR)}). The file is written under a "
                    "temporary name and renamed once complete.")
    parser.add_argument("dir", help="result folder: solution.vtp and stats.json")
    parser.add_argument("--out", required=True, help="output image file")
    parser.add_argument("--size", default="1200x1200", metavar="WxH",
                        help="size of the whole figure in pixels (default 1200x1200)")
    parser.add_argument("--camera", default=None,
                        help="camera to view from, as for 'hradviz render'")
    parser.set_defaults(run=run)


def run(args):
    """Load the result, draw the figure, write the image; returns the exit status."""
    import pyvista as pv

    from hradviz.plotting import figure
    from hradviz.results import load_result

    width, height = parse_size(args.size)
    out = output_path(args.out)
    result = load_result(args.dir)
    before, pv.OFF_SCREEN = pv.OFF_SCREEN, True
    try:
        plotter = figure(result, size_per_panel=(width // 2, height // 2), camera=args.camera)
    finally:
        pv.OFF_SCREEN = before
    print(f"wrote {save(plotter, out)}")
    return 0
