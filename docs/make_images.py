"""Re-make the README's pictures and the numbers it quotes: ``python docs/make_images.py``.

It runs ``hradviz demo --size 800x800`` into ``out/docs_demo`` (the four example
scenes at their demo tolerances, seed 0), copies each scene's figure into
``docs/img/demo_KIND_SCENE.png`` and its final-gather radiance into
``docs/img/radiance_SCENE.png``, draws the Cornell box's refinement pass by pass
(``hradviz animate data/cornell.toml --tol 1e-4 --size 288x288``) into
``docs/img/animate_cornell.gif``, and writes ``docs/img/numbers.json``: per scene
the leaves, links, passes and rays of the solve, and the leaves per m² (and the
count and area) of every surface, which the README and ``docs/cli.md`` quote
(``tests/test_readme_numbers.py`` checks them against this file). It also
records the demo's wall-clock time, the machine's load and the command.

The other pictures in docs/img come from the benchmarks (``benchmarks/``, with
their commands in ``docs/benchmarks.md`` and ``docs/accuracy.md``).
"""
from __future__ import annotations

import json
import os
import platform
import shutil
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
OUT = ROOT / "out" / "docs_demo"
#: The demo's picture size for the README.
SIZE = "800x800"


def surface_density(folder):
    """Per surface of a solved folder: leaves, area (m²) and leaves per m²."""
    from hradviz.results import load_result

    result = load_result(folder)
    surface = np.asarray(result.mesh.cell_data["surface"], np.int64)
    area = np.asarray(result.mesh.cell_data["area"], float)
    names = result.surface_names
    leaves = np.bincount(surface, minlength=len(names))
    total = np.bincount(surface, weights=area, minlength=len(names))
    return {name: {"leaves": int(leaves[k]), "area_m2": round(float(total[k]), 3),
                   "leaves_per_m2": round(float(leaves[k] / total[k]), 1) if total[k] else 0.0}
            for k, name in enumerate(names)}


def scene_numbers(folder):
    """The counts of one solved demo scene, from its stats.json and solution.vtp."""
    stats = json.loads((folder / "stats.json").read_text())
    return {"leaves": stats["leaves"], "links": stats["links"], "passes": stats["passes"],
            "rays": stats["rays"], "tol": stats["tol"], "surfaces": surface_density(folder)}


def main():
    """Run the demo and the animation, copy the pictures, write numbers.json."""
    from hradviz.cli import main as hradviz
    from hradviz.cli.demo import DEMOS
    from solver.solution import write_atomically

    load = os.getloadavg()[0]
    start = time.perf_counter()
    if hradviz(["demo", "--size", SIZE, "--out", str(OUT), "--quiet"]):
        sys.exit("hradviz demo failed")
    demo_s = time.perf_counter() - start
    numbers = {"command": "python docs/make_images.py", "demo": f"hradviz demo --size {SIZE}",
               "demo_s": round(demo_s, 1), "load_average": round(load, 2),
               "machine": f"{platform.machine()}, {os.cpu_count()} cores", "scenes": {}}
    for demo in DEMOS:
        folder = OUT / demo.name
        if not (folder / "stats.json").is_file():
            continue
        shutil.copyfile(folder / "figure.png", IMG / f"demo_{demo.mode}_{demo.name}.png")
        shutil.copyfile(folder / "radiance.png", IMG / f"radiance_{demo.name}.png")
        numbers["scenes"][demo.name] = scene_numbers(folder)
    if hradviz(["animate", str(ROOT / "data" / "cornell.toml"), "--tol", "1e-4", "--size",
                "288x288", "--out", str(IMG / "animate_cornell.gif"), "--quiet"]):
        sys.exit("hradviz animate failed")
    text = json.dumps(numbers, indent=2) + "\n"
    write_atomically(IMG, {"numbers.json": lambda path: path.write_text(text)})
    print(f"wrote {IMG / 'numbers.json'} (demo {demo_s:.0f} s at load {load:.2f})")


if __name__ == "__main__":
    main()
