"""The generated kernels: structural patterns, chains with odd structures against the NumPy
reference, one kernel per structure, and the on-disk cache across processes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from conftest import FANBLADE, THETA_ATOL, THETA_RTOL
from redundant_mbd import (
    Arm,
    BernsteinBasis,
    CartesianPath,
    DualArm,
    MinTimeProblem,
    MonomialBasis,
    cache,
    fast,
)
from redundant_mbd._kernelgen import chain_structure, vector_pattern

pytestmark = pytest.mark.skipif(
    not fast.AVAILABLE, reason="needs numba (a required dependency): pip install numba"
)

#: A one-joint workpiece arm whose axis is -x behind a quarter turn (fixed rotations with entries
#: of exactly +-1 and of about 6e-17).
WORKPIECE_URDF = """<?xml version="1.0"?>
<robot name="odd_workpiece">
  <link name="w0"/><link name="w1"/><link name="wt"/>
  <joint name="w_j1" type="revolute"><parent link="w0"/><child link="w1"/>
    <origin xyz="0 0 0.2" rpy="1.5707963267948966 0 0"/><axis xyz="-1 0 0"/>
    <limit lower="-3" upper="3" velocity="2.0" effort="1"/></joint>
  <joint name="w_tcp" type="fixed"><parent link="w1"/><child link="wt"/>
    <origin xyz="0 0.15 0.05" rpy="0 0 0"/></joint>
</robot>
"""

#: A tool arm that starts with a prismatic joint and has a joint about -z behind a half turn.
TOOL_URDF = """<?xml version="1.0"?>
<robot name="odd_tool">
  <link name="a0"/><link name="a1"/><link name="a2"/><link name="a3"/><link name="at"/>
  <joint name="a_j1" type="prismatic"><parent link="a0"/><child link="a1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-0.3" upper="0.6" velocity="0.5" effort="1"/></joint>
  <joint name="a_j2" type="revolute"><parent link="a1"/><child link="a2"/>
    <origin xyz="0.3 0 0.1" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="1.5" effort="1"/></joint>
  <joint name="a_j3" type="revolute"><parent link="a2"/><child link="a3"/>
    <origin xyz="0.25 0 0" rpy="0 0 3.141592653589793"/><axis xyz="0 0 -1"/>
    <limit lower="-3" upper="3" velocity="2.5" effort="1"/></joint>
  <joint name="a_tcp" type="fixed"><parent link="a3"/><child link="at"/>
    <origin xyz="0.1 0.02 0" rpy="0 0 0"/></joint>
