"""Importance-driven refinement (Smits et al. 1992) against plain HR on the museum.

For the museum's two importance sources, the object "sculpture" and the camera
"visitor":

1. the truth per source: the sensor path-traced (``hradviz.reference``, which
   runs ``solver.path_tracing`` to a relative standard error of ``--ref-stderr``
   after a pilot, and keeps it in ``--work`` for the next run), the scene's exact
   diffuse model with no element, link or cluster in it; ``hr`` without
   clusters at a small tolerance is solved as a check (BF refinement refines by
   power, so it leaves a small object such as the sculpture coarse even there);
2. tolerance sweeps of ``hr`` and of ``importance`` (``importance=(name,)``),
   recording links, wall time (``stats["time_s"]["total"]``), rays, the sensor
   error ``|mean_RGB sensor - reference| / reference`` (the sensor the final
   gather, ``gathered``, where the solve has one, else ``direct``) and the solver's own
   ``error_estimate`` over that error (>= 1 where it bounds it);
3. the links and time each method needs for a 2% sensor error, interpolated
   log-log between the two sweep points that bracket it, and the ratios
   hr / importance, beside the fraction of the surface area that is important
   (object: leaves with direct importance > 0; camera: leaves whose importance is
   above 1% of its maximum, on the finest importance solution).

HR does not use the importance sources to refine, so one HR solve per tolerance
measures both sensors (it is run with ``importance=("sculpture", "visitor")``).
Its ``time_s.total`` stops before the sensors are evaluated; its ``rays`` include
the camera's sensor rays.

Run from the repository root::

    python benchmarks/bench_importance.py [--quick] [--json out.json]

prints a markdown report (append it to docs/importance.md by hand or with
``--append docs/importance.md``).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import solver  # noqa: E402

SCENE = ROOT / "data" / "museum.toml"
SOURCES = ("sculpture", "visitor")
TARGET = 0.02
ALSO = 0.01   # a second, tighter target printed beside the requested one

# from tol 1 (the initial links alone, 3,225 on the museum): the gathered sensors are within
# 1% of the truth from 1e-2 on with both methods, so the 1% crossings lie at coarser
# tolerances (docs/importance.md)
HR_TOLS = (1.0, 1e-1, 3e-2, 2e-2, 1e-2, 5e-3, 2e-3, 1e-3, 5e-4, 2e-4, 1e-4, 5e-5, 2e-5, 1e-5,
           5e-6)
IMP_TOLS = (1.0, 3e-1, 1e-1, 3e-2, 1e-2, 3e-3, 1e-3, 3e-4, 1e-4, 3e-5)
REF_STDERR = 0.002  # the traced references' relative standard error: a tenth of TARGET
REF_RAYS = 64   # rays per link of the check (the sweeps use the default)
CHECK_TOL = 1e-5


def run(scene, method, tol, importance, **settings):
    t0 = time.perf_counter()
    sol = solver.solve(scene, method=method, tol=tol, importance=importance, **settings)
    st = sol.stats
    row = {"method": method, "tol": tol, "importance": list(importance),
           "rays_per_link": sol.config.rays_per_link, "links": st["links"], "leaves": st["leaves"], "rays": st["rays"],
           "time_s": st["time_s"]["total"], "wall_s": round(time.perf_counter() - t0, 3),
           "passes": st["passes"], "budget_reached": st["budget_reached"],
           "peak_memory_mb": st["peak_memory_mb"],
           "direct": {n: st["sensors"][n]["direct"] for n in importance},
           # what the sensor shows: the final gather at an object's points or a camera's
           # pixels, which the solver reports beside <S, B> (docs/design.md section 13.2)
           "shown": {n: st["sensors"][n].get("gathered", st["sensors"][n]["direct"])
                     for n in importance},
           "error_estimate": {n: st["sensors"][n]["error_estimate"] for n in importance}}
    return sol, row


def sensor_error(direct, reference):
    """|RGB mean of ``direct`` - ``reference``| / ``reference`` (a float, RGB mean)."""
    return float(abs(np.mean(direct) - reference) / reference)


def shown_value(row, name):
    """(3,) list: the sensor ``name`` of a run as it shows (``direct`` in runs saved before)."""
    return row.get("shown", row["direct"])[name]


def estimate_ratio(row, name, reference):
    """The solver's error estimate over the true error of its sensor (>= 1: it bounds it)."""
    error = abs(np.mean(shown_value(row, name)) - reference)
    return float(np.mean(row["error_estimate"][name]) / error) if error else float("nan")


def important_fraction(sol):
    """Fractions of the leaf area (two-sided surfaces count both sides) that are important.

    Returns
    -------
    dict
        ``direct``: leaves with direct importance S > 0 (what the object is, or
        what the camera sees); ``one_percent``: leaves whose importance I (the
        adjoint solution, RGB mean) exceeds 1% of its maximum.
    """
    area = sol.area
    S = np.asarray(sol.fields["direct_importance"])
    S = S.mean(axis=1) if S.ndim == 2 else S
    imp = np.asarray(sol.fields["importance"])
    imp = imp.mean(axis=1) if imp.ndim == 2 else imp
    total = area.sum()
    return {"direct": float(area[S > 0].sum() / total),
            "one_percent": float(area[imp > 0.01 * imp.max()].sum() / total)}


