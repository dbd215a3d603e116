"""Sweeps: the sweep-file parser, job ids, the engines (local processes, Ray), resume, a worker
killed in the middle of a job, recorded failures, the outputs and the CLI."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import (
    FANBLADE,
    HAS_PROC_NET,
    ROOT,
    THETA_ATOL,
    THETA_RTOL,
    cli_process,
    command_name,
    descendants,
    listening_sockets,
    reachable_from_network,
)
from redundant_mbd import Scene
from redundant_mbd.cli import main
from redundant_mbd.exceptions import SweepError
from redundant_mbd.fast import exclusive
from redundant_mbd.solvers.registry import solve as solve_method
from redundant_mbd.sweep import (
    FAULT_ENV,
    LocalEngine,
    RayEngine,
    components,
    load_sweep,
    read_record,
    run_sweep,
    table_rows,
    write_plot,
)

# A tiny sweep: 2 base positions x 2 starts of the fan-blade scene, three SCP iterations each.
TINY = f"""
scene = "{FANBLADE.as_posix()}"
method = "scp"
[solver.scp]
iterations = 3
[grid]
"workpiece_arm.base_xyz" = [[0.0, 4.0, 0.0], [0.3, 4.0, 0.0]]
"initial_guess.tool_angles" = [[5.12], [0.0]]
"""


def _write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    file = tmp_path / name
    file.write_text(text)
    return file


@pytest.fixture
def tiny(tmp_path):
    return load_sweep(_write(tmp_path, TINY))


def _table(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv") as fh:
        return [{k: v for k, v in row.items() if k != "runtime_s"} for row in csv.DictReader(fh)]


# --- the parser --------------------------------------------------------------------------------


def test_grid_is_the_cartesian_product_in_file_order(tiny):
    assert tiny.kind == "grid"
    assert tiny.keys == ("workpiece_arm.base_xyz", "initial_guess.tool_angles")
    got = [
        (j.overrides["workpiece_arm.base_xyz"], j.overrides["initial_guess.tool_angles"])
        for j in tiny.jobs
    ]
    assert got == [
        ([0.0, 4.0, 0.0], [5.12]),
        ([0.0, 4.0, 0.0], [0.0]),
        ([0.3, 4.0, 0.0], [5.12]),
        ([0.3, 4.0, 0.0], [0.0]),
    ]
    # The overrides are in each job's scene table, the rest is the base scene's.
    job = tiny.jobs[3]
    assert job.scene["workpiece_arm"]["base_xyz"] == [0.3, 4.0, 0.0]
    assert job.scene["initial_guess"]["tool_angles"] == [0.0]
    assert job.scene["tool_arm"]["acceleration_limits"] == [35.0, 31.4, 20.0]
    assert job.scene["solver"]["scp"] == {"iterations": 3}


def test_a_jobs_id_holds_the_objective_it_is_solved_for(tmp_path, monkeypatch):
    """A record solved under another default objective is not this job's: the id changes with
    the default where the scene leaves the objective to it, and with the sweep's [problem]."""
    from redundant_mbd.sweep import spec as sweep_spec

    ids = [j.id for j in load_sweep(_write(tmp_path, TINY)).jobs]
    monkeypatch.setattr(sweep_spec, "DEFAULT_SCENE_OBJECTIVE", "t_f")
    assert [j.id for j in load_sweep(_write(tmp_path, TINY)).jobs] != ids
    monkeypatch.undo()
    paper = TINY.replace("[solver.scp]", '[problem]\nobjective = "t_f"\n[solver.scp]')
    jobs = load_sweep(_write(tmp_path, paper)).jobs
    assert [j.id for j in jobs] != ids and jobs[0].scene["problem"]["objective"] == "t_f"


