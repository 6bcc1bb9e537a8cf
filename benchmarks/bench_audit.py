"""The energy audit of one solve (``solver.audit``): per surface and per mechanism.

Solves a scene, then prints

- per surface, the solver's mean irradiance against a path-traced one at
  area-stratified points, with its standard error, and what each mechanism
  of the method adds to that surface's irradiance in one gather of the
  solution's own radiosity (% of the traced irradiance; ``direct``: the
  emitted light alone);
- the power ledger: emitted = absorbed + escaped + onto backs - added +
  reciprocity, and per mechanism the power it adds and, with an importance
  source, how much it moves ``<S, B>`` to first order.

Run from the repository root::

    python benchmarks/bench_audit.py data/museum.toml --method importance \
        --importance sculpture [--clusters off] [--json out/audit.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from solver import load_scene, solve
from solver.audit import MECHANISMS, power_ledger, surface_audit

CLUSTERS = {"auto": None, "on": True, "off": False}


def parse(argv):
    """The command line: the scene, the solve's settings and the audit's samples."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scene", type=Path)
    parser.add_argument("--method", default="importance",
                        choices=("uniform", "hr", "importance"))
    parser.add_argument("--tol", type=float)
    parser.add_argument("--importance", help="importance source(s), comma-separated")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clusters", choices=tuple(CLUSTERS), default="auto")
    parser.add_argument("--rays", type=int, default=64, help="ledger rays per leaf")
    parser.add_argument("--points", type=int, default=2048, help="traced points per surface")
    parser.add_argument("--samples", type=int, default=4, help="paths per traced point")
    parser.add_argument("--json", type=Path, help="write the numbers here")
    return parser.parse_args(argv)


def report(names, audit, ledger):
    """The two tables as text (the channels' mean)."""
    ref = audit.traced.mean(axis=1)
    lines = ["| surface | solver H | traced H | stderr | solver/traced | "
             + " | ".join(f"{m} (direct)" for m in MECHANISMS) + " |",
             "|---" * (5 + len(MECHANISMS)) + "|"]
    for k, name in enumerate(names):
        added = [f"{100 * a:+.1f} ({100 * d:+.1f})" for a, d in zip(
            ledger.surface_added[:, k].mean(axis=1) / max(ref[k], 1e-300),
            ledger.surface_added_direct[:, k].mean(axis=1) / max(ref[k], 1e-300))]
        lines.append(f"| {name} | {audit.solver[k].mean():.4g} | {ref[k]:.4g} | "
                     f"{100 * audit.stderr[k].mean() / max(ref[k], 1e-300):.2f}% | "
                     f"{audit.solver[k].mean() / max(ref[k], 1e-300):.4f} | "
                     + " | ".join(added) + " |")
    emitted = ledger.emitted.mean()
    lines += ["", f"emitted {emitted:.5g} W = absorbed {ledger.absorbed.mean():.5g} + escaped "
              f"{ledger.escaped.mean():.5g} + onto backs {ledger.onto_backs.mean():.5g} - added "
              f"{ledger.added.sum(axis=0).mean():.5g} + reciprocity "
              f"{ledger.reciprocity.mean():.5g} (balance {ledger.balance().mean():.2g})", "",
              "| mechanism | adds (% emitted) | direct (% emitted) | moves <S,B> (%) |",
              "|---|---|---|---|"]
    for m, a, d, s in zip(MECHANISMS, ledger.added, ledger.added_direct,
                          ledger.sensor if ledger.sensor is not None else [None] * 5):
        moved = "" if s is None else f"{s.mean():.4g}"
        lines.append(f"| {m} | {100 * a.mean() / emitted:+.2f} | "
                     f"{100 * d.mean() / emitted:+.2f} | {moved} |")
    return "\n".join(lines)


def main(argv=None):
    """Solve, audit, print; exit status 0."""
    args = parse(argv)
    scene = load_scene(args.scene)
    start = time.perf_counter()
    solution = solve(scene, method=args.method, tol=args.tol, seed=args.seed,
                     clusters=CLUSTERS[args.clusters],
                     importance=tuple(args.importance.split(",")) if args.importance else None)
    solved = time.perf_counter() - start
    ledger = power_ledger(solution, rays=args.rays, seed=args.seed)
    audit = surface_audit(solution, points=args.points, samples=args.samples, seed=args.seed)
    audited = time.perf_counter() - start - solved
    names = audit.names
    print(f"{args.scene} {args.method} tol {solution.stats['tol']} seed {args.seed}: "
          f"{solution.stats['links']} links, solve {solved:.1f} s, audit {audited:.1f} s")
    sensors = solution.stats.get("sensors", {})
    if ledger.sensor is not None and len(sensors) == 1:
        direct = np.mean(next(iter(sensors.values()))["direct"])
        ledger = ledger.__class__(**{**ledger.__dict__, "sensor": 100 * ledger.sensor / direct})
    print(report(names, audit, ledger))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        tmp = args.json.with_suffix(".tmp")
        tmp.write_text(json.dumps({
            "scene": str(args.scene), "method": args.method, "tol": solution.stats["tol"],
            "seed": args.seed, "links": solution.stats["links"], "sensors": sensors,
            "surfaces": {n: {"solver": audit.solver[k].tolist(), "traced": audit.traced[k].tolist(),
                             "stderr": audit.stderr[k].tolist(),
                             "added": dict(zip(MECHANISMS, ledger.surface_added[:, k].tolist()))}
                         for k, n in enumerate(names)},
            "ledger": {f: (v.tolist() if isinstance(v, np.ndarray) else v)
                       for f, v in ledger.__dict__.items()}}, indent=1))
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