def at_target(rows, key, target=TARGET):
    """``key`` (links or time) interpolated log-log at the 2% error crossing.

    Rows are ordered by decreasing tolerance. The crossing is taken after the last
    row whose error is above the target (later rows all meet it). Returns
    (value, note): note is "" for an interpolation, "<=" when the coarsest row
    already meets the target, ">" when no row does.
    """
    errs = [r["error"] for r in rows]
    above = [i for i, e in enumerate(errs) if e > target]
    if not above:
        return rows[0][key], "<="
    i = above[-1]
    if i == len(rows) - 1:
        return rows[-1][key], ">"
    a, b = rows[i], rows[i + 1]
    ea, eb = np.log(a["error"]), np.log(max(b["error"], 1e-12))
    t = (np.log(target) - ea) / (eb - ea)
    return float(np.exp(np.log(a[key]) + t * (np.log(b[key]) - np.log(a[key])))), ""


def fmt_value(value, note, digits=3):
    return f"{note}{value:.{digits}g}"


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ref-stderr", type=float, default=REF_STDERR,
                        help="relative standard error of the path-traced references")
    parser.add_argument("--work", type=Path, default=ROOT / "out" / "bench_importance",
                        help="where the traced references are kept for the next run")
    parser.add_argument("--ref-rays", type=int, default=REF_RAYS,
                        help="rays per link of the check run")
    parser.add_argument("--hr-tols", type=float, nargs="+", default=HR_TOLS)
    parser.add_argument("--imp-tols", type=float, nargs="+", default=IMP_TOLS)
    parser.add_argument("--check-tol", type=float, default=CHECK_TOL,
                        help="hr without clusters at this tolerance, to compare with the "
                             "references (0 to skip)")
    parser.add_argument("--json", type=Path, help="write every run here as it finishes")
    parser.add_argument("--append", type=Path, help="append the markdown report to this file")
    parser.add_argument("--from-json", type=Path, help="only print the report of saved runs")
    args = parser.parse_args(argv)

    scene = solver.load_scene(SCENE)
    kinds = {src.name: ("object" if src.over_area else "camera")
             for src in scene.importance}
    if args.from_json:
        data = json.loads(args.from_json.read_text())
    else:
        data = {"ref": None, "hr": [], "importance": {n: [] for n in SOURCES}, "fraction": {},
                "check": {}, "machine": machine()}

        def save():
            if args.json:
                args.json.write_text(json.dumps(data, indent=1))

        from hradviz.reference import traced_reference

        sources = {src.name: src for src in scene.importance}
        data["ref"] = {}
        for name in SOURCES:
            t0 = time.perf_counter()
            ref = traced_reference(scene, sources[name], 0, args.ref_stderr, args.work, False,
                                   reuse=True, say=lambda text: print(text, file=sys.stderr))
            data["ref"][name] = {"value": ref.value, "stderr": ref.stderr,
                                 "description": ref.description,
                                 "seconds": round(time.perf_counter() - t0, 1)}
        print("references done", file=sys.stderr)
        save()
        for tol in sorted(args.hr_tols, reverse=True):
            _, row = run(scene, "hr", tol, SOURCES)
            data["hr"].append(row)
            print(f"hr {tol:g}: {row['links']} links, {row['time_s']} s", file=sys.stderr)
            save()
        for name in SOURCES:
            finest = None
            for tol in sorted(args.imp_tols, reverse=True):
                sol, row = run(scene, "importance", tol, (name,))
                data["importance"][name].append(row)
                finest = sol
                print(f"importance[{name}] {tol:g}: {row['links']} links, {row['time_s']} s",
                      file=sys.stderr)
                save()
            data["fraction"][name] = important_fraction(finest)
            save()
        if args.check_tol > 0:
            _, data["check"]["hr"] = run(scene, "hr", args.check_tol, SOURCES, clusters=False,
                                         rays_per_link=args.ref_rays)
            print(f"check hr {args.check_tol:g} done", file=sys.stderr)
            save()
        data["machine_end"] = machine()
        data["command"] = " ".join([Path(sys.executable).name, *sys.argv])
        save()

    report = render(data, kinds)
    print(report)
    if args.append:
        with open(args.append, "a") as file:
            file.write(report + "\n")


def machine():
    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "system": f"{platform.system()} {platform.release()}", "git": git_state()}


def git_state():
    """HEAD and whether solver/ differs from it (read-only git calls)."""
    import subprocess
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                              capture_output=True, text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "solver"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"
    import hashlib
    digest = hashlib.sha1()
    for file in sorted((ROOT / "solver").glob("*.py")):
        digest.update(file.read_bytes())
    return (head + (" with uncommitted changes in solver/" if dirty else "")
            + f" (solver/*.py sha1 {digest.hexdigest()[:12]})")


