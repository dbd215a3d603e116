"""Catalogue of bad inputs through the CLI (one-line error, exit 2, nothing written) and the API,
and the numerical edge cases of a solve."""

from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

from conftest import FANBLADE, PLANAR_URDF
from redundant_mbd import (
    Arm,
    CartesianPath,
    InputError,
    MBDSettings,
    MinTimeProblem,
    MonomialBasis,
    PathError,
    UnsupportedModelError,
    solve_mbd,
)
from redundant_mbd.cli import main

ROOT = FANBLADE.parents[1]
TINY = ["--method", "mbd", "--steps", "3", "--samples", "8", "--objective", "t_f"]


def _scene(
    tmp_path: Path,
    replace: dict[str, str] | None = None,
    path_text: str | None = None,
    urdf_text: str | None = None,
) -> Path:
    text = FANBLADE.read_text()
    urdf = PLANAR_URDF
    if urdf_text is not None:
        urdf = tmp_path / "arm.urdf"
        urdf.write_text(urdf_text)
    text = text.replace('urdf = "planar_3r.urdf"', f'urdf = "{urdf}"')
    path = ROOT / "paths" / "fanblade_leading_edge.csv"
    if path_text is not None:
        path = tmp_path / "path.csv"
        path.write_text(path_text)
    text = text.replace('file = "../paths/fanblade_leading_edge.csv"', f'file = "{path}"')
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    scene = tmp_path / "scene.toml"
    scene.write_text(text)
    return scene


GOOD_PATH = (ROOT / "paths" / "fanblade_leading_edge.csv").read_text()
PLANAR = PLANAR_URDF.read_text()