def test_the_summary_ranks_by_what_the_solves_minimised():
    """Cycle rows rank by their cycle, not by t_f (a longer t_f with shorter ends wins)."""
    from redundant_mbd.sweep.outputs import score, summary

    rows = [
        {"job": "a", "start": 0, "status": "ok", "objective": "cycle", "t_f": 0.20,
         "cycle_s": 0.45, "feasible": True, "max_error_mm": 1.0, "reason": None},
        {"job": "b", "start": 0, "status": "ok", "objective": "cycle", "t_f": 0.25,
         "cycle_s": 0.41, "feasible": True, "max_error_mm": 1.0, "reason": None},
    ]  # fmt: skip
    assert [score(r) for r in rows] == [0.45, 0.41]
    sweep = type("S", (), {"file": Path("s.toml"), "scene_file": Path("x.toml"), "method": "scp",
                           "jobs": (), "kind": "grid", "keys": []})()  # fmt: skip
    text = summary(sweep, rows)  # type: ignore[arg-type]
    assert "smallest feasible cycle" in text and "Spread of cycle" in text
    best = [line for line in text.splitlines() if line.startswith("| 0.")]
    assert best[0].startswith("| 0.4100 | 0.2500") and best[1].startswith("| 0.4500 | 0.2000")
    assert score(dict(rows[0], cycle_s=None)) == math.inf  # a cycle plan without one: last
    paper = [dict(r, objective="t_f", cycle_s=None) for r in rows]
    assert [score(r) for r in paper] == [0.20, 0.25]
    assert "smallest feasible t_f" in summary(sweep, paper)  # type: ignore[arg-type]


RANDOM = f"""
scene = "{FANBLADE.as_posix()}"
[random]
count = 5
seed = SEED
"workpiece_arm.base_rpy" = {{ uniform = [[0.0, 0.0, -0.4], [0.0, 0.0, 0.4]] }}
"problem.tolerance" = {{ choice = [0.004, 0.005] }}
"""


def test_random_samples_are_seeded_and_within_their_bounds(tmp_path):
    a = load_sweep(_write(tmp_path, RANDOM.replace("SEED", "3"), "a.toml"))
    b = load_sweep(_write(tmp_path, RANDOM.replace("SEED", "3"), "b.toml"))
    c = load_sweep(_write(tmp_path, RANDOM.replace("SEED", "4"), "c.toml"))
    assert a.kind == "random" and len(a.jobs) == 5
    assert [j.overrides for j in a.jobs] == [j.overrides for j in b.jobs]
    assert [j.id for j in a.jobs] == [j.id for j in b.jobs]
    assert [j.overrides for j in a.jobs] != [j.overrides for j in c.jobs]
    rpy = np.array([j.overrides["workpiece_arm.base_rpy"] for j in a.jobs])
    assert np.all(rpy[:, :2] == 0.0) and np.all(np.abs(rpy[:, 2]) <= 0.4)
    assert len(set(rpy[:, 2])) == 5
    assert {j.overrides["problem.tolerance"] for j in a.jobs} <= {0.004, 0.005}


def test_grid_times_random_times_paths(tmp_path):
    source = ROOT / "paths" / "fanblade_leading_edge.csv"
    for k in range(2):
        shutil.copy(source, tmp_path / f"blade_{k}.csv")
    (tmp_path / "blade_1.csv").write_text(
        (tmp_path / "blade_1.csv").read_text() + "\n"
    )  # other bytes: another part
    text = f"""
scene = "{FANBLADE.as_posix()}"
[grid]
"initial_guess.tool_angles" = [[5.12], [0.0], [1.04]]
[random]
count = 2
"workpiece_arm.base_xyz" = {{ uniform = [[-0.1, 4.0, 0.0], [0.1, 4.0, 0.0]] }}
[paths]
files = ["blade_*.csv"]
"""
    sweep = load_sweep(_write(tmp_path, text))
    assert len(sweep.jobs) == 3 * 2 * 2
    assert sweep.kind == "grid+random"
    assert sweep.keys[-1] == "path"
    assert {Path(j.path).name for j in sweep.jobs} == {"blade_0.csv", "blade_1.csv"}
    assert all(j.scene["path"]["file"] == j.path for j in sweep.jobs)
    assert len({j.id for j in sweep.jobs}) == len(sweep.jobs)
    # Plot axes: the tool angle (3 values) first; the path file (a category, 0 and 1) before
    # the two sampled base x values (a spread below 0.2); base y and z do not vary.
    axes = dict(components(sweep))
    assert list(axes) == ["initial_guess.tool_angles", "path", "workpiece_arm.base_xyz[0]"]
    assert sorted(set(axes["path"])) == [0.0, 1.0]


