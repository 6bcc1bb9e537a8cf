"""``hradviz batch JOBS.toml``: many solves (and their screenshots) from one file.

JOBS.toml holds ``[[job]]`` tables::

    [[job]]
    scene = "data/cornell.toml"
    method = ["hr", "importance"]        # a list: one job per value
    tol = [1e-3, 3e-4]                   # (hr, importance; uniform takes level)
    importance = ["camera"]              # the sources of one solve; a list of lists expands
    seed = 0
    out = "out/{scene}_{method}_{tol}"   # also {level} {param} {seed} {importance} {index}
    screenshots = [{field = "radiosity", out = "radiosity.png", camera = "camera",
                    size = [800, 600]}]

Lists in ``scene``, ``method``, ``tol``, ``level`` and ``seed`` (and lists of
lists in ``importance``) expand to one job per combination; ``tol`` applies to
hr and importance, ``level`` to uniform. Relative paths are taken from the
folder of JOBS.toml; relative screenshot paths from the job's ``out`` folder.
"""
from __future__ import annotations

import itertools
import math
import string
import tomllib
from pathlib import Path

from hradviz.errors import UsageError

from .chart import add_cluster_options

JOB_KEYS = ("scene", "method", "tol", "level", "importance", "seed", "out", "screenshots",
            "name")
SHOT_KEYS = ("field", "out", "camera", "size", "edges")
PLACEHOLDERS = ("scene", "method", "tol", "level", "param", "seed", "importance", "index")


def add_parser(subparsers):
    """Register the ``batch`` subcommand on ``subparsers`` (from add_subparsers)."""
    parser = subparsers.add_parser(
        "batch", help="run the solves (and screenshots) listed in a JOBS.toml",
        description="Run every [[job]] of JOBS.toml (lists expand to one job per "
                    "combination), each solve in its own process through dask.distributed, "
                    "then its screenshots; print a summary table. Exit status 1 if any job "
                    "failed (it is in the table), 2 for a JOBS.toml that cannot be used.")
    parser.add_argument("jobs", metavar="JOBS.toml", help="the job file")
    add_cluster_options(parser)
    parser.add_argument("--dry-run", action="store_true",
                        help="print the expanded jobs' commands and stop")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


# --------------------------------------------------------------------------- reading

class _Where:
    """Builds the one-line errors: the file, the job table, the field."""

    def __init__(self, path):
        self.path = Path(path)

    def error(self, message, job=None, field=None):
        from hradviz.sweep import SweepError

        parts = [str(self.path)]
        if job is not None:
            parts.append(f"job {job + 1}")
        if field is not None:
            parts.append(f"field {field!r}")
        return SweepError(" ".join(": ".join(parts + [message]).split()))


def _as_list(value):
    return list(value) if isinstance(value, list) else [value]


def _check_values(where, k, key, values, check, what):
    if not values:
        raise where.error("is an empty list", k, key)
    for value in values:
        if not check(value):
            raise where.error(f"must be {what}, not {value!r}", k, key)


def _is_number(value):
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _screenshot(where, k, n, record):
    from hradviz.sweep import Screenshot

    field = f"screenshots[{n}]"
    if not isinstance(record, dict):
        raise where.error("must be a table like {field = \"radiosity\", out = \"x.png\"}", k,
                          field)
    unknown = [key for key in record if key not in SHOT_KEYS]
    if unknown:
        raise where.error(f"unknown key {unknown[0]!r} (known: {', '.join(SHOT_KEYS)})", k,
                          f"{field}.{unknown[0]}")
    if not isinstance(record.get("out"), str) or not record["out"]:
        raise where.error("is required: the image file", k, f"{field}.out")
    from hradviz.figures import RASTER, VECTOR
    from hradviz.plotting import FIELDS

    name = record.get("field", "radiosity")
    if name not in FIELDS:
        raise where.error(f"unknown field {name!r} (choose from {', '.join(FIELDS)})", k,
                          f"{field}.field")
    if Path(record["out"]).suffix.lower() not in RASTER + VECTOR:
        raise where.error(f"unknown image format {Path(record['out']).suffix or '(none)'!r}",
                          k, f"{field}.out")
    size = record.get("size", [800, 800])
    if not (isinstance(size, list) and len(size) == 2
            and all(isinstance(s, int) and not isinstance(s, bool) and 16 <= s <= 16384
                    for s in size)):
        raise where.error(f"must be [width, height] in pixels, each 16 to 16384, not {size!r}",
                          k, f"{field}.size")
    camera = record.get("camera")
    if camera is not None and not isinstance(camera, str):
        raise where.error(f"must be a camera name, not {camera!r}", k, f"{field}.camera")
    edges = record.get("edges", False)
    if not isinstance(edges, bool):
        raise where.error(f"must be true or false, not {edges!r}", k, f"{field}.edges")
    return Screenshot(out=record["out"], field=name, camera=camera, size=tuple(size),
                      edges=edges)


