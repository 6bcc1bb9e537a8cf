"""``hradviz solve SCENE --out DIR``: solve a scene and write solution.vtp and stats.json."""
from __future__ import annotations

import argparse

import numpy as np

from solver.config import SolverConfig
from solver.scene_loader import load_scene
from solver.solve import METHODS, solve


def positive(kind, least):
    """An argparse type: a number of ``kind`` no smaller than ``least``."""
    def parse(text):
        value = kind(text)
        if not value >= least:
            raise argparse.ArgumentTypeError(f"must be >= {least}, got {text}")
        return value
    return parse


def add_parser(subparsers):
    """Register the ``solve`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "solve", help="solve a scene for radiosity",
        description="Solve SCENE and write DIR/solution.vtp (one cell per leaf element) and "
                    "DIR/stats.json. Earlier files in DIR are replaced only once the new ones "
                    "are complete.")
    parser.add_argument("scene", help="scene file: .toml, or .obj with its .mtl")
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
    parser.add_argument("--seed", type=int, default=SolverConfig.seed)
    parser.add_argument("--importance", nargs="+", metavar="NAME", default=None,
                        help="importance sources to use (default: all in the scene)")
    parser.add_argument("--links-max", type=positive(int, 1), default=None,
                        help="links.vtp keeps only the N links of largest error")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


def run(args):
    """Solve, save, print a summary; returns the exit status."""
    scene = load_scene(args.scene)
    solution = solve(scene, method=args.method, tol=args.tol, level=args.level,
                     max_links=args.max_links, min_area=args.min_area,
                     rays_per_link=args.rays_per_link, seed=args.seed,
                     progress=not args.quiet,
                     importance=None if args.importance is None else tuple(args.importance))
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
        lines.append(f"  sensor {name}: <S,B> {direct:.5g}  <I,E> {adjoint:.5g}  "
                     f"error estimate {np.mean(s['error_estimate']):.3g} W/(m^2 sr)")
    width = max(len(name) for name in stats["surfaces"])
    for name, s in stats["surfaces"].items():
        rgb = " ".join(f"{v:9.4f}" for v in np.asarray(s["radiosity"]))
        lines.append(f"  {name:<{width}}  area {s['area']:8.4f} m^2  radiosity {rgb} W/m^2")
    return "\n".join(lines)