</robot>
"""


@pytest.fixture(scope="module")
def odd_dual(tmp_path_factory):
    folder = tmp_path_factory.mktemp("odd")
    (folder / "work.urdf").write_text(WORKPIECE_URDF)
    (folder / "tool.urdf").write_text(TOOL_URDF)
    tool = Arm.from_urdf(folder / "tool.urdf", "at", [4.0] * 3, name="tool")
    work = Arm.from_urdf(
        folder / "work.urdf",
        "wt",
        [4.0],
        base_xyz=(0.45, 0.1, 0.3),
        base_rpy=(0, 0, 3.0),
        name="workpiece",
    )
    return DualArm(tool, work)


def _odd_problem(dual, backend, dim, normals):
    change = BernsteinBasis(9).change_to(MonomialBasis(9))
    rng = np.random.default_rng(7)
    mid = 0.5 * (dual.lower + dual.upper)
    theta = (mid[:, None] + np.cumsum(rng.normal(scale=0.05, size=(4, 10)), 1)) @ change.T
    q = (theta @ MonomialBasis(9).evaluate(np.linspace(0, 1, 50)).T).T
    pts = dual.chain.relative_position(q)[:, :dim]
    if normals:
        dirs = np.array([dual.relative_placement(qi).rotation[:, 2] for qi in q])
        path = CartesianPath(pts, normals=dirs)
        return MinTimeProblem(
            dual, path, 0.01, tool_axis="z", angle_tolerance=0.2, backend=backend
        ), theta
    return MinTimeProblem(dual, CartesianPath(pts), 0.01, backend=backend), theta


def test_patterns_take_near_constants_as_exact():
    assert vector_pattern([0.0, 1.0, -1.0, 0.3, 6e-17, 1 - 1e-15, -0.999]) == (0, 1, -1, 2, 0, 1, 2)
    rot = np.array([[[1.0, 0.0, 0.0], [0.0, 6.1e-17, -1.0], [0.0, 1.0, 6.1e-17]]])
    prismatic, rots, trans = chain_structure(rot, np.array([[0.0, 0.2, 0.0]]), np.array([]))
    assert prismatic == () and rots == (((1, 0, 0), (0, 0, -1), (0, 1, 0)),)
    assert trans == ((0, 2, 0),)


@pytest.mark.parametrize(("dim", "normals"), [(3, False), (2, False), (3, True)])
def test_odd_structures_match_reference(odd_dual, rng, dim, normals):
    fast_p, theta_true = _odd_problem(odd_dual, "numba", dim, normals)
    ref_p, _ = _odd_problem(odd_dual, "numpy", dim, normals)
    structure = fast_p._fast(None).structure
    # The structure has what the test is about: exact +-1 entries, a prismatic joint.
    assert structure.tool[0] == (True, False, False) and len(structure.workpiece[0]) == 1
    assert any(-1 in row for r in structure.workpiece[1] for row in r)
    change = BernsteinBasis(9).change_to(MonomialBasis(9))
    theta = theta_true + rng.normal(scale=0.02, size=(12, 4, 10)) @ change.T
    ev_f, ev_r = fast_p.evaluate(theta), ref_p.evaluate(theta)
    assert np.all(ev_r.max_error > 1e-4)
    np.testing.assert_allclose(ev_f.max_error, ev_r.max_error, atol=THETA_ATOL)
    np.testing.assert_allclose(ev_f.speed_bound, ev_r.speed_bound, rtol=THETA_RTOL)
    np.testing.assert_allclose(ev_f.position_violation, ev_r.position_violation, atol=THETA_ATOL)
    if normals:
        assert np.all(ev_r.max_angle_error > 1e-4)
        np.testing.assert_allclose(ev_f.max_angle_error, ev_r.max_angle_error, atol=THETA_ATOL)
    q0 = ref_p.joint_positions(theta)
    for stride in (1, 3):
        dq_f = ref_p.joint_positions(fast_p.project(theta, 2, stride=stride)) - q0
        dq_r = ref_p.joint_positions(ref_p.project(theta, 2, stride=stride)) - q0
        np.testing.assert_allclose(dq_f, dq_r, atol=1e-7 * np.abs(dq_r).max())


def test_asymmetric_limits_and_a_low_degree_match_reference(scene, rng):
    """The kernel's general path for one-sided velocity/acceleration limits (every problem built
    from arms has symmetric ones), and q', q'' from the control points' differences at degree 3
    (first and second differences of 4 control points)."""

    def make(backend: str) -> MinTimeProblem:
        p = MinTimeProblem(scene.dual_arm, scene.path, 0.005, MonomialBasis(3), backend=backend)
        p.velocity_lower = -0.4 * p.velocity_upper
        p.acceleration_lower = -2.5 * p.acceleration_upper
        return p

    fast_p, ref_p = make("numba"), make("numpy")
    q = scene.problem.joint_positions(scene.initial_guess(scene.tool_angles[0]).theta0)
    theta = fast_p.fit(q) + rng.normal(scale=0.05, size=(16, 6, 4))
    ev_f, ev_r = fast_p.evaluate(theta), ref_p.evaluate(theta)
    structure = fast_p._fast(None).structure
    assert not structure.symmetric and structure.n_coeffs == 4
    # q' has both signs, and V differs from that with symmetric limits (last line): the lower
    # limits decide V, so the test sees the one-sided code.
    qd = theta @ fast_p.p1.T
    assert (qd.max(axis=(1, 2)) > 0).all() and (qd.min(axis=(1, 2)) < 0).all()
    np.testing.assert_allclose(ev_f.speed_bound, ev_r.speed_bound, rtol=THETA_RTOL)
    np.testing.assert_allclose(ev_f.max_error, ev_r.max_error, atol=THETA_ATOL)
    np.testing.assert_allclose(ev_f.position_violation, ev_r.position_violation, atol=THETA_ATOL)
    symmetric = MinTimeProblem(scene.dual_arm, scene.path, 0.005, MonomialBasis(3), "numpy")
    assert not np.allclose(symmetric.speed_bound(theta), ev_r.speed_bound)


def test_one_kernel_per_structure(scene):
    """A chain with other link lengths (same structure) reuses the compiled kernel; another
    precision or task dimension is another kernel."""
    problem = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numba")
    k64 = problem._fast("float64")
    again = MinTimeProblem(
        problem.dual_arm, problem.path, problem.tolerance, backend="numba"
    )._fast("float64")
    assert again._kernel is k64._kernel
    assert problem._fast("float32")._kernel is not k64._kernel
    assert problem._fast("float32").structure.dtype == "float32"
    assert k64.structure.m == 2 and k64.structure.axis is None


COLD = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    from redundant_mbd import MinTimeProblem, Scene
    scene = Scene.load(sys.argv[1])
    problem = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numba")
    theta = scene.initial_guess(scene.tool_angles[0]).theta0[None].repeat(3, 0)
    t0 = time.perf_counter()
    ev = problem.evaluate(theta, "float32")
    kernels = problem._fast("float32")._kernel
    hits = [bool(f.stats.cache_hits) for f in (kernels.project, kernels.evaluate)]
    print(json.dumps({"e": ev.max_error.tolist(), "s": time.perf_counter() - t0, "hits": hits}))
    """
)


