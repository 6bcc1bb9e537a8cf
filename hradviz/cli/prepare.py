"""``hradviz prepare SCENE``: load a scene, prepare its geometry, say what changed per surface."""
from __future__ import annotations

from solver.prepare import prepare_scene
from solver.scene_loader import load_scene


def add_parser(subparsers):
    """Register the ``prepare`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "prepare", help="check a scene and show what geometry preparation changes",
        description="Load SCENE, validate it, clean its meshes (merge close vertices; remove "
                    "duplicate, null and folded faces and unreferenced vertices; remesh where "
                    "asked) and print one line per surface saying what changed.")
    parser.add_argument("scene", help="scene file: .toml, or .obj with its .mtl")
    parser.set_defaults(run=run)


def run(args):
    """Print one line per surface; returns the exit status 0 (errors are SceneError)."""
    _, reports = prepare_scene(load_scene(args.scene))
    for report in reports:
        print(report)
    return 0