BAD = [
    ("", "'scene' must name the base scene file"),
    ('scene = "missing.toml"\n[grid]\n"problem.tolerance" = [0.004]', "file not found"),
    ("colour = 1", "unknown key 'colour'"),
    ('method = "fastest"', "method 'fastest' is unknown"),
    ('[grid]\n"workpiece_arm.base" = [[0, 4, 0]]', "'workpiece_arm.base' is not a scene key"),
    ('[grid]\n"arm.base_xyz" = [[0, 4, 0]]', "'arm.base_xyz' is not a scene key"),
    ('[grid]\n"workpiece_arm.base_xyz" = [[0, 4]]', "grid.workpiece_arm.base_xyz"),
    ('[grid]\n"solver.steps" = [1.5]', "solver.steps must be an integer"),
    ('[grid]\n"problem.tolerance" = ["small"]', "problem.tolerance must be a finite number"),
    ("[grid]", "[grid] is empty"),
    ('[grid]\n"problem.tolerance" = []', "grid.problem.tolerance must be a non-empty list"),
    ('[grid]\n"path.file" = ["a.csv"]', "give path files in [paths]"),
    ('[random]\ncount = 0\n"problem.tolerance" = { uniform = [0.004, 0.006] }', "count must be"),
    ('[random]\ncount = -3\n"problem.tolerance" = { uniform = [0.004, 0.006] }', "count must be"),
    ('[random]\ncount = 2\n"problem.tolerance" = { normal = [0.005, 0.001] }', "uniform = [low"),
    ('[random]\ncount = 2\n"problem.tolerance" = { uniform = [0.006, 0.004] }', "low <= high"),
    ("[random]\ncount = 2", "names no scene key"),
    ('[paths]\nfiles = ["nothing_*.csv"]', "matches no file"),
    ('[solver]\nsteps = "many"\n[grid]\n"problem.tolerance" = [0.004]', "solver.steps"),
    ('[grid]\n"problem.tolerance" = [0.004, 0.004]', "repeat another one"),
    ('x = "', "invalid TOML"),
    ('method = "mbd"\n[grid]\n"problem.tolerance" = [0.004]', "minimises t_f only"),
    ('[problem]\ntolerance = "small"\n[grid]\n"solver.steps" = [3]', "problem.tolerance"),
]


