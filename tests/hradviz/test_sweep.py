"""``hradviz.sweep`` (one solve per process, through dask), ``hradviz chart`` and ``hradviz batch``.

Every solve here is a few hundred links: the time goes to starting Python and
the local dask cluster, so the tests keep the number of solves small.
"""
from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from hradviz.cli import build_parser, main
from hradviz.cli.chart import COLUMNS, sweep_jobs
from hradviz.cli.solve import camera_arguments
from hradviz.sweep import Job, local_cluster, reused_row, run_job, run_jobs

ROOT = Path(__file__).resolve().parents[2]
TWO_SQUARES = str(ROOT / "data" / "two_squares.toml")
PNG = b"\x89PNG\r\n\x1a\n"

#: Two squares (as data/two_squares.toml) and a small camera between them looking down.
SQUARES_WITH_CAMERA = """
[scene]
name = "squares_camera"

[[surface]]
name = "emitter"
reflectance = 0.0
emission = 1.0
polygons = [[[0.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 0.0, 1.0], [0.0, 0.0, 1.0]]]

[[surface]]
name = "receiver"
reflectance = [0.5, 0.4, 0.3]
polygons = [[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]]]

[[importance]]
type = "camera"
name = "cam"
eye = [0.5, 0.5, 0.6]
target = [0.5, 0.5, 0.0]
up = [0.0, 1.0, 0.0]
fov = 60.0
resolution = [16, 16]
"""


def assert_one_line_error(err, command, *expected):
    """``err`` is one ``hradviz COMMAND: error:`` line holding every ``expected`` string."""
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith(f"hradviz {command}: error: "), err
    assert "Traceback" not in err
    for text in expected:
        assert text in err, (text, err)


@pytest.fixture(scope="module")
def scheduler():
    """The address of a LocalCluster of 2 worker processes that chart and batch share.

    Starting a cluster takes seconds; ``run_jobs``'s own default cluster is
    tested once, in ``test_run_jobs_on_a_local_cluster_keeps_the_job_order``.
    """
    cluster = local_cluster(2)
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


@pytest.fixture
def camera_scene(tmp_path):
    path = tmp_path / "squares_camera.toml"
    path.write_text(SQUARES_WITH_CAMERA)
    return str(path)


def test_run_job_returns_the_row_of_its_stats(tmp_path):
    out = tmp_path / "hr"
    row = run_job(Job(TWO_SQUARES, "hr", tol=1e-3, out=str(out)))
    stats = json.loads((out / "stats.json").read_text())
    assert row["error"] is None and row["exit_status"] == 0
    assert (row["method"], row["parameter"], row["tol"]) == ("hr", "tol", 1e-3)
    for key in ("links", "leaves", "rays", "passes", "peak_memory_mb"):
        assert row[key] == stats[key], key
    assert row["time_s"] == stats["time_s"]["total"] > 0
    assert row["process_s"] >= row["time_s"]
    assert row["peak_memory_mb"] > 0 and row["links"] > 2
    assert len(row["solver"]) == 12  # the fingerprint of the solver sources and the scene

    # --reuse: the same job's row again from its folder, without solving (nor a cluster)
    (again,) = run_jobs([Job(TWO_SQUARES, "hr", tol=1e-3, out=str(out))], reuse=True)
    assert again["reused"] and again["links"] == row["links"]
    assert again["process_s"] == row["process_s"] and again["time_s"] == row["time_s"]
    assert again["solver"] == row["solver"]
    assert reused_row(Job(TWO_SQUARES, "hr", tol=2e-3, out=str(out))) is None
    assert reused_row(Job(TWO_SQUARES, "hr", tol=1e-3, seed=1, out=str(out))) is None


def test_a_failing_job_gives_a_row_with_its_error_and_does_not_raise(tmp_path):
    row = run_job(Job(str(tmp_path / "missing.toml"), "hr", out=str(tmp_path / "x")))
    assert row["exit_status"] == 2
    assert row["error"].startswith("hradviz solve: error: ") and "no such file" in row["error"]
    assert "\n" not in row["error"]
    assert row["time_s"] is None and row["sensors"] == {}


