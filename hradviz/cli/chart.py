"""``hradviz chart SCENE --sensor NAME --out chart.png``: error against cost, per method.

For each method a sweep of solves (uniform: subdivision levels; hr and
importance: a geometric series of tolerances around the method's default, the
default included), each in its own process through ``hradviz.sweep.run_jobs``.
Every run is compared with the truth at the sensor: by default the sensor
path-traced (``hradviz.reference``: ``solver.path_tracing``, the scene's exact
diffuse model with no elements or links) to a standard error of
``--reference-stderr``, which a pilot trace turns into a number of paths and a
time, said before the trace starts; or a solved folder (``--reference DIR``).
Measured: the relative error of the sensor's mean response ``<S, B>`` (RGB mean
of stats.json ``sensors[NAME].direct``; for a camera path the mean of its
frames', ``frames_mean``), for a camera also that of its gathered image
(``gathered``) and the RMS error of that image over the pixels relative to the
reference image's mean; and the solver's own error estimate
(``error_estimate``) against the true error. The chart has two log-log panels,
error against solve time and error against links, with the reference's
standard error as bars; the table is printed and written as CSV.

With several ``--seeds`` every point is solved once per seed and drawn as the
RMS over the seeds of its error, with the range as a bar. The reference is
traced with the first seed, except for an audience volume, whose viewer rays
the seed draws: one reference per seed, each compared with the runs of its seed.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
import platform
import sys
from pathlib import Path

import numpy as np

from hradviz.errors import UsageError

from .solve import add_camera, add_camera_options, camera_arguments, option_camera

#: The CSV columns, in order.
COLUMNS = ("role", "method", "parameter", "value", "seed", "default", "time_s", "process_s",
           "peak_memory_mb", "links", "leaves", "rays", "sensor_value", "sensor_error",
           "reference_value", "reference_stderr", "error_estimate", "estimate_ratio",
           "gathered_value", "gathered_error", "image_rms_error", "budget_reached",
           "exit_status", "error", "solver", "out")
#: Line colours per method (colour-blind safe: Okabe-Ito).
COLORS = {"uniform": "#555555", "hr": "#0072B2", "importance": "#D55E00"}
MARKERS = {"uniform": "s", "hr": "o", "importance": "^"}
#: The path-traced reference's standard error, relative, unless told otherwise: well
#: below the 0.5% the acceptance asks of the solver at a tenth of its default tolerance.
REFERENCE_STDERR = 0.002
#: Error bars span this many of the reference's standard errors either side.
SIGMAS = 2.0
CHART_SUFFIXES = (".png", ".pdf", ".svg")


def add_parser(subparsers):
    """Register the ``chart`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "chart", help="accuracy against cost of the methods at a sensor",
        description="Sweep each method over its parameter (uniform: --levels; hr and "
                    "importance: tolerances around the method's default, the default "
                    "included), solve every point in its own process (dask.distributed), "
                    "and chart the error at the sensor against solve time and against "
                    "links, relative to the path-traced sensor (or a solution folder). "
                    "Prints the table and writes it as CSV. Exit status 1 if a run failed "
                    "(it stays in the table).")
    parser.add_argument("scene", help="scene file: .toml, .obj with its .mtl, or .mgf")
    parser.add_argument("--sensor", required=True,
                        help="importance source the error is measured at (camera, path, "
                             "volume or object; also the camera of --eye and --target)")
    parser.add_argument("--methods", default="uniform,hr,importance",
                        help="comma-separated methods to sweep (default uniform,hr,importance)")
    parser.add_argument("--out", required=True, help="chart file (.png, .pdf or .svg)")
    parser.add_argument("--csv", default=None,
                        help="table file (default: --out with the suffix .csv)")
    parser.add_argument("--reference", default=None, metavar="DIR",
                        help="a solved folder (stats.json with the sensor, and for a camera "
                             "image_NAME.npy) to measure against; default: the sensor "
                             "path-traced (solver.path_tracing)")
    parser.add_argument("--reference-stderr", type=_positive_float, default=REFERENCE_STDERR,
                        metavar="F",
                        help="the path-traced reference's relative standard error; a pilot "
                             "trace says how many paths and how long that takes before the "
                             f"trace starts (default {REFERENCE_STDERR:g})")
    parser.add_argument("--levels", default="0,1,2,3",
                        help="comma-separated subdivision levels for uniform (default 0,1,2,3)")
    parser.add_argument("--tols", nargs="+", default=None, metavar="[METHOD=]T,T,...",
                        help="tolerances: 'T,T,...' for every tolerance method or "
                             "'hr=T,T,...' 'importance=T,T,...'; default: the method's default "
                             "times ratio**k for k = -steps..steps")
    parser.add_argument("--steps", type=int, default=2,
                        help="default tolerance series: points on each side of the default "
                             "(default 2)")
    parser.add_argument("--ratio", type=_positive_float, default=math.sqrt(10.0),
                        help="default tolerance series: ratio of neighbouring tolerances "
                             "(default sqrt(10))")
    parser.add_argument("--seeds", "--seed", default="0", metavar="S,S,...",
                        help="visibility seeds: every point is solved once per seed and drawn "
                             "as the RMS over seeds of its error, with the range as a bar "
                             "(default 0; the reference uses the first)")
    parser.add_argument("--work", default=None, metavar="DIR",
                        help="folder for the solves (default out/chart_<scene>_<sensor>)")
    add_cluster_options(parser)
    parser.add_argument("--reuse", action="store_true",
                        help="take the solves already in --work (same method, tolerance, "
                             "seed and sensor) from their stats.json instead of solving "
                             "again, e.g. to redraw the chart or to extend a sweep")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_camera_options(parser)
    parser.set_defaults(run=run)


def add_cluster_options(parser):
    """--scheduler, --workers and --timeout, shared by ``chart`` and ``batch``."""
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="a running dask scheduler (default: a local cluster)")
    parser.add_argument("--workers", type=int, default=2,
                        help="solves at a time on the local cluster (default 2)")
    parser.add_argument("--timeout", type=_positive_float, default=None, metavar="S",
                        help="seconds after which a solve is stopped and reported failed")


def _positive_float(text):
    import argparse

    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0 and math.isfinite(value)):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return value


# --------------------------------------------------------------------------- the sweep

def parse_list(text, kind, what):
    """``"a,b,c"`` -> [kind(a), ...]; UsageError naming ``what`` otherwise."""
    try:
        values = [kind(part) for part in text.split(",") if part.strip()]
    except ValueError:
        values = []
    if not values:
        raise UsageError(f"{what} must be a comma-separated list of numbers, not {text!r}")
    return values


def tolerance_series(default, steps=2, ratio=math.sqrt(10.0)):
    """``default * ratio**k`` for k = steps..-steps: coarse to fine, the default in the middle.

    Examples
    --------
    >>> [f"{t:.3g}" for t in tolerance_series(1e-3, 1, 10.0)]
    ['0.01', '0.001', '0.0001']
    """
    return [default * ratio ** k for k in range(steps, -steps - 1, -1)]


def sweep_parameters(args, methods):
    """Method -> list of levels (uniform) or tolerances (hr, importance), coarse to fine."""
    from solver.config import DEFAULT_TOL

    levels = parse_list(args.levels, int, "--levels")
    if any(level < 0 for level in levels):
        raise UsageError(f"--levels must be >= 0, not {args.levels!r}")
    explicit = {}
    for spec in args.tols or ():
        name, _, values = spec.rpartition("=")
        targets = [name] if name else [m for m in methods if m != "uniform"]
        if name and name not in ("hr", "importance"):
            raise UsageError(f"--tols {spec!r}: {name!r} is not a tolerance method "
                             "(hr or importance)")
        tols = parse_list(values, float, f"--tols {spec!r}")
        if not all(t > 0 and math.isfinite(t) for t in tols):
            raise UsageError(f"--tols {spec!r}: tolerances must be positive")
        for target in targets:
            explicit[target] = sorted(tols, reverse=True)
    if args.steps < 0:
        raise UsageError(f"--steps must be >= 0, not {args.steps}")
    return {m: sorted(levels) if m == "uniform" else
            explicit.get(m, tolerance_series(DEFAULT_TOL[m], args.steps, args.ratio))
            for m in methods}


def is_default(method, value):
    """Whether ``value`` is ``method``'s default level or tolerance."""
    from solver.config import DEFAULT_TOL, SolverConfig

    if value is None:
        return True
    if method == "uniform":
        return int(value) == SolverConfig.level
    return math.isclose(float(value), DEFAULT_TOL[method], rel_tol=1e-6)


def sweep_jobs(scene_path, sensor, parameters, work, seeds=(0,), options=()):
    """One Job per method, parameter and seed, each with its own folder under ``work``
    (``options``: further ``hradviz solve`` arguments of every job)."""
    from hradviz.sweep import Job

    options = tuple(options)
    jobs = []
    for method, values in parameters.items():
        for value in values:
            for seed in seeds:
                tail = f"_seed{seed}" if len(seeds) > 1 else ""
                label_tail = f" seed {seed}" if len(seeds) > 1 else ""
                if method == "uniform":
                    jobs.append(Job(scene_path, method, level=int(value), importance=(sensor,),
                                    seed=seed, options=options,
                                    out=str(Path(work) / f"uniform_level{int(value)}{tail}"),
                                    label=f"uniform level {int(value)}{label_tail}"))
                else:
                    jobs.append(Job(scene_path, method, tol=float(value), importance=(sensor,),
                                    seed=seed, options=options,
                                    out=str(Path(work) / f"{method}_tol{value:.3g}{tail}"),
                                    label=f"{method} tol {value:.3g}{label_tail}"))
    return jobs


# --------------------------------------------------------------------------- errors

def sensor_value(sensors, sensor, key="direct"):
    """RGB mean of ``sensors[sensor][key]``, or NaN when absent.

    ``key`` "direct" is the sensor's ``<S, B>``, except for a camera path,
    whose ``frames_mean`` (the mean of its frames' ``<S, B>``) is the value
    of what it shows; "gathered" is the final gather (a camera's, an object's,
    a camera path's), "error_estimate" the solver's estimate of the error of
    ``<S, B>``.
    """
    record = (sensors or {}).get(sensor) or {}
    if key == "direct" and "frames_mean" in record:
        key = "frames_mean"
    return float(np.mean(record[key])) if key in record else float("nan")


def load_image(folder, sensor):
    """The (h, w, 3) image_<sensor>.npy of a solved folder, or None."""
    path = Path(folder) / f"image_{sensor}.npy"
    return np.load(path) if path.is_file() else None


def image_rms_error(image, reference):
    """RMS over pixels and channels of ``image - reference``, over the reference's mean."""
    if image is None or reference is None or image.shape != reference.shape:
        return float("nan")
    scale = float(np.mean(reference))
    rms = float(np.sqrt(np.mean((image - reference) ** 2)))
    return rms / scale if scale > 0 else float("nan")


class Reference:
    """A solved folder the runs are compared with: the sensor value, the camera image,
    a description; as exact as the solve (no standard error is known)."""

    stderr = relative_stderr = 0.0
    noise = math.nan

    def __init__(self, folder, stats, sensor, description, row=None):
        self.folder, self.stats, self.row = Path(folder), stats, row
        self.value = sensor_value(stats.get("sensors"), sensor)
        self.image = load_image(folder, sensor)
        self.description = description
        try:
            self.solver = json.loads((self.folder / "sweep.json").read_text()).get("solver")
        except (OSError, ValueError, AttributeError):
            self.solver = None  # solved by hand: the solver version is not known

    @classmethod
    def from_folder(cls, folder, scene, sensor):
        """A solved folder given with ``--reference``; SweepError if it cannot be used."""
        from hradviz.sweep import SweepError

        path = Path(folder) / "stats.json"
        try:
            stats = json.loads(path.read_text())
        except FileNotFoundError:
            raise SweepError(f"{path}: no such file (--reference must be a folder written "
                             "by 'hradviz solve')") from None
        except ValueError as error:
            raise SweepError(f"{path}: not valid JSON: {error}") from None
        if stats.get("scene") != scene.name:
            raise SweepError(f"{path}: the reference solves scene {stats.get('scene')!r}, "
                             f"not {scene.name!r}")
        if sensor not in stats.get("sensors", {}):
            raise SweepError(f"{path}: no sensor {sensor!r} in the reference (solve it with "
                             f"--importance {sensor})")
        tol = stats.get("tol")
        desc = (f"{folder} ({stats.get('method')}, tol {'-' if tol is None else f'{tol:.3g}'}, "
                f"{stats.get('links', 0):,} links)")
        return cls(folder, stats, sensor, desc)


def reference_row(reference, sensor):
    """The CSV/table row of a ``--reference`` folder, from its stats.json."""
    stats = reference.stats
    method = stats.get("method", "")
    return {"role": "reference", "method": method,
            "parameter": "level" if method == "uniform" else "tol",
            "value": None if method == "uniform" else stats.get("tol"),
            "seed": stats.get("seed"), "default": False,
            "time_s": stats.get("time_s", {}).get("total"), "process_s": None,
            "peak_memory_mb": stats.get("peak_memory_mb"), "links": stats.get("links"),
            "leaves": stats.get("leaves"), "rays": stats.get("rays"),
            "sensor_value": reference.value, "sensor_error": 0.0,
            "reference_value": reference.value, "reference_stderr": 0.0,
            "error_estimate": relative(sensor_value(stats.get("sensors"), sensor,
                                                    "error_estimate"), reference.value),
            "estimate_ratio": math.nan,
            "gathered_value": sensor_value(stats.get("sensors"), sensor, "gathered"),
            "gathered_error": math.nan,
            "image_rms_error": 0.0 if reference.image is not None else float("nan"),
            "budget_reached": stats.get("budget_reached"), "exit_status": 0, "error": "",
            "solver": reference.solver, "out": str(reference.folder), "reused": False}


def relative(value, reference):
    """``value / |reference|``, NaN for a zero reference."""
    return value / abs(reference) if reference else math.nan


def chart_row(row, sensor, reference, role="sweep"):
    """One CSV/table row of a sweep run: its cost and its errors against ``reference``.

    ``estimate_ratio`` is the solver's ``error_estimate`` over the true error
    of ``<S, B>``: >= 1 where the estimate bounds it.
    """
    sensors = row.get("sensors") if not row["error"] else None
    value = sensor_value(sensors, sensor)
    error = relative(abs(value - reference.value), reference.value)
    estimate = sensor_value(sensors, sensor, "error_estimate")
    gathered = sensor_value(sensors, sensor, "gathered")
    image = load_image(row["out"], sensor) if not row["error"] else None
    return {"role": role, "method": row["method"], "parameter": row["parameter"],
            "value": row["value"], "seed": row["seed"],
            "default": is_default(row["method"], row["value"]),
            "time_s": row.get("time_s"), "process_s": row.get("process_s"),
            "peak_memory_mb": row.get("peak_memory_mb"), "links": row.get("links"),
            "leaves": row.get("leaves"), "rays": row.get("rays"), "sensor_value": value,
            "sensor_error": error, "reference_value": reference.value,
            "reference_stderr": reference.relative_stderr,
            "error_estimate": relative(estimate, reference.value),
            "estimate_ratio": estimate / abs(value - reference.value)
            if value != reference.value else math.nan,
            "gathered_value": gathered,
            "gathered_error": relative(abs(gathered - reference.value), reference.value),
            "image_rms_error": image_rms_error(image, reference.image),
            "budget_reached": row.get("budget_reached"), "exit_status": row["exit_status"],
            "error": row["error"] or "", "solver": row.get("solver"), "out": row["out"],
            "reused": row.get("reused", False)}


# --------------------------------------------------------------------------- output

def _fmt(value, spec):
    if value is None or value == "" or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return format(value, spec)


def table(rows, is_camera):
    """The rows as fixed-width text for the terminal."""
    seeds = len({r["seed"] for r in rows}) > 1
    head = ["method", "parameter"] + (["seed"] if seeds else []) + [
        "time s", "peak MB", "links", "rays", "sensor", "rel. error", "estimate",
        "est./err."] + (["gathered err."] if is_camera or gathers(rows) else []) + (
        ["image RMS"] if is_camera else []) + ["status"]
    lines = []
    for r in rows:
        value = (f"level {r['value']}" if r["parameter"] == "level" else
                 f"tol {_fmt(r['value'], '.3g')}")
        if r["default"]:
            value += " *"
        status = ("ok" if not r["error"] else f"failed ({r['exit_status']}): {r['error']}")
        if r.get("reused"):
            status += " (reused)"
        if r["budget_reached"]:
            status += ", budget reached"
        cells = [r["method"] if r["role"] == "sweep" else "reference", value] + (
            [str(r["seed"])] if seeds else []) + [
                 _fmt(r["time_s"], ".2f"), _fmt(r["peak_memory_mb"], ".0f"),
                 _fmt(r["links"], ","), _fmt(r["rays"], ","), _fmt(r["sensor_value"], ".5g"),
                 _fmt(r["sensor_error"], ".2e"), _fmt(r["error_estimate"], ".2e"),
                 _fmt(r["estimate_ratio"], ".3g")]
        cells += ([_fmt(r["gathered_error"], ".2e")] if is_camera or gathers(rows) else []) + (
            [_fmt(r["image_rms_error"], ".2e")] if is_camera else [])
        lines.append(cells + [status])
    widths = [max(len(str(c)) for c in column) for column in zip(head, *lines)]
    out = ["  ".join(f"{c:<{w}}" if k in (0, 1, len(head) - 1) else f"{c:>{w}}"
                     for k, (c, w) in enumerate(zip(cells, widths))).rstrip()
           for cells in [head, *lines]]
    return "\n".join(out + ["(* the method's default setting; errors relative to the "
                            "reference; est./err.: the solver's error estimate over the true "
                            "error of <S,B>, >= 1 where it bounds it)"])


def _csv_cell(key, value):
    """A CSV field: empty for None and NaN, tolerances to 6 digits, other floats exactly."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, float):
        return f"{value:.6g}" if key == "value" else repr(value)
    return value


def csv_text(rows):
    """The rows as CSV text with the ``COLUMNS`` header; NaN and None as empty fields."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: _csv_cell(k, row[k]) for k in COLUMNS})
    return buffer.getvalue()


def write_file(path, write):
    """Write ``path`` atomically (temporary file in its folder, then a rename)."""
    from solver.solution import write_atomically

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_atomically(path.parent, {path.name: write})[path.name]


def machine():
    """``platform.processor()`` (or the machine type) and the CPU count."""
    name = platform.processor() or platform.machine() or "unknown processor"
    try:
        with open("/proc/cpuinfo") as info:
            model = next((line.split(":", 1)[1].strip() for line in info
                          if line.startswith("model name")), None)
    except OSError:
        model = None
    if model and model not in name:
        name = f"{model} ({name})"
    return f"{name}, {os.cpu_count()} CPUs"


def tick_label(value, _position=None):
    """A log-axis tick: 0.02, 5, 2k, 1M, or m x 10^e below 0.001."""
    if value <= 0:
        return ""
    if value >= 1e6:
        return f"{value / 1e6:g}M"
    if value >= 1e3:
        return f"{value / 1e3:g}k"
    if value >= 1e-3:
        return f"{value:g}"
    exponent = int(np.floor(np.log10(value) + 1e-9))
    mantissa = value / 10.0 ** exponent
    return (f"$10^{{{exponent}}}$" if abs(mantissa - 1) < 1e-6 else
            f"${mantissa:g}\\times10^{{{exponent}}}$")


def point_label(row):
    """A short label of a run's parameter: ``L2`` for a level, ``1e-03`` for a tolerance."""
    if row["parameter"] == "level":
        return f"L{row['value']}"
    return f"{row['value']:.0e}".replace("e-0", "e-").replace("e+0", "e")


def aggregate(runs, key, measure):
    """Per parameter value, in sweep order, over its seeds: the points to draw.

    Returns
    -------
    list of dict
        ``x`` (mean of ``key``), ``y`` (RMS of ``measure``), ``lo`` and ``hi``
        (its smallest and largest value), ``n`` (seeds), ``sigma`` (the largest
        relative standard error of their references), ``default``, ``label``.
    """
    points = []
    # to 6 digits, as the CSV writes them: 1e-4 * sqrt(10)**2 is 0.0010000000000000002
    same = {id(r): f"{float(r['value']):.6g}" if r["value"] is not None else None for r in runs}
    for value in dict.fromkeys(same.values()):
        group = [r for r in runs if same[id(r)] == value]
        x = np.array([float(r[key]) for r in group])
        y = np.array([float(r[measure]) for r in group])
        ok = np.isfinite(x) & np.isfinite(y)
        if not ok.any():
            continue
        sigma = [float(r.get("reference_stderr") or 0.0) for r in group]
        points.append({"x": float(x[ok].mean()), "y": float(np.sqrt(np.mean(y[ok] ** 2))),
                       "lo": float(y[ok].min()), "hi": float(y[ok].max()), "n": int(ok.sum()),
                       "sigma": max(s for s in sigma if math.isfinite(s)) if sigma else 0.0,
                       "default": group[0]["default"], "label": point_label(group[0])})
    return [p for p in points if p["x"] > 0 and p["y"] > 0]


def error_bars(points, with_reference):
    """Lower and upper ends of each point's bar: (k,) float64 each.

    The range over the seeds, widened by ``SIGMAS`` of the reference's
    relative standard errors where ``with_reference`` (a sensor error: the
    truth is known only to within them); a lower end at or below zero is cut
    at a tenth of the point's lowest error, the log scale's stand-in for
    "consistent with no error".
    """
    sigma = np.array([p["sigma"] if with_reference else 0.0 for p in points])
    lo = np.array([p["lo"] for p in points]) - SIGMAS * sigma
    lowest = np.array([p["lo"] if p["lo"] > 0 else p["y"] for p in points])
    return (np.where(lo > 0, lo, 0.1 * lowest),
            np.array([p["hi"] for p in points]) + SIGMAS * sigma)


def estimate_summary(rows):
    """How often the solver's error estimate bounded the true error of ``<S, B>``: str."""
    ratio = np.array([float(r["estimate_ratio"]) for r in rows
                      if r["role"] == "sweep" and not r["error"]], float)
    ratio = ratio[np.isfinite(ratio)]
    if not len(ratio):
        return "No run has an error estimate to compare"
    return (f"The solver's error estimate bounds the true error of <S,B> in "
            f"{int((ratio >= 1).sum())} of {len(ratio)} runs (estimate / error: median "
            f"{np.median(ratio):.3g}, range {ratio.min():.3g}-{ratio.max():.3g})")


def gathers(rows):
    """Whether any run has a final-gathered sensor (an object's or a volume's, too)."""
    return any(math.isfinite(float(r["gathered_error"])) for r in rows
               if r["gathered_error"] not in (None, ""))


def draw(rows, sensor, is_camera, caption, out):
    """The two log-log panels, error against time and against links, written to ``out``."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    fig = Figure(figsize=(11.0, 6.0), dpi=130)
    axes = fig.subplots(1, 2)
    fig.subplots_adjust(left=0.07, right=0.985, top=0.84, bottom=0.25, wspace=0.22)
    measures = [("sensor_error", "-", f"mean response <S,B> of '{sensor}'")]
    if is_camera or gathers(rows):
        measures.append(("gathered_error", ":", "gathered image's mean" if is_camera else
                         "final gather at its points"))
    if is_camera:
        measures.append(("image_rms_error", "--", "gathered image's RMS over pixels"))
    sweep = [r for r in rows if r["role"] == "sweep" and not r["error"]]
    methods = list(dict.fromkeys(r["method"] for r in sweep))
    for ax, key, label in [(axes[0], "time_s", "solve wall time, s (stats.json time_s.total)"),
                           (axes[1], "links", "links")]:
        xs, ys = [], []
        for method in methods:
            # in sweep order, coarse to fine: the line is the method's convergence path
            runs = [r for r in sweep if r["method"] == method]
            color = COLORS.get(method)
            for measure, style, _ in measures:
                points = aggregate(runs, key, measure)
                if not points:
                    continue
                x = np.array([p["x"] for p in points])
                y = np.array([p["y"] for p in points])
                ax.plot(x, y, style, color=color, marker=MARKERS.get(method), markersize=5,
                        linewidth=1.6 if style == "-" else 1.2,
                        alpha=1.0 if style == "-" else 0.75)
                lo, hi = error_bars(points, measure != "image_rms_error")
                bar = (lo < y) | (hi > y)
                if bar.any():
                    ax.errorbar(x[bar], y[bar], yerr=[(y - lo)[bar], (hi - y)[bar]],
                                fmt="none", ecolor=color, elinewidth=0.9, capsize=2.5,
                                alpha=0.8 if style == "-" else 0.5)
                xs.append(x)
                ys += [lo, hi]
                for p in points:
                    if style == "-":
                        ax.annotate(p["label"], (p["x"], p["y"]), xytext=(4, 4),
                                    textcoords="offset points", fontsize=7, color=color)
                    if p["default"]:
                        ax.plot([p["x"]], [p["y"]], linestyle="none", marker="o",
                                markersize=13, markerfacecolor="none", markeredgecolor=color,
                                markeredgewidth=1.6)
        if xs:
            for axis, scale, values in ((ax.xaxis, ax.set_xscale, np.concatenate(xs)),
                                        (ax.yaxis, ax.set_yscale, np.concatenate(ys))):
                scale("log")
                decades = np.log10(values.max() / values.min())
                subs = (1.0,) if decades > 2.5 else (1.0, 2.0, 5.0)
                axis.set_major_locator(LogLocator(base=10.0, subs=subs))
                axis.set_major_formatter(FuncFormatter(tick_label))
                axis.set_minor_formatter(NullFormatter())
        floor = max((float(r.get("reference_stderr") or 0.0) for r in sweep), default=0.0)
        if floor > 0:
            ax.axhline(SIGMAS * floor, color="black", linestyle="-.", linewidth=0.8, alpha=0.6)
        ax.set_xlabel(label)
        ax.set_ylabel("relative error against the reference")
        ax.grid(True, which="major", alpha=0.35)
        ax.grid(True, which="minor", alpha=0.12)
    axes[0].set_title("error against solve time", fontsize=11)
    axes[1].set_title("error against links", fontsize=11)
    handles = [Line2D([], [], color=COLORS.get(m), marker=MARKERS.get(m), label=m)
               for m in methods]
    handles += [Line2D([], [], color="black", linestyle=style, label=text)
                for _, style, text in measures] if len(measures) > 1 else []
    handles.append(Line2D([], [], linestyle="none", marker="o", markersize=11,
                          markerfacecolor="none", markeredgecolor="black",
                          label="default tolerance / level"))
    if any(float(r.get("reference_stderr") or 0.0) > 0 for r in sweep):
        handles.append(Line2D([], [], color="black", linestyle="-.", linewidth=0.8,
                              label=f"{SIGMAS:g} reference standard errors"))
    fig.suptitle(caption[0], fontsize=12, y=0.975)
    fig.legend(handles=handles, fontsize=8.5, loc="upper center", bbox_to_anchor=(0.5, 0.945),
               ncols=len(handles), frameon=False, handlelength=2.4, columnspacing=1.6)
    fig.text(0.5, 0.14, "\n".join(caption[1:]), ha="center", va="top", fontsize=8.5,
             wrap=True)
    return write_file(out, lambda path: fig.savefig(path, bbox_inches="tight", pad_inches=0.15))


# --------------------------------------------------------------------------- the command

def run(args):
    """Sweep, compare with the reference, print the table, write the CSV and the chart."""
    from solver.scene_loader import load_scene
    from solver.config import METHODS

    from hradviz.reference import traced_reference
    from hradviz.sweep import run_jobs

    out = Path(args.out)
    if out.suffix.lower() not in CHART_SUFFIXES:
        raise UsageError(f"{out}: the chart must be one of {', '.join(CHART_SUFFIXES)}")
    csv_path = Path(args.csv) if args.csv else out.with_suffix(".csv")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise UsageError(f"--methods: unknown method {unknown[0] if unknown else '(none)'!r} "
                         f"(choose from {', '.join(METHODS)})")
    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, not {args.workers}")
    camera = option_camera(args)
    scene = add_camera(load_scene(args.scene), camera)
    options = tuple(camera_arguments(args))
    sources = {src.name: src for src in scene.importance}
    if args.sensor not in sources:
        raise UsageError(f"{args.scene}: no importance source named {args.sensor!r} (the "
                         f"scene has {', '.join(sources) or 'none'})")
    is_camera, per_seed = sources[args.sensor].makes_image, sources[args.sensor].seeded
    parameters = sweep_parameters(args, methods)
    work = (Path(args.work) if args.work else
            Path("out") / f"chart_{Path(args.scene).stem}_{args.sensor}")
    seeds = list(dict.fromkeys(parse_list(args.seeds, int, "--seeds")))
    jobs = sweep_jobs(args.scene, args.sensor, parameters, work, seeds, options)

    if args.reference is not None:
        given = Reference.from_folder(args.reference, scene, args.sensor)
        references = {seed: given for seed in seeds}
        if per_seed and any(s != given.stats.get("seed") for s in seeds):
            given.description += (f", seed {given.stats.get('seed')}: runs of other seeds "
                                  "also differ by the sensor's own samples")
    else:
        # An audience volume's viewer rays are drawn with the seed: the sensor itself
        # differs from seed to seed (the 20,000 viewers of data/theater.toml move <S,B>
        # by ~2%), so each seed gets its own reference. Cameras, paths and objects do
        # not depend on the seed: one reference, and the seeds' spread is the solver's.
        ref_seeds = seeds if per_seed else seeds[:1]
        by_seed = {seed: traced_reference(scene, sources[args.sensor], seed,
                                          args.reference_stderr, work, per_seed, args.reuse)
                   for seed in ref_seeds}
        references = {seed: by_seed.get(seed, by_seed[seeds[0]]) for seed in seeds}
        if len(ref_seeds) > 1:
            references[seeds[0]].description += ", traced for each seed's viewers"
    reference = references[seeds[0]]
    rows = run_jobs(jobs, scheduler=args.scheduler, workers=args.workers,
                    progress=not args.quiet, timeout=args.timeout, reuse=args.reuse)

    results = [chart_row(r, args.sensor, references[r["seed"]]) for r in rows]
    if args.reference is not None:
        results.append(reference_row(reference, args.sensor))
    failed = sum(1 for r in results if r["error"])
    print(table(results, is_camera))
    polygons = sum(len(s.faces) for s in scene.surfaces)
    kind = sources[args.sensor].label
    caption = [
        f"{scene.name}: error at {kind} '{args.sensor}' against cost",
        f"Scene: {polygons:,} input polygons on {len(scene.surfaces)} surfaces. "
        f"Reference: {reference.description}. Error: |<S,B> - ref| / ref of the RGB-mean "
        "sensor response" + (", of the gathered image's mean (dotted), and the RMS of the "
                             "gathered image's pixel differences over the reference image's "
                             "mean (dashed"
                             + (f"; the reference image's own noise is {reference.noise:.2g}"
                                if math.isfinite(reference.noise) else "") + ")"
                             if is_camera else
                             ", and of the final gather at its points (dotted)"
                             if gathers(results) else "")
        + (f"; bars: {SIGMAS:g} reference standard errors" if reference.stderr else "")
        + f". {estimate_summary(results)}.",
        f"Machine: {machine()}; "
        + (("one solve at a time" if args.workers == 1 else f"{args.workers} solves at a time")
           if args.scheduler is None else
           f"solves on the dask cluster at {args.scheduler}")
        + ", each in its own process; "
        + (f"seed {seeds[0]}." if len(seeds) == 1 else
           f"{len(seeds)} seeds ({', '.join(map(str, seeds))}): points are the RMS over the "
           "seeds of the error, bars its range (widened by the reference's), time and links "
           "their means.")
        + (f" {failed} run(s) failed and are not drawn." if failed else ""),
    ]
    versions = {r["solver"] for r in results if r["solver"]}
    if len(versions) > 1 or any("changed" in v for v in versions):
        note = (f"the solver's source changed while the sweep ran: {len(versions)} versions "
                "(CSV column 'solver'); the runs are not comparable")
        print(f"hradviz chart: warning: {note}", file=sys.stderr)
        caption[-1] += f" Warning: {note}."
    exact = sum(1 for r in results if r["role"] == "sweep" and r["sensor_error"] == 0)
    if exact:
        caption[-1] += (f" {exact} run(s) match the reference's sensor value exactly (zero "
                        "error: off the log scale, in the table).")
    written_csv = write_file(csv_path, lambda path: path.write_text(csv_text(results)))
    written_png = draw(results, args.sensor, is_camera, caption, out)
    print(f"reference: {reference.description}")
    print(estimate_summary(results))
    print(f"wrote {written_csv}")
    print(f"wrote {written_png}")
    return 1 if failed else 0