def _template(where, k, key, text, values):
    """``text.format(**values)``, with a one-line error for an unknown placeholder."""
    try:
        names = [name for _, name, _, _ in string.Formatter().parse(text) if name is not None]
    except ValueError as error:
        raise where.error(f"bad template {text!r}: {error}", k, key) from None
    for name in names:
        if name not in PLACEHOLDERS:
            raise where.error(f"unknown placeholder {{{name}}} in {text!r} (known: "
                              + ", ".join(f"{{{p}}}" for p in PLACEHOLDERS) + ")", k, key)
    return text.format(**values)


def _fmt_tol(tol):
    return "default" if tol is None else f"{tol:g}"


def default_label(scene, method, kind, value, seed, selection, show_seed, show_sources):
    """A job's name in the summary: scene, method, parameter (and seed, sources if they vary)."""
    parts = [Path(scene).stem, method, kind,
             "default" if value is None else f"{value:g}" if kind == "tol" else str(value)]
    if show_seed:
        parts += ["seed", str(seed)]
    if show_sources:
        parts.append("[" + ",".join(selection or ("all",)) + "]")
    return " ".join(parts)


def expand_job(where, k, table, base):
    """The Jobs one ``[[job]]`` table stands for (the cartesian product of its lists)."""
    from solver.config import METHODS

    from hradviz.sweep import Job

    if not isinstance(table, dict):
        raise where.error("must be a table ([[job]])", k)
    unknown = [key for key in table if key not in JOB_KEYS]
    if unknown:
        raise where.error(f"unknown key {unknown[0]!r} (known: {', '.join(JOB_KEYS)})", k,
                          unknown[0])
    for key in ("scene", "out"):
        if key not in table:
            raise where.error("is required", k, key)
    scenes = _as_list(table["scene"])
    _check_values(where, k, "scene", scenes, lambda v: isinstance(v, str) and v, "a file name")
    methods = _as_list(table.get("method", "hr"))
    _check_values(where, k, "method", methods, lambda v: v in METHODS,
                  f"one of {', '.join(METHODS)}")
    tols = _as_list(table.get("tol", [None]))
    _check_values(where, k, "tol", tols,
                  lambda v: v is None or (_is_number(v) and v > 0 and math.isfinite(v)),
                  "a positive number")
    levels = _as_list(table.get("level", [None]))
    _check_values(where, k, "level", levels,
                  lambda v: v is None or (isinstance(v, int) and not isinstance(v, bool)
                                          and v >= 0), "a whole number >= 0")
    seeds = _as_list(table.get("seed", 0))
    _check_values(where, k, "seed", seeds,
                  lambda v: isinstance(v, int) and not isinstance(v, bool), "a whole number")
    importance = table.get("importance")
    if importance is None:
        selections = [None]
    elif isinstance(importance, str):
        selections = [(importance,)]
    elif isinstance(importance, list) and all(isinstance(v, str) for v in importance):
        selections = [tuple(importance)] if importance else [None]
    elif isinstance(importance, list) and all(
            isinstance(v, list) and v and all(isinstance(n, str) for n in v) for v in importance):
        selections = [tuple(v) for v in importance]
    else:
        raise where.error("must be a source name, a list of names, or a list of such lists, "
                          f"not {importance!r}", k, "importance")
    if not isinstance(table["out"], str) or not table["out"]:
        raise where.error("must be a folder name", k, "out")
    name = table.get("name", "")
    if not isinstance(name, str):
        raise where.error(f"must be a string, not {name!r}", k, "name")
    shots = table.get("screenshots", [])
    if not isinstance(shots, list):
        raise where.error("must be a list of tables", k, "screenshots")
    shots = [_screenshot(where, k, n, s) for n, s in enumerate(shots)]

    jobs = []
    for scene, method, seed, selection in itertools.product(scenes, methods, seeds, selections):
        params = ([("level", level) for level in dict.fromkeys(levels)] if method == "uniform"
                  else [("tol", tol) for tol in dict.fromkeys(tols)])
        for kind, value in params:
            tol = value if kind == "tol" else None
            level = value if kind == "level" else None
            param = (f"level{'default' if level is None else level}" if kind == "level"
                     else f"tol{_fmt_tol(tol)}")
            values = {"scene": Path(scene).stem, "method": method, "tol": _fmt_tol(tol),
                      "level": "default" if level is None else level, "param": param,
                      "seed": seed, "importance": "-".join(selection or ("all",)),
                      "index": len(base) + len(jobs) + 1}
            out = _template(where, k, "out", table["out"], values)
            shot_list = tuple(
                type(s)(out=_template(where, k, f"screenshots[{n}].out", s.out, values),
                        field=s.field, camera=s.camera, size=s.size, edges=s.edges)
                for n, s in enumerate(shots))
            label = (_template(where, k, "name", name, values) if name else
                     default_label(scene, method, kind, value, seed, selection,
                                   len(seeds) > 1, len(selections) > 1))
            jobs.append(Job(str(where.path.parent / scene), method, tol=tol, level=level,
                            importance=selection, seed=seed, out=str(where.path.parent / out),
                            screenshots=shot_list, label=label))
    return jobs