CASES = {
    "path file empty": ({}, "", None, "path file is empty"),
    "path with one point": ({}, "x,y\n0,0\n", None, "at least 2 points"),
    "duplicate consecutive points": ({}, "x,y\n0,0\n0,0\n1,0\n", None, "points 0 and 1 are equal"),
    "NaN in the path": ({}, "x,y\n0,0\nnan,1\n", None, "point 1 has a non-finite value"),
    "inf in the path": ({}, "x,y\n0,0\n1,inf\n", None, "point 1 has a non-finite value"),
    "wrong columns": ({}, "a,b\n0,0\n1,1\n", None, r"header \['a', 'b'\] is not one of"),
    "non-numeric cell": (
        {},
        "x,y\n0,0\n1,abc\n",
        None,
        "line 3, column 'y': 'abc' is not a number",
    ),
    "ragged row": ({}, "x,y\n0,0\n1\n", None, "line 3 has 1 cells, expected 2"),
    "NaN acceleration limit": (
        {"acceleration_limits = [35.0, 31.4, 20.0]": "acceleration_limits = [35.0, nan, 20.0]"},
        None,
        None,
        "acceleration_limits must be a list of finite numbers",
    ),
    "negative velocity override": (
        {
            "acceleration_limits = [35.0, 31.4, 20.0]": "acceleration_limits = [35.0, 31.4, 20.0]\n"
            "velocity_limits = [1.0, -1.0, 1.0]"
        },
        None,
        None,
        "velocity_limits must be finite and > 0",
    ),
    "velocity override of the wrong length": (
        {
            "acceleration_limits = [35.0, 31.4, 20.0]": "acceleration_limits = [35.0, 31.4, 20.0]\n"
            "velocity_limits = [1.0]"
        },
        None,
        None,
        "velocity_limits needs 3 values",
    ),
    "position_lower without position_upper": (
        {
            "acceleration_limits = [35.0, 31.4, 20.0]": "acceleration_limits = [35.0, 31.4, 20.0]\n"
            "position_lower = [-1.0, -1.0, -1.0]"
        },
        None,
        None,
        "give both position_lower and position_upper",
    ),
    "malformed TOML": ({"[path]": "[path"}, None, None, "invalid TOML"),
    "missing table": (
        {"[initial_guess]": "[initial_guesses]"},
        None,
        None,
        "unknown key 'initial_guesses'",
    ),
    "both kinds of starts": (
        {"tool_angles = [": "tool_rpys = [[0.0, 0.0, 0.0]]\ntool_angles = ["},
        None,
        None,
        "give either tool_angles",
    ),
    "angle tolerance without normals": (
        {"tolerance = 0.005": "tolerance = 0.005\nangle_tolerance = 0.1"},
        None,
        None,
        "angle_tolerance goes with a path that has normals",
    ),
    "unknown solver setting value": (
        {"seed = 0": 'seed = 0\nnoise = "loud"'},
        None,
        None,
        r"noise='loud': choose one of",
    ),
    "wrong solver type": (
        {"steps = 200": 'steps = "many"'},
        None,
        None,
        "solver.steps must be an integer",
    ),
    "SCP trust radius not positive": (
        {"seed = 0": "seed = 0\n[solver.scp]\ntrust_radius = 0.0"},
        None,
        None,
        r"\[solver.scp\] SCP setting trust_radius=0.0: must be a number > 0",
    ),
    "SCP unknown key": (
        {"seed = 0": "seed = 0\n[solver.scp]\ntrust = 0.1"},
        None,
        None,
        r"\[solver.scp\] unknown key 'trust'; valid keys: \['accept_ratio'",
    ),
    "SCP wrong type": (
        {"seed = 0": 'seed = 0\n[solver.scp]\niterations = "many"'},
        None,
        None,
        "solver.scp.iterations must be an integer",
    ),
    "SCP margins not decreasing": (
        {"seed = 0": "seed = 0\n[solver.scp]\nmargins = [0.01, 0.05]"},
        None,
        None,
        "margins=.*must be a non-empty, decreasing list",
    ),
    "SCP proximal weight negative": (
        {"seed = 0": "seed = 0\n[solver.scp]\nproximal_weight = -0.01"},
        None,
        None,
        r"\[solver.scp\] SCP setting proximal_weight=-0.01: must be a number >= 0",
    ),
    "SCP key of an earlier version": (
        {"seed = 0": "seed = 0\n[solver.scp]\npenalty_growth = 10.0"},
        None,
        None,
        r"\[solver.scp\] penalty_growth was removed: an infeasible start now runs a feasibility",
    ),
    "SCP unknown conic solver": (
        {"seed = 0": 'seed = 0\n[solver.scp]\nsolver = "gurobi"'},
        None,
        None,
        r"solver='gurobi': must be one of \['dense', 'clarabel'\]",
    ),
    "tree-shaped model": (
        {},
        None,
        PLANAR.replace(
            "</robot>",
            '<link name="extra"/><joint name="branch" type="revolute"><parent '
            'link="link1"/><child link="extra"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" '
            'velocity="1" effort="1"/></joint></robot>',
        ),
        "not a serial chain",
    ),
    "floating joint": (
        {},
        None,
        PLANAR.replace(
            'type="revolute">\n    <parent link="base_link"/>',
            'type="floating">\n    <parent link="base_link"/>',
        ),
        "JointModelFreeFlyer",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_scene_inputs_through_the_cli(tmp_path, capsys, case):
    replace, path_text, urdf_text, message = CASES[case]
    scene = _scene(tmp_path, replace, path_text, urdf_text)
    out = tmp_path / "out.json"
    code = main(["solve", str(scene), "--output", str(out), *TINY])
    err = capsys.readouterr().err
    assert code == 2, err
    assert err.startswith("redundant-mbd: error: ") and err.count("\n") == 1
    assert re.search(message, err), err
    assert "Traceback" not in err and not out.exists()


def test_unknown_example_robot_through_the_cli(tmp_path, capsys):
    text = FANBLADE.read_text().replace(
        'urdf = "planar_3r.urdf"', 'urdf = "example-robot-data:r2d2"', 1
    )
    scene = tmp_path / "s.toml"
    scene.write_text(text.replace('"../paths/', f'"{ROOT / "paths"}/'))
    assert main(["solve", str(scene), *TINY]) == 2
    err = capsys.readouterr().err
    assert "[tool_arm] urdf: unknown robot 'r2d2'" in err and str(scene) in err


def test_bad_pool_setting_through_the_cli(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("REDUNDANT_MBD_POOL", "fibers")
    out = tmp_path / "results"
    command = ["solve", str(FANBLADE), "--all-starts", "--output-dir", str(out)]
    assert main([*command, "--method", "scp", "--iterations", "2"]) == 2
    err = capsys.readouterr().err
    assert err == (
        "redundant-mbd: error: REDUNDANT_MBD_POOL must be one of processes, threads, got 'fibers'\n"
    )
    assert not out.exists()


@pytest.fixture(scope="module")
def good_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("good") / "r.json"
    assert main(["solve", str(FANBLADE), "--output", str(out), *TINY]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("command", ["verify", "replay", "plot", "export"])
@pytest.mark.parametrize(
    "damage,message",
    [
        (lambda d: d.update(schema="x/2"), "schema is 'x/2'"),
        (lambda d: d.pop("theta"), "missing key 'theta'"),
        (lambda d: d.update(theta=[[0.0] * 10] * 5), r"theta has shape \(5, 10\)"),
        (lambda d: d.update(joints=d["joints"][::-1]), "do not match the scene's"),
    ],
)
def test_bad_result_files_for_every_command(
    tmp_path, capsys, good_result, command, damage, message
):
    doc = json.loads(json.dumps(good_result))
    damage(doc)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    extra = {
        "replay": ["--html", str(tmp_path / "x.html")],
        "plot": ["--out", str(tmp_path / "p")],
        "export": ["--out", str(tmp_path / "x.csv")],
        "verify": [],
    }[command]
    assert main([command, str(bad), *extra]) == 2
    err = capsys.readouterr().err
    assert re.search(message, err), err
    assert not any(tmp_path.glob("x.*")) and not (tmp_path / "p").exists()


def test_start_infeasible_throughout_reports_best_error_and_exit_1(tmp_path, capsys):
    scene = _scene(tmp_path, {"tolerance = 0.005": "tolerance = 0.00001"})
    out = tmp_path / "r.json"
    assert main(["solve", str(scene), "--output", str(out), *TINY]) == 1
    doc = json.loads(out.read_text())
    assert doc["feasible"] is False
    assert doc["max_error"] <= doc["initial"]["max_error"]  # the best error reached is returned
    assert "NO" in capsys.readouterr().out


def test_nan_samples_are_excluded_and_counted(problem, guesses, monkeypatch):
    original = problem.project_evaluate_async

    def poisoned(theta, iterations, damping=1e-8, precision=None, stride=1, overlap=True):
        theta = np.array(theta)
        theta[::4, 0, 0] = np.nan  # a quarter of the samples break
        return original(theta, iterations, damping, precision, stride, overlap)

    monkeypatch.setattr(problem, "project_evaluate_async", poisoned)
    result = solve_mbd(problem, guesses[0].theta0, MBDSettings(steps=3, samples=16), rng=0)
    assert result.n_invalid == 3 * 4
    assert np.all(np.isfinite(result.theta)) and result.feasible


def test_no_motion_gives_zero_duration_and_infinite_speed(problem):
    theta = np.zeros(problem.theta_shape)
    theta[:, -1] = 0.3  # constant joints
    assert problem.speed_bound(theta) == 0.0 and problem.duration(theta) == 0.0
    assert np.isinf(problem.path_speed(theta))


def test_ill_conditioned_fit_warns_with_the_condition_number(dual_arm):
    path = CartesianPath(np.column_stack([np.linspace(0, 1, 200), np.zeros(200)]))
    problem = MinTimeProblem(dual_arm, path, 0.005, MonomialBasis(30))
    with pytest.warns(RuntimeWarning, match=r"ill-conditioned \(condition number \d"):
        problem.fit(np.zeros((6, 200)))
    quiet = MinTimeProblem(dual_arm, path, 0.005, MonomialBasis(9))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        quiet.fit(np.zeros((6, 200)))


def test_dense_check_is_reported_and_bounds_the_path_points(problem, guesses):
    ver = problem.verify(guesses[0].theta0)
    assert ver.dense_max_error >= ver.max_error - 1e-12  # the dense grid contains the points
    assert ver.dense_max_error < 1.5 * ver.max_error  # and the path is smooth between them


def test_api_errors(tmp_path, dual_arm):
    with pytest.raises(PathError, match="shape"):
        CartesianPath(np.zeros((3, 4)))
    with pytest.raises(InputError, match="tolerance must be a finite number > 0"):
        MinTimeProblem(dual_arm, CartesianPath(np.eye(2)), float("nan"))
    tree = tmp_path / "tree.urdf"
    tree.write_text(CASES["tree-shaped model"][2])
    with pytest.raises(UnsupportedModelError, match="not a serial chain"):
        Arm.from_urdf(tree, "tcp", [1.0] * 4)


def test_failed_write_leaves_no_file(tmp_path):
    from redundant_mbd import write_json_atomic

    target = tmp_path / "r.json"
    with pytest.raises(ValueError, match="Out of range float"):
        write_json_atomic({"t_f": float("nan")}, target)
    assert list(tmp_path.iterdir()) == []  # neither the file nor a temporary
    write_json_atomic({"t_f": 1.0}, target)
    assert json.loads(target.read_text()) == {"t_f": 1.0}
    assert target.stat().st_mode & 0o777 != 0o600  # the usual permissions, not mkstemp's


def test_a_urdf_is_validated_once_per_content(tmp_path, monkeypatch):
    """The yourdfpy checks run the first time a URDF's bytes are seen, not again (the marker
    lives in the kernel folder); an edited file is checked again, a bad one every time."""
    from redundant_mbd import cache, urdf
    from redundant_mbd.exceptions import URDFError

    monkeypatch.setattr(cache, "_KERNEL_DIR", tmp_path / "cache")
    checked: list[Path] = []
    real = urdf.inspect_urdf

    def counting(path):
        checked.append(Path(path))
        return real(path)

    monkeypatch.setattr(urdf, "inspect_urdf", counting)
    arm = tmp_path / "arm.urdf"
    arm.write_text(PLANAR_URDF.read_text())
    urdf.validate_urdf(arm)
    urdf.validate_urdf(arm)
    assert checked == [arm]
    arm.write_text(PLANAR_URDF.read_text().replace('velocity="1.75"', 'velocity="1.7"'))
    urdf.validate_urdf(arm)
    assert checked == [arm, arm]
    bad = tmp_path / "bad.urdf"
    bad.write_text(PLANAR_URDF.read_text().replace('<parent link="link1"/>', '<parent link="x"/>'))
    for _ in range(2):
        with pytest.raises(URDFError, match="not defined"):
            urdf.validate_urdf(bad)
    assert checked.count(bad) == 2
