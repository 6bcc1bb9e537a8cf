"""Many solves, each in its own process, spread over a dask.distributed cluster.

A :class:`Job` is one ``hradviz solve`` run. :func:`run_job` runs it in a fresh
subprocess (``python -m hradviz.cli solve ... --quiet --out DIR``), so that the
wall time and the peak memory its stats.json reports belong to that solve alone,
and returns one flat row of its statistics. A run that fails gives a row with
``error`` set to its one-line message and ``exit_status`` to its exit status: it
is reported, never lost, and never stops the other jobs.

:func:`run_jobs` maps ``run_job`` over a ``dask.distributed`` cluster (a local
one of worker processes by default, or a running scheduler's address) and
returns the rows in job order, with a progress bar on stderr.

Examples
--------
>>> from hradviz.sweep import Job, run_jobs
>>> jobs = [Job("data/cornell.toml", "hr", tol=t, out=f"out/hr_{t:g}") for t in (1e-3, 3e-4)]
>>> rows = run_jobs(jobs, workers=2)                                  # doctest: +SKIP
>>> [(r["tol"], r["links"], r["error"]) for r in rows]                # doctest: +SKIP
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import subprocess
import sys
import time
import uuid
from dataclasses import asdict, dataclass, replace
from pathlib import Path

from .errors import SweepError

#: The folder holding the ``hradviz`` and ``solver`` packages, put on the
#: subprocesses' PYTHONPATH so that they import this very code.
PACKAGE_ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Screenshot:
    """One ``hradviz render`` picture of a job's solution.

    Attributes
    ----------
    out : str
        Image file; a relative path is taken inside the job's output folder.
    field : str
        A field of ``hradviz.plotting.FIELDS``.
    camera : str or None
        Camera to view from (None: the first camera, else an outside view).
    size : (int, int)
        Width and height in pixels.
    edges : bool
        Draw the element mesh.
    """

    out: str
    field: str = "radiosity"
    camera: str | None = None
    size: tuple[int, int] = (800, 800)
    edges: bool = False


@dataclass(frozen=True)
class Job:
    """One solve: what ``hradviz solve`` is given.

    Attributes
    ----------
    scene : str
        Scene file.
    method : {"uniform", "hr", "importance"}
    tol : float or None
        Refinement tolerance for hr and importance (None: the method's default).
    level : int or None
        Subdivision level for uniform (None: the solver's default).
    importance : tuple of str or None
        Importance sources (sensors) to use and report; None for all of the scene's.
    seed : int
    out : str
        Output folder of the solve.
    screenshots : tuple of Screenshot
        Pictures rendered from the solution once it is written.
    label : str
        A name for tables (default: method and parameter).
    options : tuple of str
        Further ``hradviz solve`` arguments, e.g. a command-line camera's ``--eye X Y Z
        --target X Y Z`` (``hradviz.cli.solve.camera_arguments``).
    """

    scene: str
    method: str = "hr"
    tol: float | None = None
    level: int | None = None
    importance: tuple[str, ...] | None = None
    seed: int = 0
    out: str = "out"
    screenshots: tuple[Screenshot, ...] = ()
    label: str = ""
    options: tuple[str, ...] = ()

    @property
    def parameter(self):
        """``("level", L)`` for uniform, ``("tol", T)`` otherwise (None: the default)."""
        return ("level", self.level) if self.method == "uniform" else ("tol", self.tol)

    def command(self):
        """The ``hradviz solve`` arguments of this job (after ``python -m hradviz.cli``)."""
        args = ["solve", str(self.scene), "--method", self.method, "--seed", str(self.seed),
                "--quiet", "--out", str(self.out)]
        if self.method == "uniform" and self.level is not None:
            args += ["--level", str(self.level)]
        if self.method != "uniform" and self.tol is not None:
            args += ["--tol", repr(float(self.tol))]
        if self.importance:
            args += ["--importance", *self.importance]
        # a radiance picture from a camera is the final gather there (camera sources are
        # gathered anyway; solve --views passes over them)
        seen = sorted({s.camera for s in self.screenshots if s.field == "radiosity"
                       and s.camera not in (None, "isometric")})
        if seen:
            args += ["--views", *seen]
        return args + list(self.options)

    def absolute(self):
        """The same job with the scene, output and screenshot paths made absolute."""
        out = Path(self.out).absolute()
        shots = tuple(replace(s, out=str(out / s.out)) for s in self.screenshots)
        return replace(self, scene=str(Path(self.scene).absolute()), out=str(out),
                       screenshots=shots)


#: Row keys copied from stats.json as they are.
STATS_KEYS = ("leaves", "elements", "links", "rays", "passes", "iterations", "residual",
              "budget_reached", "peak_memory_mb", "channels")


def _subprocess_env():
    """The environment of a solve: this package first on PYTHONPATH, no display needed."""
    env = dict(os.environ)
    path = env.get("PYTHONPATH")
    env["PYTHONPATH"] = str(PACKAGE_ROOT) + (os.pathsep + path if path else "")
    return env


def solver_fingerprint(*files):
    """12 hex digits of a SHA-1 over the solver's source files (``solver/*.py``) and ``files``.

    Recorded with every run (with its scene file), so that a sweep whose runs were
    solved by different versions of the solver or the scene (files edited while it
    ran) can say so. A file that cannot be read counts as empty.
    """
    digest = hashlib.sha1()
    for path in [*sorted((PACKAGE_ROOT / "solver").glob("*.py")), *map(Path, files)]:
        digest.update(path.name.encode())
        try:
            digest.update(path.read_bytes())
        except OSError:
            pass
    return digest.hexdigest()[:12]


def last_line(text):
    """The last non-empty line of ``text`` (a command's one-line error), or ''."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else ""


def base_row(job):
    """The columns every row has, from the job alone."""
    kind, value = job.parameter
    return {"label": job.label or f"{job.method} {kind} {'default' if value is None else value}",
            "scene": job.scene, "method": job.method, "parameter": kind, "value": value,
            "tol": job.tol, "level": job.level, "seed": job.seed,
            "importance": list(job.importance) if job.importance else None, "out": job.out,
            "error": None, "exit_status": 0, "process_s": None, "time_s": None,
            "sensors": {}, "screenshots": [], "solver": None}


def stats_row(job, stats):
    """``base_row`` filled from a solve's stats.json dict."""
    row = base_row(job)
    row.update({key: stats.get(key) for key in STATS_KEYS})
    row["time_s"] = stats["time_s"]["total"]
    row["phases_s"] = {k: v for k, v in stats["time_s"].items() if k != "total"}
    row["effective_tol"] = stats.get("tol")
    if job.method == "uniform":
        row["value"] = row["level"] = _solved_level(job)
    else:
        row["value"] = row["tol"] = stats.get("tol")
    row["sensors"] = stats.get("sensors", {})
    return row


def _solved_level(job):
    """The level a uniform job ran at: its own or the solver's default."""
    if job.level is not None:
        return job.level
    from solver.config import SolverConfig
    return SolverConfig.level


def run_job(job, timeout=None):
    """Run one solve in a fresh subprocess and return its row; never raises for a failed run.

    Parameters
    ----------
    job : Job
    timeout : float, optional
        Seconds after which the solve is killed (reported as an error).

    Returns
    -------
    dict
        ``base_row`` keys, and on success the stats.json sizes (``links``,
        ``rays``, ``leaves``, ...), ``time_s`` (the solve's own wall time,
        stats.json ``time_s.total``), ``peak_memory_mb`` (the subprocess's peak
        resident memory), ``sensors`` (stats.json ``sensors``); ``process_s`` is
        the subprocess's wall time including Python's start-up. A failed run
        has ``error`` (its last stderr line) and ``exit_status`` (non-zero).
        ``screenshots`` lists each picture's ``out`` and ``error`` (None if written).
    """
    row = base_row(job)
    command = [sys.executable, "-m", "hradviz.cli", *job.command()]
    fingerprint = solver_fingerprint(job.scene)
    row["solver"] = fingerprint
    t0 = time.perf_counter()
    try:
        done = subprocess.run(command, capture_output=True, text=True, env=_subprocess_env(),
                              timeout=timeout, check=False)
    except subprocess.TimeoutExpired:
        row.update(error=f"timed out after {timeout:g} s", exit_status=-9,
                   process_s=time.perf_counter() - t0)
        return row
    except OSError as error:  # the interpreter itself could not be started
        row.update(error=f"could not start the solve: {error}", exit_status=127)
        return row
    process_s = time.perf_counter() - t0
    if done.returncode != 0:
        message = last_line(done.stderr) or f"solve exited with status {done.returncode}"
        row.update(error=message, exit_status=done.returncode, process_s=process_s)
        return row
    try:
        stats = json.loads((Path(job.out) / "stats.json").read_text())
        row = stats_row(job, stats)
    except (OSError, ValueError, KeyError) as error:
        row.update(error=f"no usable stats.json in {job.out}: {error}", exit_status=1)
    row["process_s"] = process_s
    row["solver"] = fingerprint
    if fingerprint != solver_fingerprint(job.scene):
        row["solver"] = f"{fingerprint} (changed during the run)"
    if row["error"] is None:
        _write_record(job, process_s, row["solver"])
    row["screenshots"] = [take_screenshot(job, shot) for shot in job.screenshots]
    failed = [s for s in row["screenshots"] if s["error"]]
    if failed and row["error"] is None:
        row.update(error=f"screenshot {failed[0]['out']}: {failed[0]['error']}", exit_status=1)
    return row


#: Written beside stats.json by ``run_job``: the command, its process wall time and
#: the ``solver_fingerprint`` it ran with.
RECORD = "sweep.json"


def _write_record(job, process_s, fingerprint):
    """Write ``RECORD`` into the job's folder (kept by ``reused_row``); never raises."""
    from solver.solution import write_atomically

    text = json.dumps({"command": job.command(), "process_s": process_s,
                       "solver": fingerprint}, indent=2)
    try:
        write_atomically(Path(job.out), {RECORD: lambda path: path.write_text(text)})
    except OSError:
        pass


def take_screenshot(job, shot):
    """Draw one picture of ``job``'s solution, as ``hradviz render`` would, in this process.

    Returns
    -------
    dict
        ``out`` (the image path) and ``error`` (None, or the one-line reason
        the picture could not be drawn).
    """
    from .errors import ResultError
    from .figures import write_picture

    out = Path(job.out) / shot.out
    try:
        write_picture(job.out, shot.field, out, camera=shot.camera, size=shot.size,
                      edges=shot.edges)
    except (ResultError, OSError) as error:
        return {"out": str(out), "error": str(error)}
    return {"out": str(out), "error": None}


def reused_row(job):
    """The row of an earlier run of ``job`` read from its stats.json, or None.

    The stats must be of the same method, seed and tolerance and hold the job's
    sensors (a uniform run's level is not in stats.json: its folder is trusted).
    A job with ``options`` must also have been run with the same command (its
    ``RECORD``), since stats.json does not hold them all. Jobs with screenshots are
    never reused.
    """
    if job.screenshots:
        return None
    try:
        stats = json.loads((Path(job.out) / "stats.json").read_text())
        record = json.loads((Path(job.out) / RECORD).read_text()) if job.options else {}
    except (OSError, ValueError):
        return None
    if job.options and (not isinstance(record, dict) or record.get("command") != job.command()):
        return None
    if stats.get("method") != job.method or stats.get("seed") != job.seed:
        return None
    if (job.method != "uniform" and job.tol is not None
            and not math.isclose(float(stats.get("tol") or 0.0), job.tol, rel_tol=1e-9)):
        return None
    if job.importance and not set(job.importance) <= set(stats.get("sensors", {})):
        return None
    try:
        row = stats_row(job, stats)
    except (KeyError, TypeError):
        return None
    row["reused"] = True
    try:
        record = json.loads((Path(job.out) / RECORD).read_text())
        row["process_s"], row["solver"] = record.get("process_s"), record.get("solver")
    except (OSError, ValueError, AttributeError):
        pass
    return row


def _lost_row(job, error):
    """The row of a job whose worker failed (the job itself never raises)."""
    row = base_row(job)
    row.update(error=f"worker failed: {type(error).__name__}: {error}".splitlines()[0],
               exit_status=1)
    return row


def local_cluster(workers):
    """A quiet ``LocalCluster`` of ``workers`` processes with one thread each.

    Its HTTP server (metrics, and the dashboard if bokeh is installed) takes a free
    port, so that clusters running side by side do not collide on 8787.
    """
    import logging

    from dask.distributed import LocalCluster

    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                        dashboard_address=":0", silence_logs=logging.ERROR)


def run_jobs(jobs, scheduler=None, workers=2, progress=True, timeout=None, reuse=False):
    """Run every job through dask.distributed; rows in job order, failures included.

    Parameters
    ----------
    jobs : sequence of Job
    scheduler : str, optional
        Address of a running dask scheduler (``tcp://host:8786``); its workers
        must import this package and see the same paths (relative paths are made
        absolute here, in the caller's folder). None starts a
        ``LocalCluster(processes=True, n_workers=workers, threads_per_worker=1)``.
    workers : int
        Worker processes of the local cluster (solves run at the same time).
    progress : bool
        A progress bar on stderr, with the last finished job.
    timeout : float, optional
        Per-job time limit, seconds.
    reuse : bool
        Take the row of a job whose folder already holds a matching stats.json
        from that file instead of solving again (``reused_row``; such rows have
        ``reused`` set). No cluster is started when every job is reused.

    Returns
    -------
    list of dict
        ``run_job``'s row of each job, in the order of ``jobs``.
    """
    from dask.distributed import Client, as_completed
    from tqdm import tqdm

    jobs = [job.absolute() for job in jobs]  # workers may run in another folder
    rows = [reused_row(job) if reuse else None for job in jobs]
    todo = [k for k, row in enumerate(rows) if row is None]
    if not todo:
        return rows
    for job in jobs:
        Path(job.out).parent.mkdir(parents=True, exist_ok=True)
    cluster = None if scheduler is not None else local_cluster(max(1, int(workers)))
    try:
        with Client(scheduler if scheduler is not None else cluster) as client:
            # keys unique to this call: a shared scheduler would hand another sweep's
            # "job-0" result back for a key it already holds
            tag = uuid.uuid4().hex[:12]
            futures = [client.submit(run_job, jobs[k], timeout, pure=False,
                                     key=f"hradviz-solve-{tag}-{k}") for k in todo]
            index = {future.key: k for k, future in zip(todo, futures)}
            failed = 0
            with tqdm(total=len(todo), desc="solves", unit="job", file=sys.stderr,
                      disable=not progress, dynamic_ncols=True) as bar:
                for future in as_completed(futures):
                    k = index[future.key]
                    try:
                        rows[k] = future.result()
                    except Exception as error:  # noqa: BLE001 -- a lost worker, not the job
                        rows[k] = _lost_row(jobs[k], error)
                    failed += rows[k]["error"] is not None
                    bar.set_postfix_str(f"{rows[k]['label']}: "
                                        f"{'failed' if rows[k]['error'] else 'ok'}"
                                        f"{f', {failed} failed' if failed else ''}")
                    bar.update(1)
    finally:
        if cluster is not None:
            cluster.close()
    return rows


def job_record(job):
    """A JSON-ready dict of a job (for logs)."""
    record = asdict(job)
    record["importance"] = list(job.importance) if job.importance else None
    return record


__all__ = ["Job", "Screenshot", "SweepError", "job_record", "run_job", "run_jobs"]