def render(data, kinds=None):
    kinds = kinds or {"sculpture": "object", "visitor": "camera"}
    ref = data["ref"]
    out = [f"### Museum: hr vs importance at {TARGET:.0%} sensor error", ""]
    m = data.get("machine", {})
    out.append(f"Machine: {m.get('cpu', '?')}, {m.get('cores', '?')} cores (shared), "
               f"Python {m.get('python', '?')}, {m.get('system', '?')}, solver at "
               f"{m.get('git', '?')}. "
               f"Command: `{data.get('command', '?')}`.")
    out.append("")
    out.append("References, path-traced (RGB mean radiance, W/(sr m^2), and its standard "
               "error): " + "; ".join(f"{n}: {r['value']:.5g} +- {r['stderr']:.2g} "
                                      f"({r['description']})" for n, r in ref.items())
               + f". The sweeps use {data['hr'][0]['rays_per_link'] if data['hr'] else '?'} "
               "rays per link and clusters (the museum's 496 roots are more than "
               "`cluster_roots`).")
    out.append("")
    out.append("Sweeps (error = |RGB mean of the sensor - reference| / reference, the sensor "
               "the final gather where there is one, else `direct`; estimate / error: "
               "the solver's `error_estimate` over that error, >= 1 where it bounds it):")
    out.append("")
    out.append("| source | method | tol | links | leaves | rays | time (s) | error "
               "| estimate / error |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    sweeps = {}
    for name in SOURCES:
        truth = ref[name]["value"]
        hr_rows = [dict(r, error=sensor_error(shown_value(r, name), truth),
                        ratio=estimate_ratio(r, name, truth)) for r in data["hr"]]
        imp_rows = [dict(r, error=sensor_error(shown_value(r, name), truth),
                         ratio=estimate_ratio(r, name, truth))
                    for r in data["importance"][name]]
        sweeps[name] = (hr_rows, imp_rows)
        for method, rows in (("hr", hr_rows), ("importance", imp_rows)):
            for r in rows:
                out.append(f"| {name} | {method} | {r['tol']:g} | {r['links']} | {r['leaves']} "
                           f"| {r['rays']} | {r['time_s']:.2f} | {r['error']:.4f} "
                           f"| {r['ratio']:.3g} |")
    ratios = np.array([r["ratio"] for rows in sweeps.values() for part in rows for r in part])
    ratios = ratios[np.isfinite(ratios)]
    if len(ratios):
        out.append("")
        out.append(f"The error estimate bounds the true error in {int((ratios >= 1).sum())} of "
                   f"{len(ratios)} runs; estimate / error median {np.median(ratios):.3g}, "
                   f"range {ratios.min():.3g}-{ratios.max():.3g}.")
    out.append("")
    out.append(f"At {TARGET:.0%} (and {ALSO:.0%}) sensor error (log-log interpolation between the bracketing "
               "sweep points; `<=` the coarsest point already meets it, `>` no point does):")
    out.append("")
    out.append("| source | target | important area fraction | hr links | importance links "
               "| links ratio | hr time (s) | importance time (s) | time ratio |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    for name in SOURCES:
        hr_rows, imp_rows = sweeps[name]
        if not hr_rows or not imp_rows:
            continue
        frac = data["fraction"].get(name)
        if frac is None:
            shown = "?"
        elif not isinstance(frac, dict):
            shown = f"{frac:.4f}"
        elif kinds.get(name) == "object":
            shown = f"{frac['direct']:.4f} (S > 0)"
        else:
            shown = f"{frac['one_percent']:.4f} (I > 1% max; seen: {frac['direct']:.4f})"
        for target in (TARGET, ALSO):
            hl, hln = at_target(hr_rows, "links", target)
            il, iln = at_target(imp_rows, "links", target)
            ht, htn = at_target(hr_rows, "time_s", target)
            it, itn = at_target(imp_rows, "time_s", target)
            out.append(f"| {name} | {target:.0%} | {shown} "
                       f"| {fmt_value(hl, hln)} | {fmt_value(il, iln)} | {hl / il:.2f} "
                       f"| {fmt_value(ht, htn)} | {fmt_value(it, itn)} | {ht / it:.2f} |")
    if data.get("check"):
        out.append("")
        r = data["check"]["hr"]
        out.append(f"Check: `hr` without clusters at tol {r['tol']:g}, {r['rays_per_link']} rays "
                   f"per link ({r['links']} links, {r['time_s']:.1f} s), against the traced "
                   "references:")
        out.append("")
        out.append("| source | hr direct | difference from reference |")
        out.append("|---|---|---|")
        for name in SOURCES:
            out.append(f"| {name} | [{', '.join(f'{v:.5g}' for v in r['direct'][name])}] "
                       f"| {sensor_error(r['direct'][name], ref[name]['value']):.4f} |")
    end = data.get("machine_end", {}).get("git")
    if end and end != m.get("git"):
        out.append("")
        out.append(f"Note: solver/ changed on disk during the run (ended at {end}); the "
                   "running process used the modules it imported at the start.")
    return "\n".join(out)


if __name__ == "__main__":
    main()
