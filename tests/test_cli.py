"""The command line end to end: solve, verify, inspect, and clear errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from conftest import ALL_ANGLES, FANBLADE, PLANAR_URDF, THETA_ATOL, THETA_RTOL, fanblade_copy
from redundant_mbd.cli import main

TINY = ["--method", "mbd", "--steps", "4", "--samples", "16", "--objective", "t_f"]  # MBD, tiny


def _table(printed: str) -> dict[str, dict[str, str]]:
    """The solve table's rows by result file: {column name: cell}. Column names are the header's
    fields separated by two or more spaces."""
    import re

    lines = printed.splitlines()
    header = next(line for line in lines if "optimized t_f (s)" in line)
    names = re.split(r"\s{2,}", header.strip())
    rows = {}
    for line in lines:
        cells = re.split(r"\s{2,}", line.strip())
        if len(cells) == len(names) and cells[-1].endswith(".json"):
            rows[cells[-1]] = dict(zip(names, cells, strict=True))
    return rows


def _independent_check(doc: dict) -> tuple[float, float]:
    """t_f and max error recomputed from the JSON with NumPy and Pinocchio only."""
    theta = np.array(doc["theta"])
    powers = np.array(doc["basis"]["powers"])
    path = np.loadtxt(
        Path(__file__).parents[1] / "paths" / "fanblade_leading_edge.csv", delimiter=",", skiprows=1
    )
    s = np.linspace(0, 1, len(path))
    q = theta @ (s[:, None] ** powers).T
    k1 = np.where(powers >= 1, powers, 0)
    k2 = np.where(powers >= 2, powers * (powers - 1), 0)
    d1 = theta @ (k1 * s[:, None] ** np.maximum(powers - 1, 0)).T
    d2 = theta @ (k2 * s[:, None] ** np.maximum(powers - 2, 0)).T
    vel = np.array([1.75, 1.57, 1.0] * 2)[:, None]
    acc = np.array([35.0, 31.4, 20.0] * 2)[:, None]
    v = max(((d1 / vel) ** 2).max(), (np.abs(d2) / acc).max())
    model = pin.buildModelFromUrdf(str(PLANAR_URDF))
    data = model.createData()
    tcp = model.getFrameId("tcp")
    base_b = pin.SE3(np.eye(3), np.array([0.0, 4.0, 0.0]))
    order = [(j["arm"], j["name"]) for j in doc["joints"]]
    wb = [i for i, (a, _) in enumerate(order) if a == "workpiece"]
    ta = [i for i, (a, _) in enumerate(order) if a == "tool"]
    errors = []
    for i in range(len(s)):
        pin.framesForwardKinematics(model, data, q[ta, i])
        oMa = pin.SE3(data.oMf[tcp])
        pin.framesForwardKinematics(model, data, q[wb, i])
        oMb = base_b * data.oMf[tcp]
        errors.append(np.linalg.norm(oMb.actInv(oMa.translation)[:2] - path[i]))
    return float(np.sqrt(v)), float(max(errors))


def test_solve_end_to_end_and_independent_reverification(tmp_path, capsys):
    out = tmp_path / "r.json"
    code = main(["solve", str(FANBLADE), "--start", "1", "--output", str(out), *TINY])
    printed = capsys.readouterr().out
    assert code == 0
    doc = json.loads(out.read_text())
    row = _table(printed)[str(out)]
    assert row["phi (rad)"] == "0.00"
    assert row["optimized t_f (s)"] == f"{doc['t_f']:.3f}"
    assert row["initial t_f (s)"] == f"{doc['initial']['t_f']:.3f}"
    assert row["initial error (mm)"] == f"{1e3 * doc['initial']['max_error']:.2f}"
    assert row["max error (mm)"] == f"{1e3 * doc['max_error']:.2f}"
    assert (row["initial ok"], row["feasible"]) == ("yes", "yes")
    for key in (
        "schema",
        "scene",
        "joints",
        "basis",
        "theta",
        "theta0",
        "tool_angle",
        "t_f",
        "max_error",
        "tolerance",
        "feasible",
        "initial",
        "runtime_s",
        "seed",
        "settings",
    ):
        assert key in doc
    assert doc["schema"] == "redundant_mbd.result/1"
    assert doc["tool_angle"] == 0.0 and doc["feasible"] is True
    assert doc["basis"] == {"kind": "monomial", "degree": 9, "powers": list(range(9, -1, -1))}
    t_f, err = _independent_check(doc)
    assert t_f == pytest.approx(doc["t_f"], rel=THETA_RTOL)
    assert err == pytest.approx(doc["max_error"], rel=0, abs=THETA_ATOL)
    assert err <= doc["tolerance"]
    assert doc["t_f"] < doc["initial"]["t_f"]
    # verify agrees with what was written
    assert main(["verify", str(out)]) == 0
    assert "feasible True (recorded True)" in capsys.readouterr().out


def test_default_method_is_scp_and_its_result_verifies(tmp_path, capsys):
    out = tmp_path / "scp.json"
    code = main(
        ["solve", str(FANBLADE), "--start", "1", "--iterations", "15", "--output", str(out)]
    )
    doc = json.loads(out.read_text())
    assert code == 0 and doc["method"] == "scp" and doc["feasible"] is True
    assert doc["settings"]["iterations"] == 15 and doc["settings"]["solver"] == "dense"
    assert len(doc["history"]["trust_radius"]) <= 15
    t_f, err = _independent_check(doc)  # NumPy and Pinocchio only
    assert t_f == pytest.approx(doc["t_f"], rel=THETA_RTOL)
    assert err == pytest.approx(doc["max_error"], rel=0, abs=THETA_ATOL) and err <= 0.005
    assert doc["t_f"] < 0.75 * doc["initial"]["t_f"]
    assert main(["verify", str(out)]) == 0
    # MBD's settings are not SCP's: given with the default method they are an error.
    assert main(["solve", str(FANBLADE), "--steps", "5", "--output", str(tmp_path / "x.json")]) == 2
    assert "--steps: MBD settings, unused by --method scp" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


def test_all_starts_writes_one_file_per_start(tmp_path, capsys):
    scene = fanblade_copy(tmp_path, replace={ALL_ANGLES: "tool_angles = [5.12, 0.56]"})
    code = main(["solve", str(scene), "--all-starts", "--output-dir", str(tmp_path / "res"), *TINY])
    printed = capsys.readouterr().out
    assert code == 0
    assert sorted(p.name for p in (tmp_path / "res").iterdir()) == [
        "scene_start0.json",
        "scene_start1.json",
    ]
    table = _table(printed)
    assert len(table) == 2
    docs = [json.loads((tmp_path / "res" / f"scene_start{k}.json").read_text()) for k in (0, 1)]
    reduction = 100 * (
        1 - np.mean([d["t_f"] for d in docs]) / np.mean([d["initial"]["t_f"] for d in docs])
    )
    assert f"mean t_f reduction: {reduction:.1f} % over every start (tolerance 5 mm)" in printed
    avg = next(line for line in printed.splitlines() if line.strip().startswith("Avg"))
    assert f"{np.mean([d['t_f'] for d in docs]):.3f}" in avg and avg.count("2/2") == 2


def _two_start_scene(tmp_path: Path, tolerance: float) -> Path:
    """The fan-blade scene with two starts (theta0 errors 1.51 and 1.92 mm) and another tolerance."""
    return fanblade_copy(
        tmp_path,
        "two.toml",
        {ALL_ANGLES: "tool_angles = [0.56, 1.22]", "tolerance = 0.005": f"tolerance = {tolerance}"},
    )


def test_solve_table_says_which_theta0_were_infeasible(tmp_path, capsys):
    """The reduction is reported over the starts whose theta0 met the tolerance only."""
    from redundant_mbd import Scene

    scene_file = _two_start_scene(tmp_path, 0.0017)
    scene = Scene.load(scene_file)
    e0 = [scene.problem.verify(scene.initial_guess(phi).theta0).max_error for phi in (0.56, 1.22)]
    assert e0[0] < 0.0017 < e0[1]  # one feasible theta0, one not
    res = tmp_path / "res"
    main(["solve", str(scene_file), "--all-starts", "--output-dir", str(res), *TINY])
    printed = capsys.readouterr().out
    rows = _table(printed)
    ok = {Path(k).name: row["initial ok"] for k, row in rows.items()}
    assert ok == {"two_start0.json": "yes", "two_start1.json": "NO"}
    assert rows[str(res / "two_start1.json")]["initial error (mm)"] == f"{1e3 * e0[1]:.2f}"
    first = json.loads((res / "two_start0.json").read_text())
    reduction = 100 * (1 - first["t_f"] / first["initial"]["t_f"])
    assert (
        f"mean t_f reduction: {reduction:.1f} % over the 1 of 2 starts whose theta0 met the "
        "tolerances" in printed
    )


def test_solve_table_reports_no_reduction_without_a_feasible_theta0(tmp_path, capsys):
    scene_file = _two_start_scene(tmp_path, 0.001)
    main(["solve", str(scene_file), "--all-starts", "--output-dir", str(tmp_path / "r"), *TINY])
    printed = capsys.readouterr().out
    assert [row["initial ok"] for row in _table(printed).values()] == ["NO", "NO"]
    assert "mean t_f reduction: none to report: no start's theta0 met the tolerances" in printed
    assert "% over" not in printed


def test_the_shipped_scene_plans_for_the_cycle(tmp_path, capsys):
    """The default objective: the shipped fan-blade's plan minimises run-up + t_f + run-out, runs
    at its own speed in a program (no speed scale), and its t_f and error agree with the
    independent recomputation (t_f at least the fastest its velocity and acceleration limits
    allow: a cycle plan's duration is its own)."""
    out = tmp_path / "r.json"
    assert main(["solve", str(FANBLADE), "--start", "0", "--output", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    assert doc["objective"] == "cycle" and doc["method"] == "scp" and doc["feasible"]
    fastest, error = _independent_check(doc)
    assert doc["t_f"] >= fastest * (1 - 1e-9)
    assert doc["max_error"] == pytest.approx(error, rel=1e-6, abs=1e-9)
    assert doc["cycle_estimate"] > doc["t_f"]
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    assert "objective cycle" in capsys.readouterr().out
    assert main(["program", str(out), "--out", str(tmp_path / "program")]) == 0
    summary = json.loads((tmp_path / "program" / "program.json").read_text())
    assert summary["speed_scale"] == 1.0
    # The program synchronises the joints: at least the slowest joint's own run-up and run-out.
    assert summary["cycle_time"] >= doc["cycle_estimate"] * (1 - 1e-9)


def test_a_method_of_the_papers_problem_names_the_objective_to_set(tmp_path, capsys):
    code = main(["solve", str(FANBLADE), "--method", "mbd", "--output-dir", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "minimises t_f only" in err and "--objective t_f" in err
    assert not list(tmp_path.iterdir())  # nothing written


def test_a_result_is_verified_for_the_objective_it_was_solved_for(tmp_path, capsys):
    """A t_f plan checked against a scene whose objective (the default) is the cycle: verify
    re-checks the paper's problem the result records, not the cycle's reachable ends."""
    out = tmp_path / "r.json"
    assert main(["solve", str(FANBLADE), "--start", "2", "--output", str(out), *TINY]) == 0
    doc = json.loads(out.read_text())
    assert doc["objective"] == "t_f" and doc["cycle_estimate"] is None
    capsys.readouterr()
    assert main(["verify", str(out)]) == 0
    printed = capsys.readouterr().out
    assert f"recorded {doc['t_f']:.6f}" in printed and "objective cycle" not in printed


def test_tampered_result_fails_verification(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", str(FANBLADE), "--output", str(out), *TINY]) == 0
    doc = json.loads(out.read_text())
    doc["t_f"] *= 0.5
    out.write_text(json.dumps(doc))
    assert main(["verify", str(out)]) == 1
    assert "do not match" in capsys.readouterr().err


def test_inspect(capsys):
    assert main(["inspect", str(PLANAR_URDF)]) == 0
    out = capsys.readouterr().out
    assert "joint1" in out and "1.75" in out and "tcp" in out and "revolute" in out


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _scene_with(tmp_path: Path, old: str, new: str) -> Path:
    text = FANBLADE.read_text()
    assert old in text
    text = text.replace(old, new)
    text = (
        text.replace('"planar_3r.urdf"', f'"{PLANAR_URDF}"', 2)
        if "planar_3r" in new or "planar_3r" not in old
        else text
    )
    text = text.replace('"../paths/', f'"{FANBLADE.parents[1] / "paths"}/')
    text = text.replace('urdf = "planar_3r.urdf"', f'urdf = "{PLANAR_URDF}"')
    return _write(tmp_path / "bad.toml", text)


BAD_SCENES = [
    ('tcp_frame = "tcp"', 'tcp_frame = "tcp2"', 'frame "tcp2" not in model; frames: \\['),
    (
        "acceleration_limits = [35.0, 31.4, 20.0]",
        "acceleration_limits = [35.0, 31.4]",
        "acceleration_limits needs 3 values",
    ),
    (
        "acceleration_limits = [35.0, 31.4, 20.0]",
        "acceleration_limits = [35.0, 0.0, 20.0]",
        "acceleration_limits must be finite and > 0",
    ),
    ("acceleration_limits = [35.0, 31.4, 20.0]", "", "missing key 'acceleration_limits'"),
    ("tolerance = 0.005", "tolerance = -0.005", "problem.tolerance must be > 0"),
    ("tolerance = 0.005", 'tolerance = "5mm"', "problem.tolerance must be a finite number"),
    ("degree = 9", "degree = 1", "degree must be >= 2"),
    ("steps = 200", "steps = 0", "steps=0: must be > 0"),
    ("samples = 256", "samples = -4", "samples=-4: must be > 1"),
    ("seed = 0", "seed = 0\nfoo = 1", "\\[solver\\] unknown key 'foo'"),
    ("[path]", "[paths]", "unknown key 'paths'"),
    ("base_xyz = [0.0, 0.0, 0.0]", "base_xyz = [0.0, 0.0]", "base_xyz must be a list of 3"),
    (
        'file = "../paths/fanblade_leading_edge.csv"',
        'file = "../paths/nope.csv"',
        "path file not found",
    ),
    ("tool_angles = [5.12", 'tool_angles = ["a"', "tool_angles must be a list of finite"),
    ('basis = "monomial"', 'basis = "splines"', "unknown basis 'splines'"),
    ('urdf = "planar_3r.urdf"', 'urdf = "missing.urdf"', "URDF file not found"),
    ("velocity_limits", "velocity_limits", ""),  # placeholder replaced below
]


@pytest.mark.parametrize("old,new,message", [b for b in BAD_SCENES if b[2]])
def test_bad_scene_gives_one_line_error(tmp_path, capsys, old, new, message):
    scene = _scene_with(tmp_path, old, new) if old != "velocity_limits" else None
    out = tmp_path / "never.json"
    code = main(["solve", str(scene), "--output", str(out), *TINY])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("redundant-mbd: error: ")
    assert "Traceback" not in err
    import re

    assert re.search(message, err), err
    assert not out.exists()


def test_bad_urdf_files(tmp_path, capsys):
    broken = _write(tmp_path / "broken.urdf", "<robot name='x'><link name='a'>")
    assert main(["inspect", str(broken)]) == 2
    assert "cannot parse URDF" in capsys.readouterr().err
    dangling = _write(
        tmp_path / "dangling.urdf",
        "<robot name='x'><link name='a'/>"
        "<joint name='j' type='revolute'><parent link='a'/><child link='b'/>"
        "<limit lower='-1' upper='1' velocity='1' effort='1'/></joint></robot>",
    )
    assert main(["inspect", str(dangling)]) == 2
    assert "dangling.urdf" in capsys.readouterr().err
    assert main(["inspect", str(tmp_path / "none.urdf")]) == 2
    assert "URDF file not found" in capsys.readouterr().err


def test_zero_velocity_limit_in_urdf(tmp_path, capsys):
    urdf = _write(
        tmp_path / "zero.urdf", PLANAR_URDF.read_text().replace('velocity="1.57"', 'velocity="0"')
    )
    scene = _write(
        tmp_path / "s.toml",
        FANBLADE.read_text()
        .replace('urdf = "planar_3r.urdf"', f'urdf = "{urdf}"', 1)
        .replace('urdf = "planar_3r.urdf"', f'urdf = "{PLANAR_URDF}"')
        .replace('"../paths/', f'"{FANBLADE.parents[1] / "paths"}/'),
    )
    assert main(["solve", str(scene), *TINY]) == 2
    err = capsys.readouterr().err
    assert "velocity limits" in err and "joint2" in err and "[tool_arm]" in err


@pytest.mark.parametrize(
    "args,message",
    [
        (["solve", str(FANBLADE), "--start", "8"], "--start 8"),
        (["solve", str(FANBLADE), "--steps", "0"], "must be > 0"),
        (["solve", str(FANBLADE), "--steps", "x"], "not an integer"),
        (["solve", str(FANBLADE), "--all-starts", "--output", "x.json"], "--output names one file"),
    ],
)
def test_bad_arguments(args, message, capsys):
    with pytest.raises(SystemExit) as info:
        code = main(args)
        raise SystemExit(code)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


def test_unreachable_path_is_an_input_error(tmp_path, capsys):
    scene = _scene_with(
        tmp_path, "workpiece_tcp_xyz = [0.0, 2.0, 0.0]", "workpiece_tcp_xyz = [0.0, 6.0, 0.0]"
    )
    assert main(["solve", str(scene), *TINY]) == 2
    assert "out of reach" in capsys.readouterr().err


@pytest.mark.parametrize(
    "content,message",
    [
        ("{", "invalid JSON"),
        ('{"schema": "other/1"}', "schema is 'other/1'"),
        ('{"schema": "redundant_mbd.result/1"}', "missing key"),
    ],
)
def test_bad_result_files(tmp_path, capsys, content, message):
    bad = _write(tmp_path / "bad.json", content)
    assert main(["verify", str(bad)]) == 2
    assert message in capsys.readouterr().err


def test_result_with_wrong_theta_shape(tmp_path, capsys):
    out = tmp_path / "r.json"
    assert main(["solve", str(FANBLADE), "--output", str(out), *TINY]) == 0
    doc = json.loads(out.read_text())
    doc["theta"] = doc["theta"][:5]
    out.write_text(json.dumps(doc))
    assert main(["verify", str(out)]) == 2
    assert "theta has shape (5, 10), expected (6, 10)" in capsys.readouterr().err


def test_console_script_runs():
    proc = subprocess.run(
        [sys.executable, "-m", "redundant_mbd.cli", "--version"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0 and "redundant-mbd" in proc.stdout