@pytest.mark.parametrize("helper", ["1", "0"])
def test_kernel_cache_is_reused_by_a_new_process(tmp_path, helper):
    """The generated module and numba's cache of it are written once; a second process loads the
    machine code (cache hits) and gets the same numbers. With the compile helper on, the first
    process compiles ``evaluate_block`` and loads ``project_block`` from the cache its helper
    process wrote; with it off, the first process compiles both."""
    env = dict(
        os.environ,
        REDUNDANT_MBD_KERNEL_DIR=str(tmp_path / "kernels"),
        NUMBA_CACHE_DIR=str(tmp_path / "numba"),
        REDUNDANT_MBD_COMPILE_HELPER=helper,
    )
    runs, files = [], []
    for _ in range(2):
        out = subprocess.run(
            [sys.executable, "-c", COLD, str(FANBLADE)],
            env=env,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        runs.append(json.loads(out.strip().splitlines()[-1]))
        files.append(sorted((tmp_path / "kernels").glob("kernel_*.py")))
    assert len(files[0]) == 1 and files[1] == files[0]  # generated once, for what was used
    assert runs[0]["hits"] == [helper == "1", False]
    assert runs[1]["hits"] == [True, True]
    assert runs[0]["e"] == runs[1]["e"]
    assert runs[1]["s"] < runs[0]["s"]


def test_a_failing_compile_helper_leaves_the_compile_to_this_process(scene, tmp_path, monkeypatch):
    """A helper that exits with an error (here: at once) costs nothing but its start: this
    process compiles both functions itself and the numbers are right."""
    monkeypatch.setattr(fast, "_HELPER", "import sys; sys.exit(3)")
    monkeypatch.setattr(cache, "_KERNEL_DIR", tmp_path)
    monkeypatch.setattr(fast, "_KERNELS", {})
    monkeypatch.setenv("REDUNDANT_MBD_COMPILE_HELPER", "1")
    started = []
    real = fast._compile_helper

    def spy(*args):
        helper = real(*args)
        started.append(helper)
        return helper

    monkeypatch.setattr(fast, "_compile_helper", spy)
    problem = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numba")
    reference = MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend="numpy")
    theta = scene.initial_guess(scene.tool_angles[0]).theta0[None].repeat(4, 0)
    theta = theta + np.linspace(0.0, 1e-3, 4)[:, None, None]
    projected, ev = problem.project_evaluate(theta, 2)
    kernels = problem._fast(None)._kernel
    assert kernels.new and len(started) == 1 and started[0].wait() == 3
    assert not kernels.project.stats.cache_hits and not kernels.evaluate.stats.cache_hits
    np.testing.assert_allclose(
        ev.max_error, reference.evaluate(projected).max_error, atol=THETA_ATOL
    )


