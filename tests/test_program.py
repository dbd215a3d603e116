"""Programs (run-up, process, run-out): every limit in every phase on the exact motion and on
samples, the joins, the process phase against the plan, the files controllers read, the
reachability checks and their advice, the plan options behind them, and bad input."""

from __future__ import annotations

import csv
import dataclasses
import itertools
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from conftest import THETA_RTOL, fanblade_copy
from redundant_mbd import InputError, Scene
from redundant_mbd.basis import poly_range
from redundant_mbd.cli import main
from redundant_mbd.program import (
    PHASES,
    ProgramError,
    build_program,
    largest_speed_scale,
    ruckig_segments,
)
from redundant_mbd.results import read_result
from redundant_mbd.trajectory import Trajectory

ruckig = pytest.importorskip("ruckig", reason="needs ruckig (a required dependency)")
yaml = pytest.importorskip("yaml", reason="needs PyYAML (a required dependency)")

#: Ratios to the limits may reach 1 by rounding of the time scaling (RATE_LIMIT_SLACK).
LIMIT = 1.0 + 1e-9
PROGRAM_KEYS = "[problem]\ntolerance = 0.005"
FOR_PROGRAM = "[problem]\nreachable_from_rest = true\njerk_limited = true\ntolerance = 0.005"


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A fan-blade plan solved for a program (reachable from rest, jerk-limited), start 0, and a
    plain minimum-time plan of the same start: (scene file, program plan, plain plan)."""
    folder = tmp_path_factory.mktemp("program")
    scene = fanblade_copy(folder, replace={PROGRAM_KEYS: FOR_PROGRAM})
    plain_scene = fanblade_copy(folder, name="plain.toml")
    out, plain = folder / "plan.json", folder / "plain.json"
    assert main(["solve", str(scene), "--start", "0", "--output", str(out)]) == 0
    assert main(["solve", str(plain_scene), "--start", "0", "--output", str(plain)]) == 0
    return scene, out, plain


@pytest.fixture(scope="module")
def program(planned):
    scene, out, _ = planned
    return build_program(read_result(out), Scene.load(scene)), Scene.load(scene)


def test_polynomial_range_is_exact(rng):
    """The extrema of every derivative from the roots, against a dense grid: never below it
    (nothing missed) and within the grid's own error above it."""
    theta = rng.normal(size=(6, 10))
    s = np.linspace(0.0, 1.0, 200_001)
    for order in range(4):
        lo, hi = poly_range(theta, order)
        values = np.stack([np.polyval(np.polyder(r, order) if order else r, s) for r in theta])
        scale = np.abs(values).max()
        assert np.all(hi >= values.max(axis=1) - 1e-12 * scale)
        assert np.all(lo <= values.min(axis=1) + 1e-12 * scale)
        assert np.allclose(hi, values.max(axis=1), atol=1e-8 * scale)
        assert np.allclose(lo, values.min(axis=1), atol=1e-8 * scale)


