"""Start-up of ``hradviz solve``: the import of its modules, in fresh interpreters.

For each of ``--repeat`` fresh processes: the wall time of importing
``hradviz.cli`` (everything ``hradviz solve`` loads before it reads a scene)
and, from ``python -X importtime``, the cumulative import time of each
top-level package it loads, counted where an import enters it from another
package (the packages over 20 ms, by the median; nested ones are counted again
inside those that import them). Then, in other fresh processes, the seconds and
peak resident memory of what a solve loads on top (``STAGES``): the floor
under any solve's time and memory. Times
depend on the machine's load: the load average is printed with them.

Run from the repository root::

    python benchmarks/bench_startup.py [--repeat 5]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROGRAM = ("import time; t = time.perf_counter(); import hradviz.cli; "
           "print(time.perf_counter() - t)")


def one_start():
    """(seconds to import hradviz.cli, {top-level package: cumulative import seconds})."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-X", "importtime", "-c", PROGRAM], cwd=ROOT,
                          env=env, capture_output=True, text=True, check=True)
    packages, stack = {}, []
    # "import time: self [us] | cumulative | name", children before their parent, indented
    # two spaces a level; read backwards, each line's parent is the nearest shallower one
    for line in reversed(done.stderr.splitlines()):
        parts = line.split("|")
        if len(parts) != 3 or not parts[1].strip().isdigit():
            continue
        name = parts[2].rstrip()
        depth, top = len(name) - len(name.lstrip()), name.strip().split(".")[0]
        while stack and stack[-1][0] >= depth:
            stack.pop()
        if not stack or stack[-1][1] != top:  # where the import enters this package
            packages[top] = packages.get(top, 0.0) + int(parts[1]) / 1e6
        stack.append((depth, top))
    return float(done.stdout.split()[-1]), packages


#: What a solve loads, in the order it loads it, each after the one before: the CLI,
#: pymeshlab with its plugins (every prepared surface), numba's kernels (large calls).
STAGES = (("import hradviz.cli", "import hradviz.cli"),
          ("pymeshlab and its plugins", "import pymeshlab; pymeshlab.MeshSet()"),
          ("numba (solver.compiled)", "import solver.compiled"))
STAGE_PROGRAM = """
import time
def vmhwm():
    with open('/proc/self/status') as status:
        return next(int(l.split()[1]) / 1024 for l in status if l.startswith('VmHWM:'))
for statement in {statements!r}:
    t = time.perf_counter()
    exec(statement)
    print(time.perf_counter() - t, vmhwm())
"""


def stage_costs():
    """[(seconds, peak resident MiB after it)] of each of STAGES, in one fresh process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    program = STAGE_PROGRAM.format(statements=[code for _, code in STAGES])
    done = subprocess.run([sys.executable, "-c", program], cwd=ROOT, env=env,
                          capture_output=True, text=True, check=True)
    return [tuple(map(float, line.split())) for line in done.stdout.split("\n") if line]


def main(argv=None):
    """Print the median import time and the packages that make it."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    load = os.getloadavg()
    runs = [one_start() for _ in range(args.repeat)]
    per_package = defaultdict(list)
    for _, packages in runs:
        for name, seconds in packages.items():
            per_package[name].append(seconds)
    print(f"import hradviz.cli: median {statistics.median(r[0] for r in runs):.2f} s over "
          f"{args.repeat} fresh processes (each: "
          + ", ".join(f"{r[0]:.2f}" for r in runs) + " s); load average at start "
          + ", ".join(f"{v:.2f}" for v in load))
    print("| package | median cumulative import s |\n|---|---|")
    medians = {k: statistics.median(v) for k, v in per_package.items()}
    for name, seconds in sorted(medians.items(), key=lambda kv: -kv[1]):
        if seconds >= 0.02:
            print(f"| {name} | {seconds:.2f} |")
    stages = [stage_costs() for _ in range(args.repeat)]
    print("\nWhat a solve loads, each stage after the last, in fresh processes (no "
          "-X importtime): median seconds, and the peak resident memory (VmHWM) after it\n")
    print("| stage | median s | peak RSS after it, MiB |\n|---|---|---|")
    for i, (name, _) in enumerate(STAGES):
        print(f"| {name} | {statistics.median(run[i][0] for run in stages):.2f} | "
              f"{statistics.median(run[i][1] for run in stages):.0f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