@pytest.mark.parametrize(("body", "message"), BAD, ids=[m for _, m in BAD])
def test_bad_sweep_files_are_one_line_errors(tmp_path, capsys, body, message):
    scene = (
        ""
        if body.startswith(("scene", "x =")) or body == ""
        else f'scene = "{FANBLADE.as_posix()}"\n'
    )
    if body.startswith("scene"):
        body = body.replace("missing.toml", (tmp_path / "missing.toml").as_posix())
    file = _write(tmp_path, scene + body)
    with pytest.raises(SweepError) as info:
        load_sweep(file)
    assert message in str(info.value)
    assert str(file) in str(info.value)
    out = tmp_path / "out"
    assert main(["sweep", str(file), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert not out.exists()


def test_nothing_varies_is_an_error(tmp_path):
    with pytest.raises(SweepError, match="nothing varies"):
        load_sweep(_write(tmp_path, f'scene = "{FANBLADE.as_posix()}"'))


def test_cli_option_errors(tmp_path, capsys):
    file = _write(tmp_path, TINY)
    assert main(["sweep", str(file), "--out", str(tmp_path / "o"), "--address", "auto"]) == 2
    assert "--engine ray" in capsys.readouterr().err
    assert main(["sweep", str(file), "--out", str(tmp_path / "o"), "--retries", "-1"]) == 2
    assert "--retries" in capsys.readouterr().err
    command = ["sweep", str(file), "--out", str(tmp_path / "o"), "--engine", "ray"]
    assert main([*command, "--address", "auto", "--workers", "2"]) == 2
    assert "a cluster at --address has its own" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


# --- job ids -----------------------------------------------------------------------------------


def test_job_ids_are_stable_distinct_and_follow_file_contents(tmp_path):
    first = load_sweep(_write(tmp_path, TINY, "a.toml"))
    again = load_sweep(_write(tmp_path, TINY, "b.toml"))
    assert [j.id for j in first.jobs] == [j.id for j in again.jobs]
    assert len({j.id for j in first.jobs}) == len(first.jobs)
    # The same scene in another folder (its files copied): the same ids.
    copy = tmp_path / "copy"
    (copy / "robots").mkdir(parents=True)
    (copy / "paths").mkdir()
    for name in ("fanblade.toml", "planar_3r.urdf"):
        shutil.copy(ROOT / "robots" / name, copy / "robots" / name)
    shutil.copy(ROOT / "paths" / "fanblade_leading_edge.csv", copy / "paths")
    moved = load_sweep(
        _write(
            tmp_path,
            TINY.replace(FANBLADE.as_posix(), (copy / "robots" / "fanblade.toml").as_posix()),
            "c.toml",
        )
    )
    assert [j.id for j in moved.jobs] == [j.id for j in first.jobs]
    # Other path contents, another method or other settings: other ids.
    csv_file = copy / "paths" / "fanblade_leading_edge.csv"
    csv_file.write_text(csv_file.read_text() + "\n")
    changed = load_sweep(tmp_path / "c.toml")
    assert not {j.id for j in changed.jobs} & {j.id for j in first.jobs}
    other = load_sweep(
        _write(tmp_path, TINY.replace('method = "scp"', 'method = "mbd-scp"'), "d.toml")
    )
    assert not {j.id for j in other.jobs} & {j.id for j in first.jobs}
    more = load_sweep(_write(tmp_path, TINY.replace("iterations = 3", "iterations = 4"), "e.toml"))
    assert not {j.id for j in more.jobs} & {j.id for j in first.jobs}
    assert len({j.seed for j in first.jobs}) == len(first.jobs)


# --- engines, resume, outputs ------------------------------------------------------------------


def test_local_sweep_records_what_a_direct_solve_gives(tiny, tmp_path):
    out = tmp_path / "out"
    report = run_sweep(tiny, out, LocalEngine(workers=2))
    assert (report.total, report.ran, report.skipped, report.failed) == (4, 4, 0, 0)
    assert not report.interrupted
    names = sorted(p.name for p in (out / "jobs").iterdir())
    assert names == sorted(f"{j.id}.json" for j in tiny.jobs)  # nothing half-written left
    # Each record is what the library gives for that job's scene, solved here.
    job = tiny.jobs[3]
    scene = Scene.from_dict(job.scene, FANBLADE)
    assert scene.workpiece_arm.base_xyz == (0.3, 4.0, 0.0)
    theta0 = np.stack([scene.initial_guess(s).theta0 for s in scene.starts])
    direct = solve_method(
        "scp", scene.problem, theta0, scene.solver, rng=job.seed, method_settings=scene.scp
    )[0]
    record = read_record(out / "jobs" / f"{job.id}.json", job.id)
    doc = record["starts"][0]["result"]
    # This process may run other BLAS threads than a worker: equal up to rounding.
    assert math.isclose(doc["t_f"], direct.duration, rel_tol=THETA_RTOL)
    np.testing.assert_allclose(doc["theta"], direct.theta, rtol=THETA_RTOL, atol=THETA_ATOL)
    # ... and it re-verifies independently against that scene.
    ver = scene.problem.verify(np.asarray(doc["theta"]))
    assert ver.feasible == doc["feasible"]
    assert math.isclose(ver.duration, doc["t_f"], rel_tol=1e-12)
    rows = table_rows(tiny, out)
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    with open(out / "results.csv") as fh:
        table = list(csv.DictReader(fh))
    assert [float(r["t_f"]) for r in table] == [r["t_f"] for r in rows]
    assert table[3]["workpiece_arm.base_xyz"] == "[0.3, 4.0, 0.0]"
    summary = (out / "summary.md").read_text()
    best = min(rows, key=lambda r: r["t_f"])
    assert f"| {best['t_f']:.4f} |" in summary.split("## Spread")[0]
    assert (out / "sweep.png").stat().st_size > 1000


def test_parquet_table_equals_the_csv(tmp_path):
    pq = pytest.importorskip("pyarrow.parquet", reason="pip install '.[parquet]'")
    # Integers and floats in one grid column, and a job that fails (its t_f missing).
    text = TINY.replace(
        '"initial_guess.tool_angles" = [[5.12], [0.0]]',
        '"initial_guess.tool_angles" = [[5.12]]\n"problem.tolerance" = [0.005, 1, -1]',
    )
    out = tmp_path / "out"
    run_sweep(load_sweep(_write(tmp_path, text)), out, LocalEngine(workers=2))
    table = pq.read_table(out / "results.parquet").to_pylist()
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(table) == 6 and [r["job"] for r in table] == [r["job"] for r in rows]
    assert [r["problem.tolerance"] for r in table] == [float(r["problem.tolerance"]) for r in rows]
    assert [r["t_f"] for r in table] == [float(r["t_f"]) if r["t_f"] else None for r in rows]
    assert [r["status"] for r in table].count("failed") == 2
    assert [r["feasible"] for r in table] == [
        {"True": True, "False": False, "": None}[r["feasible"]] for r in rows
    ]


def test_a_rerun_resumes_and_does_no_work(tiny, tmp_path):
    out = tmp_path / "out"
    run_sweep(tiny, out, LocalEngine(workers=2, max_retries=0))
    # An interrupted run: one record gone, one damaged (as if written by something else).
    files = sorted((out / "jobs").iterdir())
    files[0].unlink()
    files[1].write_text("{ not json")
    stamps = {f.name: f.stat().st_mtime_ns for f in files[2:]}
    report = run_sweep(tiny, out, LocalEngine(workers=2))
    assert (report.ran, report.skipped) == (2, 2)
    assert {f.name: f.stat().st_mtime_ns for f in files[2:]} == stamps
    report = run_sweep(tiny, out, LocalEngine(workers=2))
    assert (report.ran, report.skipped) == (0, 4)


def test_ray_engine_gives_the_local_table(tiny, tmp_path):
    pytest.importorskip("ray", reason="pip install '.[cluster]'")
    run_sweep(tiny, tmp_path / "local", LocalEngine(workers=2))
    report = run_sweep(tiny, tmp_path / "ray", RayEngine(workers=2))
    assert (report.ran, report.failed) == (4, 0)
    assert _table(tmp_path / "ray") == _table(tmp_path / "local")


@pytest.mark.skipif(not HAS_PROC_NET, reason="reads listening sockets from Linux's /proc")
def test_a_local_ray_sweep_listens_on_loopback_only(tmp_path, monkeypatch, capsys):
    """``redundant-mbd sweep FILE --engine ray`` without ``--address``: while its jobs come back,
    every socket that the sweep's processes listen on (this one's new ones, Ray's GCS, raylet,
    agents and workers) is a loopback address."""
    pytest.importorskip("ray", reason="pip install '.[cluster]'")
    me = os.getpid()
    before = set(listening_sockets(me))
    seen: dict[tuple[str, int], str] = {}
    run = RayEngine.run

    def run_and_look(self, jobs, on_record, on_running):
        def record(rec):  # Ray is up: its processes are this process's descendants
            for pid in [me, *descendants(me)]:
                for sock in listening_sockets(pid):
                    if pid != me or sock not in before:
                        seen[sock] = command_name(pid)
            on_record(rec)

        run(self, jobs, record, on_running)

    monkeypatch.setattr(RayEngine, "run", run_and_look)
    file = _write(tmp_path, TINY)
    assert main(["sweep", str(file), "--out", str(tmp_path / "o"), "--engine", "ray"]) == 0
    assert "4 jobs (ray), 4 ran" in capsys.readouterr().out
    names = set(seen.values())
    # The look saw Ray's own servers (so it can fail), and its workers.
    assert any(n.endswith("gcs_server") for n in names), names
    assert any(n.endswith("raylet") for n in names), names
    assert any(n.startswith("ray::") for n in names), names
    public = {sock: name for sock, name in seen.items() if reachable_from_network(sock[0])}
    assert not public, f"a local Ray sweep listens beyond this machine: {public}"


def test_a_local_ray_that_would_listen_on_the_network_is_refused(tmp_path, monkeypatch, capsys):
    """Where the Ray that started does not have a loopback node address (here: every address
    judged public), the sweep stops it, says so in one line and runs nothing."""
    ray = pytest.importorskip("ray", reason="pip install '.[cluster]'")
    import redundant_mbd.sweep.engines as sweep_module

    monkeypatch.setattr(sweep_module, "is_loopback", lambda host: False)
    out = tmp_path / "o"
    assert main(["sweep", str(_write(tmp_path, TINY)), "--out", str(out), "--engine", "ray"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "a local Ray would listen on" in err, err
    assert "--address" in err and "Traceback" not in err
    assert not ray.is_initialized()
    assert not list((out / "jobs").glob("*.json"))


@pytest.mark.parametrize("engine", ["local", "ray"])
def test_a_killed_worker_is_retried_and_every_job_recorded_once(
    tiny, tmp_path, monkeypatch, engine
):
    if engine == "ray":
        pytest.importorskip("ray", reason="pip install '.[cluster]'")
    marker = tmp_path / "killed"
    monkeypatch.setenv(FAULT_ENV, str(marker))
    runner = LocalEngine(workers=2) if engine == "local" else RayEngine(workers=2)
    report = run_sweep(tiny, tmp_path / "out", runner)
    assert marker.exists()  # a worker did kill itself in the middle of a job
    assert (report.ran, report.failed) == (4, 0)
    names = sorted(p.name for p in (tmp_path / "out" / "jobs").iterdir())
    assert names == sorted(f"{j.id}.json" for j in tiny.jobs)
    monkeypatch.delenv(FAULT_ENV)
    run_sweep(tiny, tmp_path / "clean", LocalEngine(workers=2))
    assert _table(tmp_path / "out") == _table(tmp_path / "clean")


@pytest.mark.parametrize("engine", ["local", "ray"])
def test_a_job_whose_worker_always_dies_is_a_recorded_failure(tmp_path, monkeypatch, engine):
    if engine == "ray":
        pytest.importorskip("ray", reason="pip install '.[cluster]'")
    monkeypatch.setenv(FAULT_ENV, "always")
    sweep = load_sweep(_write(tmp_path, TINY.replace("[[5.12], [0.0]]", "[[5.12]]")))
    runner = (
        LocalEngine(workers=2, max_retries=1)
        if engine == "local"
        else RayEngine(workers=2, max_retries=1)
    )
    report = run_sweep(sweep, tmp_path / "out", runner)
    assert (report.ran, report.failed) == (2, 2)
    for row in _table(tmp_path / "out"):
        assert row["status"] == "failed" and "(2 attempts)" in row["reason"]


def test_failed_jobs_are_recorded_with_their_reason(tmp_path, capsys):
    text = f"""
scene = "{FANBLADE.as_posix()}"
method = "scp"
[solver.scp]
iterations = 2
[grid]
"problem.tolerance" = [0.005, -0.001]
"initial_guess.workpiece_tcp_xyz" = [[0.0, 2.0, 0.0], [0.0, 40.0, 0.0]]
"initial_guess.tool_angles" = [[5.12]]
"""
    file = _write(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(file), "--out", str(out)]) == 1
    printed = capsys.readouterr().out
    assert "4 jobs (local), 4 ran, 0 done before, 3 failed" in printed
    rows = {(r["problem.tolerance"], r["initial_guess.workpiece_tcp_xyz"]): r for r in _table(out)}
    assert rows[("0.005", "[0.0, 2.0, 0.0]")]["status"] == "ok"
    assert "problem.tolerance must be > 0" in rows[("-0.001", "[0.0, 2.0, 0.0]")]["reason"]
    far = rows[("0.005", "[0.0, 40.0, 0.0]")]
    assert far["status"] == "failed" and far["reason"] and "\n" not in far["reason"]
    summary = (out / "summary.md").read_text()
    assert "## Failures by reason" in summary and "problem.tolerance must be > 0" in summary


def test_cli_sweep_then_resume(tmp_path, capsys):
    file = _write(tmp_path, TINY)
    out = tmp_path / "out"
    assert main(["sweep", str(file), "--out", str(out), "--workers", "2"]) == 0
    first = capsys.readouterr().out
    assert "4 jobs (local), 4 ran, 0 done before, 0 failed, 4 with a feasible start" in first
    assert "best cycle: cycle" in first and "results.csv" in first
    assert main(["sweep", str(file), "--out", str(out)]) == 0
    assert "0 ran, 4 done before" in capsys.readouterr().out


@pytest.mark.parametrize("engine", ["local", "ray"])
def test_ctrl_c_stops_cleanly_and_keeps_what_finished(tmp_path, engine):
    if engine == "ray":
        pytest.importorskip("ray", reason="pip install '.[cluster]'")
    text = TINY.replace("iterations = 3", "iterations = 60").replace(
        "[[0.0, 4.0, 0.0], [0.3, 4.0, 0.0]]",
        "[[0.0, 4.0, 0.0], [0.1, 4.0, 0.0], [0.2, 4.0, 0.0], [0.3, 4.0, 0.0]]",
    )
    file = _write(tmp_path, text)
    out = tmp_path / "out"
    command = ["sweep", str(file), "--out", str(out), "--workers", "1", "--engine", engine]
    proc = cli_process(*command)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((out / "jobs").glob("*.json")):
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "run the same command again to resume" in stderr and "Traceback" not in stderr
    done = list((out / "jobs").iterdir())
    assert 1 <= len(done) < 8
    assert all(read_record(f) is not None for f in done)  # whole records only
    assert len(_table(out)) == len(done)
    assert main(["sweep", str(file), "--out", str(out), "--workers", "2"]) == 0
    assert len(list((out / "jobs").iterdir())) == 8


def test_kernel_compile_lock_is_exclusive_across_processes(tmp_path):
    lock = tmp_path / "k.lock"
    log = tmp_path / "log"
    code = (
        "import time\n"
        "from redundant_mbd.fast import exclusive\n"
        f"with exclusive({str(lock)!r}):\n"
        f"    open({str(log)!r}, 'a').write('in\\n')\n"
        "    time.sleep(0.4)\n"
        f"    open({str(log)!r}, 'a').write('out\\n')\n"
    )
    procs = [subprocess.Popen([sys.executable, "-c", code]) for _ in range(3)]
    assert [p.wait(timeout=60) for p in procs] == [0, 0, 0]
    assert log.read_text().split() == ["in", "out"] * 3  # never two inside at once
    with exclusive(lock):  # and a process may hold it again afterwards
        pass


def test_mbd_jobs_run_in_workers(tmp_path):
    text = f"""
scene = "{FANBLADE.as_posix()}"
method = "mbd"
[problem]
objective = "t_f"
[solver]
steps = 4
samples = 16
[grid]
"initial_guess.tool_angles" = [[5.12], [0.0]]
"""
    sweep = load_sweep(_write(tmp_path, text))
    report = run_sweep(sweep, tmp_path / "out", LocalEngine(workers=2))
    assert (report.ran, report.failed) == (2, 0)
    record = read_record(tmp_path / "out" / "jobs" / f"{sweep.jobs[0].id}.json")
    assert record["seed"] == sweep.jobs[0].seed == record["starts"][0]["result"]["seed"]
    assert json.loads(json.dumps(record)) == record
    # One thread per worker: numba's and the library's own (no oversubscription).
    assert record["worker"]["pid"] != os.getpid()
    assert record["worker"]["threads"] == 1 and record["worker"]["numba_threads"] == 1


def test_plot_axes_are_the_most_varied_components(tmp_path):
    sweep = load_sweep(_write(tmp_path, RANDOM.replace("SEED", "0")))
    names = [name for name, _ in components(sweep)]
    assert names == ["workpiece_arm.base_rpy[2]", "problem.tolerance"]
    # A scatter for random samples; a job without a feasible start is drawn too.
    rows = [
        {"job": j.id, "start": 0, "t_f": 0.1 + k, "feasible": k != 2, "status": "ok"}
        for k, j in enumerate(sweep.jobs)
    ]
    file = write_plot(sweep, rows, tmp_path / "sweep.png")
    assert file is not None and file.stat().st_size > 1000


def test_an_unreachable_ray_cluster_is_a_one_line_error(tmp_path, capsys):
    pytest.importorskip("ray", reason="pip install '.[cluster]'")
    import socket

    with socket.socket() as probe:  # a port nobody listens on
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    out = tmp_path / "out"
    command = ["sweep", str(_write(tmp_path, TINY)), "--out", str(out), "--engine", "ray"]
    assert main([*command, "--address", f"127.0.0.1:{port}"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Ray cluster reachable there" in err
    assert not out.exists()


def test_a_collision_mesh_enters_a_job_id_by_its_contents(tmp_path):
    """A part's mesh file changed under the same name: another job (its old record would be
    stale); the same bytes in another folder: the same job."""
    import trimesh

    from conftest import fanblade_copy

    def job_id(folder: Path) -> str:
        part = '\n[collision]\ngeometry = "visual"\n\n[[collision.part]]\nshape = "mesh"\n'
        scene = fanblade_copy(folder, append=part + 'file = "part.stl"\n')
        text = TINY.replace(FANBLADE.as_posix(), scene.as_posix())
        return load_sweep(_write(folder, text, "s.toml")).jobs[0].id

    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir()
    b.mkdir()
    trimesh.creation.box((0.1, 0.1, 0.1)).export(a / "part.stl")
    (b / "part.stl").write_bytes((a / "part.stl").read_bytes())
    first = job_id(a)
    assert job_id(b) == first
    trimesh.creation.box((0.1, 0.1, 0.2)).export(a / "part.stl")
    assert job_id(a) != first
