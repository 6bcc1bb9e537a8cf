"""What "model no more than a scene needs" saves, as ratios measured in one run.

    python benchmarks/bench_model_savings.py [--repeat N]

1. One channel instead of three when every material is grey (``grey_channels``).
2. No visibility rays between roots no occluder can come between (``shaft_test``).
3. Twice the rays only on links whose first rays were partly blocked
   (``partial_rays``), against twice the rays everywhere.

Each pair runs alternately in this process, ``--repeat`` times; the medians
and their ratios are printed as a markdown table.
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from solver import analytic, load_scene, solve  # noqa: E402


def timed(scene, **settings):
    """(wall seconds, Solution) of one solve."""
    t0 = time.perf_counter()
    solution = solve(scene, **settings)
    return time.perf_counter() - t0, solution


def compare(name, scene, base, variant, repeat, measure):
    """Run base and variant settings alternately; one table row of medians and ratios."""
    runs = {"base": [], "variant": []}
    for _ in range(repeat):
        for key, settings in (("base", base), ("variant", variant)):
            runs[key].append(timed(scene, **settings))
    row = {"case": name}
    for key in runs:
        row[f"{key}_s"] = statistics.median(t for t, _ in runs[key])
        row[f"{key}_solve_s"] = statistics.median(s.stats["time_s"]["solve"] for _, s in runs[key])
        row[f"{key}_rays"] = runs[key][0][1].stats["rays"]
        row[f"{key}_links"] = runs[key][0][1].stats["links"]
        row[f"{key}_measure"] = measure(runs[key][0][1])
    return row


def worst_surface_change(reference):
    """A measure: the largest relative change of a surface mean against ``reference``."""
    ref = {k: np.array(v["radiosity"]) for k, v in reference.stats["surfaces"].items()}

    def measure(solution):
        return max(float(np.abs(np.array(v["radiosity"]) / ref[k] - 1).max())
                   for k, v in solution.stats["surfaces"].items())
    return measure


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    cornell = replace(load_scene(ROOT / "data" / "cornell.toml"), importance=())
    grey_cornell = replace(cornell, surfaces=tuple(
        replace(s, rho=np.full(3, s.rho.mean()), E=np.full(3, s.E.mean()))
        for s in cornell.surfaces))
    furnace = analytic.furnace(0.9, hi=(1.0, 1.5, 0.7))
    reference = solve(cornell, method="hr", tol=1e-5, rays_per_link=64, seed=7)
    accuracy = worst_surface_change(reference)
    rows = [
        compare("grey Cornell box: 1 channel vs 3", grey_cornell,
                {"grey_channels": False}, {"grey_channels": True}, args.repeat,
                lambda s: s.stats["channels"]),
        compare("furnace: shaft test off vs on", furnace, {"shaft_test": False, "tol": 1e-2},
                {"shaft_test": True, "tol": 1e-2}, args.repeat, lambda s: s.stats["rays"]),
        compare("Cornell box: shaft test off vs on", cornell, {"shaft_test": False},
                {"shaft_test": True}, args.repeat, accuracy),
        compare("Cornell box: 2x rays on all links vs on partial links only", cornell,
                {"rays_per_link": 32, "partial_rays": 1}, {"rays_per_link": 16, "partial_rays": 2},
                args.repeat, accuracy),
    ]
    print(f"`python benchmarks/bench_model_savings.py --repeat {args.repeat}` on "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"{time.strftime('%Y-%m-%d')}; reference for accuracy: hr tol 1e-5, 64 rays/link, "
          f"{reference.stats['links']} links\n")
    print("| case | wall s (base / variant / ratio) | solve phase s (ratio) | rays (base / variant) "
          "| links | measure (base / variant) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['case']} | {r['base_s']:.3f} / {r['variant_s']:.3f} / "
              f"{r['base_s'] / r['variant_s']:.2f}x | {r['base_solve_s']:.4f} / "
              f"{r['variant_solve_s']:.4f} ({r['base_solve_s'] / max(r['variant_solve_s'], 1e-9):.2f}x) "
              f"| {r['base_rays']} / {r['variant_rays']} | {r['base_links']} / {r['variant_links']} "
              f"| {r['base_measure']:.4g} / {r['variant_measure']:.4g} |")
    print("\nmeasure: channels solved (grey row), rays cast (furnace row), and the worst "
          "surface-mean difference from the reference (Cornell rows).")


if __name__ == "__main__":
    main()