NO_JIT = textwrap.dedent(
    """
    import sys
    import numpy as np
    from redundant_mbd import MinTimeProblem, Scene
    scene = Scene.load(sys.argv[1])
    fast, ref = (
        MinTimeProblem(scene.dual_arm, scene.path, scene.tolerance, backend=b)
        for b in ("numba", "numpy")
    )
    theta = scene.initial_guess(scene.tool_angles[0]).theta0[None].repeat(2, 0)
    print(np.abs(fast.evaluate(theta).max_error - ref.evaluate(theta).max_error).max())
    """
)


def test_generated_kernels_run_as_python_without_the_jit(tmp_path):
    """With ``NUMBA_DISABLE_JIT=1`` (numba's debugging mode) the generated functions run as plain
    Python: nothing to compile, the same numbers."""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1", REDUNDANT_MBD_KERNEL_DIR=str(tmp_path))
    out = subprocess.run(
        [sys.executable, "-c", NO_JIT, str(FANBLADE)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert float(out.strip().splitlines()[-1]) < THETA_ATOL  # metres


def test_unwritable_kernel_directory_falls_back_to_a_temporary_one(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("REDUNDANT_MBD_KERNEL_DIR", str(blocker / "kernels"))  # under a file
    monkeypatch.setattr(cache, "_KERNEL_DIR", None)
    folder = cache.kernel_directory()
    assert folder.is_dir() and not folder.is_relative_to(tmp_path)
    (folder / "x").write_text("ok")  # writable
    monkeypatch.setenv("REDUNDANT_MBD_KERNEL_DIR", str(tmp_path / "mine"))
    monkeypatch.setattr(cache, "_KERNEL_DIR", None)
    assert cache.kernel_directory() == tmp_path / "mine" and (tmp_path / "mine").is_dir()


def test_a_damaged_kernel_cache_is_recompiled_with_one_warning_line(tmp_path):
    """What a crashed machine leaves: every numba file under the kernel folder truncated to 100
    bytes. ``solve --method mbd`` then says so in one line, recompiles and solves (the same
    answer as before the damage); the next run loads the healed cache and says nothing."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}  # next to the kernels
    env["REDUNDANT_MBD_KERNEL_DIR"] = str(tmp_path / "kernels")
    command = [sys.executable, "-m", "redundant_mbd.cli", "solve", str(FANBLADE), "--method"]
    command += ["mbd", "--steps", "3", "--samples", "16", "--objective", "t_f"]
    command += ["--output-dir", str(tmp_path)]

    def solve() -> tuple[str, float]:
        run = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
        assert run.returncode == 0, run.stderr
        doc = json.loads((tmp_path / "fanblade_start0.json").read_text())
        return run.stderr, doc["t_f"]

    _, before = solve()
    damaged = [f for f in (tmp_path / "kernels").rglob("*") if f.suffix in (".nbi", ".nbc")]
    assert damaged  # numba cached the kernels there
    for f in damaged:
        f.write_bytes(f.read_bytes()[:100])
    healing, after = solve()
    assert "Traceback" not in healing
    warnings = [line for line in healing.splitlines() if "kernel cache" in line]
    assert len(warnings) == 1 and "recompiling" in warnings[0], repr(healing)
    assert after == before  # the same machine code, the same seed
    quiet, again = solve()
    assert "kernel cache" not in quiet and again == before