def test_ruckig_segments_reproduce_ruckig(rng):
    """The constant-jerk segments read from ruckig's profiles (brake pre-phase included: the
    current state below passes its velocity limit while it brakes) integrate to ruckig's own
    states at any time."""
    inp = ruckig.InputParameter(3)
    inp.current_position, inp.current_velocity = [0.0, 0.1, -0.2], [1.5, 0.0, -0.3]
    inp.current_acceleration = [10.0, 0.0, 2.0]
    inp.target_position, inp.target_velocity = [0.0, 0.3, 0.1], [0.0, 0.4, 0.0]
    inp.target_acceleration = [0.0, -1.0, 0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [1.57] * 3, [20.0] * 3, [400.0] * 3
    traj = ruckig.Trajectory(3)
    ruckig.Ruckig(3).calculate(inp, traj)
    for dof in range(3):
        segments = ruckig_segments(traj, dof)
        assert sum(seg.duration for seg in segments) == pytest.approx(traj.duration, abs=1e-12)
        for t in np.linspace(0.0, traj.duration, 97):
            seg = next(g for g in reversed(segments) if g.t0 <= t + 1e-15)
            tau = t - seg.t0
            p = seg.p + seg.v * tau + seg.a * tau**2 / 2 + seg.j * tau**3 / 6
            v = seg.v + seg.a * tau + seg.j * tau**2 / 2
            a = seg.a + seg.j * tau
            want = [x[dof] for x in traj.at_time(float(t))]
            np.testing.assert_allclose([p, v, a], want, atol=1e-9)
    # The brake phase of dof 0 passes 1.57 rad/s (1.5 + 10**2 / (2 * 400) = 1.625): ruckig does
    # not refuse such a current state, which is why programs check the end state first.
    peak = max(
        abs(seg.v + seg.a * tau + seg.j * tau**2 / 2)
        for seg in ruckig_segments(traj, 0)
        for tau in np.linspace(0, seg.duration, 50)
    )
    assert peak > 1.6


def test_every_phase_within_every_limit(program):
    """Exact ratios <= 1 in every phase, and samples at 2 kHz (finite-difference jerk included)
    never above the exact ratios: the exact check is not optimistic."""
    prog, _ = program
    exact = prog.limit_ratios()
    assert set(exact) == set(PHASES)
    for lim in exact.values():
        assert lim.within
        assert max(lim.velocity, lim.acceleration, lim.jerk) <= LIMIT
    smp = prog.sample(2000.0)
    jerk = np.abs(np.diff(smp.qdd, axis=0)) / np.diff(smp.t)[:, None]
    for k, phase in enumerate(PHASES):
        sel = smp.phase == k
        lim = exact[phase]
        assert (np.abs(smp.qd[sel]) / prog.velocity_limits).max() <= lim.velocity + 1e-12
        assert (np.abs(smp.qdd[sel]) / prog.acceleration_limits).max() <= lim.acceleration + 1e-12
        assert np.all(smp.q[sel] >= prog.lower) and np.all(smp.q[sel] <= prog.upper)
    assert (jerk / prog.jerk_limits).max() <= LIMIT
    # A minimum-time plan sits on its limits: the process phase reaches them.
    assert exact["process"].velocity > 0.99 or exact["process"].acceleration > 0.99
    assert exact["run-up"].jerk == pytest.approx(1.0, abs=1e-9)  # ruckig is time-optimal


def test_joins_are_continuous(program):
    """Position, velocity and acceleration of ruckig's phases at the joins equal the plan's
    states there (to 1e-9 of the quantity's own scale)."""
    prog, _ = program
    T = prog.process_duration
    q, qd, qdd = prog.process.sample(np.array([0.0, T]))
    up = prog.run_up.at_time(prog.run_up_duration)
    out = prog.run_out.at_time(0.0)
    for got, want in ((up, (q[0], qd[0], qdd[0])), (out, (q[1], qd[1], qdd[1]))):
        for g, w, scale in zip(
            got, want, (1.0, prog.velocity_limits, prog.acceleration_limits), strict=True
        ):
            assert np.all(np.abs(np.asarray(g) - w) <= 1e-9 * scale)
    # The run-up starts and the run-out ends at rest, at home.
    start = prog.run_up.at_time(0.0)
    end = prog.run_out.at_time(prog.run_out_duration)
    np.testing.assert_allclose(start[0], prog.home_start, atol=1e-12)
    np.testing.assert_allclose(end[0], prog.home_end, atol=1e-9)
    assert np.abs(np.concatenate([start[1], start[2], end[1], end[2]])).max() <= 1e-9


def test_process_phase_is_the_plan(planned, program):
    """The process phase is the plan's q(s) at s = (t - t_up) / T, T = t_f * stretch / scale,
    with a stretch of parts per million; it equals `export` of the plan at duration T."""
    _, out, _ = planned
    prog, _ = program
    doc = read_result(out)
    assert prog.speed_scale == 1.0 and 1.0 <= prog.stretch < 1.0 + 1e-4
    assert prog.process_duration == pytest.approx(doc["t_f"] * prog.stretch, rel=1e-15)
    smp = prog.sample(500.0)
    sel = smp.phase == 1
    t = smp.t[sel] - prog.tool_on[0]
    plan = Trajectory(np.asarray(doc["theta"]), prog.process_duration, prog.joints)
    q, qd, _qdd = plan.sample(t)
    # Two evaluations of one polynomial at times computed in two ways: equal up to float64
    # rounding of the time (~1e-15 s; the rounding differs with the CPU and BLAS) times the
    # rates (|qd| < 1e2 rad/s, |qdd| < 1e3 rad/s^2 here).
    np.testing.assert_allclose(smp.q[sel], q, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(smp.qd[sel], qd, rtol=0.0, atol=1e-10)
    # Against the plan's own clock (the file of `export`): the same path, time scaled by stretch.
    q_export, qd_export, _ = Trajectory.from_result(doc).sample(t / prog.stretch)
    np.testing.assert_allclose(q, q_export, rtol=0, atol=1e-12)
    np.testing.assert_allclose(qd * prog.stretch, qd_export, rtol=THETA_RTOL)


def test_cli_writes_the_files_controllers_read(planned, tmp_path, capsys):
    _scene, out, _ = planned
    folder = tmp_path / "prog"
    assert main(["program", str(out), "--out", str(folder), "--rate", "250"]) == 0
    printed = capsys.readouterr().out
    assert "cycle" in printed and "run-up" in printed
    summary = json.loads((folder / "program.json").read_text())
    with (folder / "program.csv").open() as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    assert header[:3] == ["t [s]", "phase", "tool_on"]
    assert len(header) == 3 + 3 * 6
    t = np.array([float(r[0]) for r in body])
    phases = [r[1] for r in body]
    tool = np.array([int(r[2]) for r in body])
    assert np.all(np.diff(t) > 0)
    assert phases[0] == "run-up" and phases[-1] == "run-out"
    assert [p for k, p in enumerate(phases) if k == 0 or p != phases[k - 1]] == list(PHASES)
    on = summary["tool_on"]
    assert np.all((tool == 1) == ((t >= on[0] - 1e-12) & (t <= on[1] + 1e-12)))
    assert np.all((tool == 1) == (np.array(phases) == "process"))  # labels and the tool agree
    # The joins are samples (to the nanosecond of a ROS 2 time stamp).
    assert np.any(np.isclose(t, on[0], rtol=0, atol=1e-9))
    assert np.any(np.isclose(t, on[1], rtol=0, atol=1e-9))
    assert np.diff(t).max() <= 1 / 250 + 1e-12
    durations = summary["durations"]
    assert summary["cycle_time"] == pytest.approx(sum(durations.values()), rel=1e-12)
    assert t[-1] == pytest.approx(summary["cycle_time"], rel=1e-12)
    for phase in PHASES:
        lim = summary["limits"][phase]
        assert max(lim["velocity"], lim["acceleration"], lim["jerk"]) <= LIMIT
    assert summary["source"] == str(out)
    for arm, names in (("workpiece", 3), ("tool", 3)):
        msg = yaml.safe_load((folder / f"{arm}_trajectory.yaml").read_text())
        assert msg["joint_names"] == ["joint1", "joint2", "joint3"][:names]
        assert len(msg["points"]) == len(body)
        stamps = [
            p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
            for p in msg["points"]
        ]
        assert np.all(np.diff(stamps) > 0)
        np.testing.assert_allclose(stamps, t, atol=1e-9)
        for point in msg["points"]:
            assert set(point) == {
                "positions",
                "velocities",
                "accelerations",
                "effort",
                "time_from_start",
            }
            assert (
                len(point["positions"])
                == len(point["velocities"])
                == len(point["accelerations"])
                == names
            )
            assert 0 <= point["time_from_start"]["nanosec"] < 10**9
        col = header.index(f"{arm}/joint2/q [rad]")
        np.testing.assert_array_equal(
            [p["positions"][1] for p in msg["points"]], [float(r[col]) for r in body]
        )


def test_homes_from_the_scene_and_the_command_line(planned, tmp_path):
    """A scene's home is where the program starts and ends; --home-tool overrides it."""
    scene_file, out, _ = planned
    scene = Scene.load(scene_file)
    doc = read_result(out)
    q0 = Trajectory.from_result(doc).sample(np.array([0.0]))[0][0]
    tool0 = scene.dual_arm.split(q0)[0]
    home = tool0 + np.array([0.1, -0.1, 0.05])
    prog = build_program(doc, scene, home_tool=home)
    np.testing.assert_allclose(prog.run_up.at_time(0.0)[0][3:], home, atol=1e-12)
    np.testing.assert_allclose(prog.run_out.at_time(prog.run_out_duration)[0][3:], home, atol=1e-9)
    assert all(lim.within for lim in prog.limit_ratios().values())
    text = (
        Path(scene_file)
        .read_text()
        .replace(
            'tcp_frame = "tcp"\nbase_xyz = [0.0, 0.0, 0.0]',
            f'tcp_frame = "tcp"\nbase_xyz = [0.0, 0.0, 0.0]\nhome = {list(map(float, home))}',
            1,
        )
    )
    homed = tmp_path / "homed.toml"
    homed.write_text(text)
    prog2 = build_program(doc, Scene.load(homed))
    np.testing.assert_allclose(prog2.home_start[3:], home, atol=0)
    prog3 = build_program(doc, Scene.load(homed), home_tool=tool0)
    np.testing.assert_allclose(prog3.home_start[3:], tool0, atol=0)


def test_plain_minimum_time_plan_is_refused_with_advice_that_works(planned):
    """The paper's plan (no jerk limit, ends at full speed) cannot be programmed at its own
    speed; the message names the joint and a speed scale, and that scale works."""
    scene_file, _, plain = planned
    scene, doc = Scene.load(scene_file), read_result(plain)
    with pytest.raises(ProgramError, match=r"jerk limit of (tool|workpiece)/joint\d") as info:
        build_program(doc, scene)
    message = str(info.value)
    assert "\n" not in message and "jerk_limited = true" in message
    advised = float(message.rsplit("speed scale of ", 1)[1].split()[0])
    largest = largest_speed_scale(doc, scene)
    assert advised <= largest < advised * 1.01
    prog = build_program(doc, scene, speed_scale=advised)
    assert all(lim.within for lim in prog.limit_ratios().values())


@pytest.mark.parametrize("end", ["start", "end"])
def test_unreachable_start_and_unstoppable_end(planned, end):
    """A joint that brakes into the path's start (or speeds up into its end) passes
    ``|qd| + qdd^2 / (2 j)`` on its way from (to) rest: with a jerk limit below
    ``qdd^2 / (2 (v - |qd|))`` that is above its velocity limit, and the run-up target (run-out
    start) is refused in one line naming the joint and a scale that works. The plan: every
    joint at rest at the fan-blade plan's start but one, on a parabola in time (no jerk in the
    process) at 0.8 v with 0.5 a braking at the start (accelerating at the end)."""
    scene_file, _, plain = planned
    doc = read_result(plain)
    scene = Scene.load(scene_file)
    dual = scene.dual_arm
    k = 1
    v, a = dual.velocity_limits[k], dual.acceleration_limits[k]
    duration, u, w = v / a, 0.8 * v, 0.5 * a  # |qd| from 0.8 v to 0.3 v
    theta = np.zeros_like(np.asarray(doc["theta"]))
    theta[:, -1] = Trajectory.from_result(doc).sample(np.array([0.0]))[0][0]
    # monomial coefficients, the highest power first: q = theta[-1] + theta[-2] s + theta[-3] s^2
    if end == "start":  # qd(0) = u, qdd = -w
        theta[k, -3:-1] = -0.5 * w * duration**2, u * duration
    else:  # qd(T) = u, qdd = +w
        theta[k, -3:-1] = 0.5 * w * duration**2, (u - w * duration) * duration
    plan = {**doc, "theta": theta.tolist(), "t_f": duration}
    _, qd, qdd = Trajectory.from_result(plan).sample(np.array([0.0, duration]))
    at = 0 if end == "start" else 1
    assert qd[at, k] == pytest.approx(u) and abs(qdd[at, k]) == pytest.approx(w)
    jerk = np.full(dual.n_joints, 1e6)
    jerk[k] = 0.5 * w**2 / (2.0 * (v - u))  # passes 1.2 v on the way
    scene = dataclasses.replace(
        scene,
        tool_arm=dataclasses.replace(scene.tool_arm, jerk_limits=tuple(jerk[dual.tool_slice])),
        workpiece_arm=dataclasses.replace(
            scene.workpiece_arm, jerk_limits=tuple(jerk[dual.workpiece_slice])
        ),
    )
    name = f"{dual.joints[k].arm}/{dual.joints[k].name}"
    phase = "run-up to" if end == "start" else "run-out from"
    with pytest.raises(
        ProgramError, match=rf"{phase} the path's {end} is impossible: {name} is at"
    ):
        build_program(plan, scene)
    try:
        build_program(plan, scene)
    except ProgramError as exc:
        message = str(exc)
    assert "\n" not in message and "reachable_from_rest = true" in message
    advised = float(message.split("speed scale of ")[1].split()[0])
    assert 0.0 < advised < 1.0
    prog = build_program(plan, scene, speed_scale=advised)
    assert all(lim.within for lim in prog.limit_ratios().values())


def test_plan_options_are_kept_by_the_time_scaling(scene):
    """V with ``jerk_limited`` and ``reachable_from_rest`` against a brute-force reference: the
    smallest t (bisection) at which every limit holds at the path points and the reduced limits
    at the ends; and `verify` checks the exact reachability condition."""
    base = dataclasses.replace(scene, reachable_from_rest=True, jerk_limited=True)
    problem = base.problem
    theta = scene.initial_guess(scene.starts[0]).theta0
    s = problem.path.s
    basis = problem.basis
    rows = [basis.evaluate(s, k) @ theta.T for k in (1, 2, 3)]  # (N, n)
    ends = [basis.evaluate(np.array([0.0, 1.0]), k) @ theta.T for k in (1, 2)]

    def ok(t):
        return (
            np.all(np.abs(rows[0]) / t <= problem.velocity_upper)
            and np.all(np.abs(rows[1]) / t**2 <= problem.acceleration_upper)
            and np.all(np.abs(rows[2]) / t**3 <= problem.jerk_limits)
            and np.all(np.abs(ends[0]) / t <= problem.rest_velocity)
            and np.all(np.abs(ends[1]) / t**2 <= problem.rest_acceleration)
        )

    lo, hi = 1e-3, 100.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    assert float(problem.duration(theta)) == pytest.approx(hi, rel=1e-12)
    batch = problem.evaluate(np.stack([theta, theta]))  # the kernels' path adds the terms too
    np.testing.assert_allclose(np.sqrt(batch.speed_bound), hi, rtol=THETA_RTOL)
    ver = problem.verify(theta)
    assert ver.rest_reachability is not None and ver.rest_reachability <= 1.0
    assert ver.max_jerk_ratio == pytest.approx(1.0, abs=1e-9) or ver.max_jerk_ratio < 1.0
    # The conservative pair keeps the exact condition: |qd| + qdd^2 / (2 j) <= v.
    v, a, j = problem.velocity_upper, problem.acceleration_upper, problem.jerk_limits
    assert np.all(problem.rest_velocity + problem.rest_acceleration**2 / (2 * j) <= v * (1 + 1e-12))
    assert np.all(problem.rest_acceleration <= a)


@pytest.mark.parametrize("method", ["scp", "mbd", "bilevel", "cmaes"])
def test_every_solver_plans_for_a_program(scene, method):
    """Plans of the solvers with both options verify the reachability and make a program (ipopt:
    tests/test_nlp_baselines.py)."""
    from redundant_mbd.solvers.mbd import MBDSettings
    from redundant_mbd.solvers.registry import solve

    if method == "cmaes":
        pytest.importorskip("cma", reason="needs cma: pip install '.[baselines]'")

    opts = dataclasses.replace(scene, reachable_from_rest=True, jerk_limited=True)
    problem = opts.problem
    theta0 = opts.initial_guess(opts.starts[0]).theta0[None]
    settings = None  # each method's defaults, MBD's budget below
    (result,) = solve(
        method, problem, theta0, MBDSettings(steps=20, samples=32), rng=0, method_settings=settings
    )
    ver = problem.verify(result.theta)
    assert ver.feasible and ver.rest_reachability <= 1.0 + 1e-9
    assert ver.duration <= float(problem.duration(theta0[0])) * (1 + 1e-12)
    prog = build_program(SimpleNamespace(theta=result.theta, duration=ver.duration), opts)
    assert all(lim.within for lim in prog.limit_ratios().values())


@pytest.mark.parametrize(
    "args, message",
    [
        (["--home-tool", "0.1", "0.2"], "home needs 3 values"),
        (["--home-tool", "0.1", "0.2", "9.0"], "outside its position limits"),
        (["--home-workpiece", "a", "b", "c"], "'a' is not a number"),
        (["--rate", "0"], "--rate must be > 0 Hz"),
        (["--rate", "-5"], "--rate must be > 0 Hz"),
        (["--speed-scale", "0"], "must be in (0, 1]"),
        (["--speed-scale", "1.5"], "must be in (0, 1]"),
        (["--speed-scale", "fast"], "is not a number"),
    ],
)
def test_bad_program_arguments(planned, tmp_path, capsys, args, message):
    _, out, _ = planned
    folder = tmp_path / "never"
    assert _exit_code(["program", str(out), "--out", str(folder), *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not folder.exists()


def test_bad_jerk_limits_damaged_result_and_unprogrammable_plan(planned, tmp_path, capsys):
    scene_file, out, plain = planned
    bad = fanblade_copy(
        tmp_path,
        name="bad.toml",
        replace={
            "acceleration_limits = [35.0, 31.4, 20.0]\n\n[workpiece_arm]": "acceleration_limits = [35.0, 31.4, 20.0]\njerk_limits = [700.0, 0.0, 400.0]\n\n[workpiece_arm]"
        },
    )
    folder = tmp_path / "never"
    assert main(["program", str(out), "--scene", str(bad), "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "jerk_limits must be finite and > 0" in err and "[tool_arm]" in err
    damaged = tmp_path / "damaged.json"
    damaged.write_text(out.read_text()[:200])
    assert main(["program", str(damaged), "--out", str(folder)]) == 2
    assert str(damaged) in capsys.readouterr().err
    assert main(["program", str(plain), "--scene", str(scene_file), "--out", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "jerk limit" in err and "speed scale of" in err and len(err.strip().splitlines()) == 1
    assert not folder.exists()
    with pytest.raises(InputError, match="speed scale must be in"):
        build_program(read_result(out), Scene.load(scene_file), speed_scale=0.0)


def _exit_code(argv: list[str]) -> int:
    """The CLI's exit code, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def test_replay_plays_the_whole_program(program):
    """The replay of a program lasts its cycle; the traced path is parked out of view while the
    tool is off and in place while it is on; the arms start at home."""
    from redundant_mbd.viz import MeshcatServer, build_replay, static_html
    from redundant_mbd.viz.meshcat_replay import FPS

    prog, scene = program
    with MeshcatServer.start() as server:
        replay = build_replay(scene.problem, prog, server.visualizer())
        assert len(static_html(replay)) > 1000
    assert replay.duration == pytest.approx(prog.cycle_time)
    clip = next(c for p, c in replay.animation.clips.items() if p.lower().endswith("part/traced"))
    frames = np.array(clip.tracks["position"].frames, dtype=float)
    z = np.array(clip.tracks["position"].values, dtype=float)[:, 2]
    t = frames / FPS
    on = (t >= prog.tool_on[0]) & (t <= prog.tool_on[1])
    assert on.any() and (~on).any()
    assert np.all(z[on] == 0.0) and np.all(z[~on] < -1e3)


def test_solve_table_has_the_cycle_time(planned, tmp_path, capsys):
    """The solve table's cycle and speed-scale columns: the program at full speed for a plan
    made for it, at the largest speed scale for the paper's plan; both as `program` builds."""
    from test_cli import _table

    scene, _, _ = planned
    plain_scene = fanblade_copy(tmp_path, name="plain.toml")
    for file, full_speed in ((scene, True), (plain_scene, False)):
        out = tmp_path / f"{Path(file).stem}.json"
        assert main(["solve", str(file), "--start", "0", "--output", str(out)]) == 0
        printed = capsys.readouterr().out
        row = _table(printed)[str(out)]
        doc, arms = read_result(out), Scene.load(file)
        scale = 1.0 if full_speed else largest_speed_scale(doc, arms)
        prog = build_program(doc, arms, speed_scale=scale)
        assert float(row["cycle (s)"]) == pytest.approx(prog.cycle_time, abs=5e-4)
        assert float(row["speed scale"]) == pytest.approx(scale, abs=5e-4)
        assert (scale == 1.0) == full_speed
        assert "cycle: run-up from rest + process + run-out" in printed


def test_speed_scale_auto_and_position_limits(planned, tmp_path, capsys):
    """`--speed-scale auto` runs the paper's plan at the largest scale that works; with position
    limits that leave no room for the run-up's back-off the error names the joint and the fixes,
    and the largest speed scale that works is found below it."""
    scene_file, out, plain = planned
    folder = tmp_path / "auto"
    assert (
        main(
            [
                "program",
                str(plain),
                "--scene",
                str(scene_file),
                "--out",
                str(folder),
                "--speed-scale",
                "auto",
            ]
        )
        == 0
    )
    summary = json.loads((folder / "program.json").read_text())
    assert 0.3 < summary["speed_scale"] < 0.4
    # Limits shrunk to the plan's own range (plus 1 mrad): the run-up backs off beyond them.
    doc = read_result(out)
    scene = Scene.load(scene_file)
    q = Trajectory.from_result(doc).sample(np.linspace(0, doc["t_f"], 2001))[0]
    lo, hi = q.min(axis=0) - 1e-3, q.max(axis=0) + 1e-3
    tight = dataclasses.replace(
        scene,
        tool_arm=dataclasses.replace(
            scene.tool_arm, position_lower=tuple(lo[3:]), position_upper=tuple(hi[3:])
        ),
        workpiece_arm=dataclasses.replace(
            scene.workpiece_arm, position_lower=tuple(lo[:3]), position_upper=tuple(hi[:3])
        ),
    )
    with pytest.raises(
        ProgramError, match=r"passes the position limits of (tool|workpiece)/joint\d"
    ) as info:
        build_program(doc, tight)
    message = str(info.value)
    assert "\n" not in message and "--speed-scale auto" in message
    scale = largest_speed_scale(doc, tight)
    assert 0 < scale < 1
    prog = build_program(doc, tight, speed_scale=scale)
    assert all(lim.within for lim in prog.limit_ratios().values())
    with pytest.raises(ProgramError, match="position limits"):
        build_program(doc, tight, speed_scale=min(1.0, scale * 1.01))


def test_a_process_that_passes_a_position_limit_gets_no_speed_scale(planned):
    """A plan whose process phase itself passes a position limit (here: between its path
    points, by 1 µrad below the polynomial's exact maximum): no speed scale removes that, so
    the largest one is 0 and there is no program, without searching scales down to nothing."""
    from redundant_mbd.program import fastest_program

    scene_file, out, _ = planned
    doc = read_result(out)
    scene = Scene.load(scene_file)
    _, hi = poly_range(Trajectory.from_result(doc).theta, 0)
    lower, upper = scene.dual_arm.lower.copy(), scene.dual_arm.upper.copy()
    upper[0] = hi[0] - 1e-6  # workpiece/joint1: the first row of theta (workpiece, then tool)
    n = sum(name.startswith("workpiece/") for name in scene.dual_arm.joint_names)
    tight = dataclasses.replace(
        scene,
        workpiece_arm=dataclasses.replace(
            scene.workpiece_arm,
            position_lower=tuple(lower[:n]),
            position_upper=tuple(upper[:n]),
        ),
    )
    with pytest.raises(ProgramError, match="process passes the position limits"):
        build_program(doc, tight, speed_scale=0.01)
    assert largest_speed_scale(doc, tight) == 0.0
    assert fastest_program(doc, tight) is None


def test_run_up_that_hits_an_obstacle_is_refused(tmp_path, monkeypatch):
    """Ruckig does not avoid collisions: with a ball where the tool passes during the run-up
    only (the plan itself stays clear of it) and no via configuration allowed, the program is
    refused in one line naming the bodies; without the ball it builds, with the run-up's and
    run-out's clearance recorded."""
    from redundant_mbd.program import detour

    raised = {"base_xyz = [0.0, 4.0, 0.0]": "base_xyz = [0.0, 4.0, 0.2]", PROGRAM_KEYS: FOR_PROGRAM}
    table = '\n[collision]\nclearance = 0.02\ngeometry = "visual"\n'
    free = Scene.load(fanblade_copy(tmp_path, name="free.toml", replace=raised))
    out = tmp_path / "plan.json"
    assert main(["solve", str(free.file), "--start", "0", "--output", str(out)]) == 0
    doc = read_result(out)
    checked = Scene.load(fanblade_copy(tmp_path, name="checked.toml", replace=raised, append=table))
    # A home away from the path: the run-up comes from there.
    q0 = Trajectory.from_result(doc).sample(np.array([0.0]))[0][0]
    home = checked.dual_arm.split(q0)[0] + np.array([0.6, -0.5, 0.4])
    prog = build_program(doc, checked, home_tool=home)
    assert prog.clearance is not None and min(prog.clearance.values()) >= 0.02
    # The tool TCP during the run-up, where it is farthest from its sweep during the process and
    # from the home (a home inside an obstacle is another error).
    dual = checked.dual_arm
    t_up = np.linspace(0.0, prog.run_up_duration, 200)
    t_proc = np.linspace(*prog.tool_on, 400)
    tcp = lambda times: np.array(  # noqa: E731
        [dual.tool.tcp_placement(dual.split(q)[0]).translation for q in prog.evaluate(times)[0]]
    )
    up, sweep = tcp(t_up), tcp(t_proc)
    gap = np.linalg.norm(up[:, None] - sweep[None], axis=-1).min(axis=1)
    gap = np.minimum(gap, np.linalg.norm(up - up[0], axis=1))
    ball = up[int(np.argmax(gap))]
    assert gap.max() > 0.2  # the run-up passes far from the process's sweep and the home
    obstacle = (
        f'{table}\n[[collision.obstacle]]\nname = "ball"\nshape = "sphere"\nradius = 0.05\n'
        f"xyz = [{float(ball[0])!r}, {float(ball[1])!r}, {float(ball[2])!r}]\n"
    )
    blocked = Scene.load(fanblade_copy(tmp_path, name="ball.toml", replace=raised, append=obstacle))
    assert blocked.problem.dense_clearance(np.asarray(doc["theta"]))[0] >= 0.02  # the plan: clear
    monkeypatch.setattr(detour, "MAX_VIAS", 0)
    with pytest.raises(
        ProgramError, match=r"the run-up brings tool/\S+ [\d.]+ mm into obstacle/ball"
    ) as info:
        build_program(doc, blocked, home_tool=home)
    assert "\n" not in str(info.value) and "ruckig does not avoid collisions" in str(info.value)


@pytest.fixture(scope="module")
def post_plan(post_scene):
    """The post scene's collision-free plan of start 0 and a workpiece home (its configuration at
    the path's start) from which ruckig's direct run-out drives link 3 into the post."""
    from redundant_mbd.solvers import solve_scp

    problem = post_scene.problem
    plan = solve_scp(problem, post_scene.initial_guess(post_scene.starts[0]).theta0)
    assert plan.feasible
    start = (plan.theta @ problem.end_p0.T)[:, 0]
    return plan, problem.dual_arm.split(start)[1]


def test_a_run_out_into_an_obstacle_goes_around_it(post_plan, post_scene, monkeypatch):
    """Where ruckig's direct run-out comes closer than the clearance (the premise: without via
    configurations the program is refused, naming the post), the program goes through via
    configurations at rest: every sample 1 mrad of joint motion apart keeps the clearance, the
    limits hold on 20 kHz samples, and the parts join with continuous states (at rest at the
    vias)."""
    from redundant_mbd.program import detour
    from redundant_mbd.program.model import Chain

    plan, home = post_plan
    collision = post_scene.problem.collision
    monkeypatch.setattr(detour, "MAX_VIAS", 0)
    with pytest.raises(ProgramError, match=r"run-out brings workpiece/link3 .* obstacle/post"):
        build_program(plan, post_scene, home_workpiece=home, speed_scale=0.3)
    monkeypatch.undo()
    program = build_program(plan, post_scene, home_workpiece=home, speed_scale=0.3)
    out = program.run_out
    assert isinstance(out, Chain) and out.vias >= 1
    assert program.summary()["vias"] == {"run-up": 0, "run-out": out.vias}
    t0, t1 = program.boundaries[2:]
    count = int((t1 - t0) * program.velocity_limits.max() / 1e-3) + 2
    q = program.evaluate(np.linspace(t0, t1, count))[0]
    assert np.abs(np.diff(q, axis=0)).max() <= 1.01e-3
    assert collision.profile(q).distance.min() >= collision.clearance
    dense = np.linspace(0.0, program.cycle_time, int(2e4 * program.cycle_time))
    _, v, a = program.evaluate(dense)
    assert np.all(np.abs(v) <= program.velocity_limits * LIMIT)
    assert np.all(np.abs(a) <= program.acceleration_limits * LIMIT)
    for first, second in itertools.pairwise(out.parts):  # ruckig reaches its target exactly
        ended = np.array(first.at_time(first.duration))
        np.testing.assert_allclose(ended, np.array(second.at_time(0.0)), atol=1e-9)
        np.testing.assert_allclose(ended[1:], 0.0, atol=1e-9)  # at rest at the via
    end = np.array(out.at_time(out.duration))
    np.testing.assert_allclose(end[0], program.home_end, atol=1e-9)


def test_a_home_in_an_obstacle_is_named(post_plan, post_scene):
    plan, home = post_plan
    inside = home.copy()
    inside[0] -= 1.0  # swings link 3 into the post
    with pytest.raises(
        ProgramError, match="home at the program's start puts workpiece/link3"
    ) as info:
        build_program(plan, post_scene, home_workpiece=inside, speed_scale=0.3)
    assert "\n" not in str(info.value)