def test_run_jobs_on_a_local_cluster_keeps_the_job_order(tmp_path):
    jobs = [Job(TWO_SQUARES, "uniform", level=2, out=str(tmp_path / "u2")),
            Job(str(tmp_path / "missing.toml"), "hr", out=str(tmp_path / "bad")),
            Job(TWO_SQUARES, "uniform", level=0, out=str(tmp_path / "u0"))]
    rows = run_jobs(jobs, workers=2, progress=False)
    assert [r["out"] for r in rows] == [str(tmp_path / name) for name in ("u2", "bad", "u0")]
    assert [r["level"] for r in rows[::2]] == [2, 0]
    # 16 leaves a side at level 2: 16 * 16 * 2 ordered pairs; level 0: the two roots
    assert [r["links"] for r in rows[::2]] == [512, 2]
    assert rows[0]["error"] is None and rows[2]["error"] is None
    assert rows[1]["exit_status"] == 2 and "no such file" in rows[1]["error"]


def squares_camera_truth():
    """The camera's RGB-mean sensor in ``SQUARES_WITH_CAMERA``, closed form: mean(rho) E F / pi
    over its pixels' areas (the midpoint rule on 8 x 8 cells of each, ~1e-4 relative:
    F is smooth), F the point factor to the emitter; the emitter's back is black."""
    import numpy as np

    from solver.form_factors import point_to_polygon
    from solver.cameras import camera_rays
    from solver.scene import Camera

    cam = Camera("cam", np.array([0.5, 0.5, 0.6]), np.array([0.5, 0.5, 0.0]),
                 np.array([0.0, 1.0, 0.0]), 60.0, (16, 16))
    origin, direction = camera_rays(cam, subpixels=8)
    x = origin + (-origin[:, 2] / direction[:, 2])[:, None] * direction
    on = (x[:, :2] >= 0).all(axis=1) & (x[:, :2] <= 1).all(axis=1)
    emitter = np.array([[0.0, 1.0, 1.0], [1.0, 1.0, 1.0], [1.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    F = point_to_polygon(x[on][:, None], np.tile([0.0, 0.0, 1.0], (on.sum(), 1)),
                         np.repeat(emitter[None], on.sum(), axis=0))[:, 0]
    return 0.4 * F.sum() / np.pi / len(x)


def test_chart_writes_the_png_and_the_csv(tmp_path, camera_scene, scheduler, capsys):
    out, table, work = tmp_path / "chart.png", tmp_path / "chart.csv", tmp_path / "runs"
    args = ["chart", camera_scene, "--sensor", "cam", "--methods", "uniform,importance",
            "--levels", "0,1", "--tols", "importance=1e-2,1e-3", "--reference-stderr", "0.01",
            "--out", str(out), "--csv", str(table), "--work", str(work), "--scheduler",
            scheduler, "--quiet"]
    status = main(args)
    stdout, _ = capsys.readouterr()
    assert status == 0, stdout
    assert out.read_bytes().startswith(PNG)
    with open(table, newline="") as file:
        rows = list(csv.DictReader(file))
    assert tuple(rows[0]) == COLUMNS
    assert [(r["role"], r["method"], r["parameter"]) for r in rows] == [
        ("sweep", "uniform", "level"), ("sweep", "uniform", "level"),
        ("sweep", "importance", "tol"), ("sweep", "importance", "tol")]
    assert [r["default"] for r in rows[2:4]] == ["False", "True"]  # importance's 1e-3
    # the reference is the path-traced truth: within 4 of its standard errors of the closed
    # form, the error asked for reached within a factor 1.5 (the pilot's own spread is noisy)
    truth, reference = squares_camera_truth(), float(rows[0]["reference_value"])
    stderr = float(rows[0]["reference_stderr"])
    assert 0 < stderr < 0.015
    assert abs(reference - truth) < 4 * stderr * reference
    for r in rows:
        assert r["error"] == "" and int(r["links"]) > 0 and float(r["time_s"]) >= 0
        value = float(r["sensor_value"])
        assert float(r["sensor_error"]) == pytest.approx(abs(value - reference) / reference)
        assert float(r["gathered_error"]) >= 0 and float(r["image_rms_error"]) >= 0
        assert float(r["error_estimate"]) >= 0 and r["estimate_ratio"] != ""
    assert "reference: path-tracing 'cam' to a standard error of 1%: " in stdout
    assert "paths per ray, about " in stdout and "(pilot of 2 paths per ray: " in stdout
    assert "error estimate bounds the true error of <S,B> in " in stdout
    assert f"wrote {out}" in stdout and "importance  tol 0.001 *" in stdout
    assert (work / "traced_cam.json").is_file() and (work / "traced_cam.npy").is_file()

    # --reuse takes the trace again: no pilot, the same reference
    assert main([*args, "--reuse"]) == 0
    assert "path-tracing" not in capsys.readouterr().out
    with open(table, newline="") as file:
        assert next(csv.DictReader(file))["reference_value"] == rows[0]["reference_value"]


#: A camera between the two squares looking down at the receiver, as command-line options.
VIEW = ("--eye", "0.5", "0.5", "0.6", "--target", "0.5", "0.5", "0", "--up", "0", "1", "0",
        "--fov", "60", "--resolution", "16", "16", "--camera-name", "view")


def test_chart_measures_at_a_command_line_camera(tmp_path, scheduler, capsys):
    out, work = tmp_path / "chart.png", tmp_path / "runs"
    status = main(["chart", TWO_SQUARES, "--sensor", "view", "--methods", "importance",
                   "--tols", "importance=1e-2", "--reference-stderr", "0.02", "--out", str(out),
                   "--work", str(work), "--scheduler", scheduler, "--quiet", *VIEW])
    stdout, _ = capsys.readouterr()
    assert status == 0, stdout
    with open(out.with_suffix(".csv"), newline="") as file:
        (row,) = list(csv.DictReader(file))
    # the camera's image is there to compare, and the traced camera is the command line's
    assert row["role"] == "sweep" and row["error"] == "" and float(row["sensor_value"]) > 0
    assert float(row["image_rms_error"]) >= 0 and float(row["reference_value"]) > 0
    assert np.load(work / "traced_view.npy").shape == (16, 16, 3)
    stats = json.loads((work / "importance_tol0.01" / "stats.json").read_text())
    assert list(stats["sensors"]) == ["view"]
    assert stats["importance_sources"][0]["eye"] == [0.5, 0.5, 0.6]

    # --reuse takes a run again only if it was solved with the same camera
    (job,) = sweep_jobs(TWO_SQUARES, "view", {"importance": [1e-2]}, work,
                        options=camera_arguments(build_parser().parse_args(
                            ["chart", TWO_SQUARES, "--sensor", "view", "--out", "c.png",
                             *VIEW])))
    assert reused_row(job.absolute())["reused"]
    moved = replace(job, options=tuple(o.replace("0.6", "0.7") for o in job.options))
    assert reused_row(moved.absolute()) is None


def test_chart_rejects_an_unknown_sensor_and_a_missing_reference(tmp_path, camera_scene,
                                                                  capsys):
    args = ["chart", camera_scene, "--out", str(tmp_path / "c.png")]
    assert main([*args, "--sensor", "nobody"]) == 2
    assert_one_line_error(capsys.readouterr().err, "chart", "nobody", "cam")
    assert main([*args, "--sensor", "cam", "--reference", str(tmp_path / "none")]) == 2
    assert_one_line_error(capsys.readouterr().err, "chart", "stats.json", "no such file")
    assert not (tmp_path / "c.png").exists()


def test_batch_reports_every_job_and_exits_1_when_one_fails(tmp_path, scheduler, capsys):
    jobs = tmp_path / "jobs.toml"
    jobs.write_text(f"""
[[job]]
scene = "{TWO_SQUARES}"
method = "uniform"
level = [1]
out = "runs/{{scene}}_{{param}}"
screenshots = [{{field = "level", out = "level.png", size = [64, 64]}}]

[[job]]
scene = "missing.toml"
out = "runs/missing"
""")
    assert main(["batch", str(jobs), "--scheduler", scheduler, "--quiet"]) == 1
    stdout, _ = capsys.readouterr()
    lines = stdout.splitlines()
    assert lines[0].split()[:3] == ["#", "job", "links"]
    assert "two_squares uniform level 1" in lines[1] and " 32 " in lines[1]
    assert "missing" in lines[2] and "failed (2): hradviz solve: error:" in lines[2]
    assert "1 of 2 jobs ok, 1 failed" in stdout
    assert json.loads((tmp_path / "runs" / "two_squares_level1" / "stats.json").read_text())
    shot = tmp_path / "runs" / "two_squares_level1" / "level.png"
    assert shot.read_bytes().startswith(PNG) and "1/1" in lines[1]


@pytest.mark.parametrize("text, expected", [
    ("[[job]]\nscene = 'a.toml'\nout = 'x'\nmethod = 'fast'\n", ["job 1", "'method'", "fast"]),
    ("[[job]]\nscene = 'a.toml'\n", ["job 1", "'out'", "required"]),
    ("[[job]]\nscene = 'a.toml'\nout = 'x'\ntol = -1.0\n", ["'tol'", "positive"]),
    ("[[job]]\nscene = 'a.toml'\nout = 'x'\ncolour = 1\n", ["'colour'", "unknown key"]),
    ("[[job]]\nscene = 'a.toml'\nout = 'x_{speed}'\n", ["'out'", "{speed}"]),
    ("[[job]]\nscene = 'a.toml'\nout = 'x'\ntol = [1e-3, 1e-4]\n", ["'out'", "two jobs"]),
    ("[[job]]\nscene = 'a.toml'\nout = 'x'\nscreenshots = [{field = 'heat', out = 'a.png'}]\n",
     ["'screenshots[0].field'", "heat"]),
    ("[[job]\nscene = 'a.toml'\n", ["not valid TOML"]),
    ("[job]\nscene = 'a.toml'\n", ["'job'", "no [[job]] tables"]),
])
def test_a_bad_jobs_file_is_one_line_naming_the_file_and_the_field(tmp_path, capsys, text,
                                                                    expected):
    jobs = tmp_path / "jobs.toml"
    jobs.write_text(text)
    assert main(["batch", str(jobs)]) == 2
    assert_one_line_error(capsys.readouterr().err, "batch", str(jobs), *expected)


def test_batch_expands_lists_into_one_job_per_combination(tmp_path, capsys):
    jobs = tmp_path / "jobs.toml"
    jobs.write_text("[[job]]\nscene = 'cornell.toml'\nmethod = ['uniform', 'hr', 'importance']\n"
                    "tol = [1e-3, 3e-4]\nlevel = [0, 1]\nimportance = 'camera'\n"
                    "out = 'out/{method}_{param}'\n")
    assert main(["batch", str(jobs), "--dry-run"]) == 0
    commands = capsys.readouterr().out.splitlines()
    assert len(commands) == 6
    assert commands[0].startswith("hradviz solve ") and "--level 0" in commands[0]
    assert "--method hr" in commands[2] and "--tol 0.001" in commands[2]
    assert all(c.endswith("--importance camera") for c in commands)
    assert f"--out {tmp_path / 'out' / 'importance_tol0.0003'}" in commands[5]


def test_the_tolerance_series_holds_the_default_and_seeds_are_pooled_per_point():
    from hradviz.cli.chart import aggregate, image_rms_error, tolerance_series

    series = tolerance_series(1e-3, steps=2, ratio=10.0)
    assert series[2] == 1e-3 and series[0] > series[-1] and len(series) == 5
    runs = [{"value": 1e-3, "links": n, "sensor_error": e, "default": True, "parameter": "tol"}
            for n, e in [(100, 0.03), (300, 0.04)]]
    (point,) = aggregate(runs, "links", "sensor_error")
    assert point["x"] == 200 and point["n"] == 2 and point["default"]
    assert point["y"] == pytest.approx((0.5 * (0.03**2 + 0.04**2)) ** 0.5)
    assert (point["lo"], point["hi"]) == (0.03, 0.04)
    reference = np.full((2, 2, 3), 2.0)
    assert image_rms_error(reference + 0.5, reference) == pytest.approx(0.25)
    assert np.isnan(image_rms_error(None, reference))


def test_error_bars_widen_by_the_reference_and_the_estimate_is_scored():
    from hradviz.cli.chart import SIGMAS, error_bars, estimate_summary

    points = [{"y": 0.05, "lo": 0.04, "hi": 0.06, "sigma": 0.002},
              {"y": 0.003, "lo": 0.003, "hi": 0.003, "sigma": 0.002}]
    lo, hi = error_bars(points, with_reference=True)
    assert_allclose(hi, [0.06 + SIGMAS * 0.002, 0.003 + SIGMAS * 0.002])
    # 0.003 - 2 * 0.002 is below zero: cut at a tenth of the point's error
    assert_allclose(lo, [0.04 - SIGMAS * 0.002, 0.0003])
    assert_allclose(error_bars(points, with_reference=False)[0], [0.04, 0.003])
    rows = [{"role": "sweep", "error": "", "estimate_ratio": r} for r in (0.5, 2.0, 8.0)]
    rows.append({"role": "sweep", "error": "", "estimate_ratio": float("nan")})
    assert estimate_summary(rows) == ("The solver's error estimate bounds the true error of "
                                      "<S,B> in 2 of 3 runs (estimate / error: median 2, "
                                      "range 0.5-8)")