def read_jobs(path):
    """Every Job of a JOBS.toml, in file order; SweepError (one line) if it cannot be used."""
    where = _Where(path)
    try:
        with open(path, "rb") as file:
            top = tomllib.load(file)
    except tomllib.TOMLDecodeError as error:
        raise where.error(f"not valid TOML: {error}") from None
    unknown = [key for key in top if key != "job"]
    if unknown:
        raise where.error(f"unknown top-level key {unknown[0]!r} (use [[job]] tables)",
                          field=unknown[0])
    tables = top.get("job")
    if not isinstance(tables, list) or not tables:
        raise where.error("no [[job]] tables", field="job")
    jobs, owner = [], {}
    for k, table in enumerate(tables):
        for job in expand_job(where, k, table, jobs):
            out = str(Path(job.out).resolve())
            if out in owner:
                raise where.error(
                    f"{job.out!r} is the output folder of two jobs (job {owner[out] + 1} too); "
                    "put {method}, {tol}, {level} or {param} in it", k, "out")
            owner[out] = k
            jobs.append(job)
    return jobs


# --------------------------------------------------------------------------- the command

def summary(rows):
    """The summary table: one line per job, failures included with their message."""
    head = ["#", "job", "links", "time s", "peak MB", "sensors", "shots", "status"]
    lines = []
    for n, r in enumerate(rows, 1):
        sensors = ", ".join(f"{name} {sum(s['direct']) / len(s['direct']):.5g}"
                            for name, s in (r.get("sensors") or {}).items()) or "-"
        shots = r.get("screenshots") or []
        shot_text = f"{sum(1 for s in shots if not s['error'])}/{len(shots)}" if shots else "-"
        status = "ok" if not r["error"] else f"failed ({r['exit_status']}): {r['error']}"
        lines.append([str(n), r["label"], f"{r['links']:,}" if r.get("links") else "-",
                      f"{r['time_s']:.2f}" if r.get("time_s") is not None else "-",
                      f"{r['peak_memory_mb']:.0f}" if r.get("peak_memory_mb") else "-",
                      sensors, shot_text, status])
    widths = [max(len(c) for c in column) for column in zip(head, *lines)]
    right = {0, 2, 3, 4}
    return "\n".join("  ".join(f"{c:>{w}}" if k in right else f"{c:<{w}}"
                               for k, (c, w) in enumerate(zip(cells, widths))).rstrip()
                     for cells in [head, *lines])


def run(args):
    """Read JOBS.toml, run the jobs, print the summary; 1 if any job failed."""
    from hradviz.sweep import run_jobs

    if args.workers < 1:
        raise UsageError(f"--workers must be >= 1, not {args.workers}")
    jobs = read_jobs(args.jobs)
    if args.dry_run:
        for job in jobs:
            print("hradviz " + " ".join(job.command()))
        return 0
    rows = run_jobs(jobs, scheduler=args.scheduler, workers=args.workers,
                    progress=not args.quiet, timeout=args.timeout)
    print(summary(rows))
    failed = [r for r in rows if r["error"]]
    print(f"{len(rows) - len(failed)} of {len(rows)} jobs ok" +
          (f", {len(failed)} failed" if failed else ""))
    for row in rows:
        for shot in row.get("screenshots") or []:
            if not shot["error"]:
                print(f"wrote {shot['out']}")
    return 1 if failed else 0
