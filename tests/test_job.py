"""Jobs: a part's strokes as one program. The order search against brute force, backwards
strokes against the polynomial at 1 - s, whole turns against Pinocchio, the transitions against
their target states and limits, a fan-blade job end to end (verify, rerun, one stroke
changed, the CLI), bad job files as one-line errors."""

from __future__ import annotations

import csv
import itertools
import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from conftest import FANBLADE, ROOT, fanblade_copy
from redundant_mbd import Scene
from redundant_mbd.basis import MonomialBasis, poly_range
from redundant_mbd.cli import main
from redundant_mbd.job import JobError, load_job, plan_job, verify_job, write_job
from redundant_mbd.job.order import best_tour, chain, exact_tour, heuristic_tour
from redundant_mbd.job.spec import JOB_STROKE_LEASH, JOB_STROKE_OBJECTIVE
from redundant_mbd.job.strokes import StrokePlan, align_turns, reversed_theta
from redundant_mbd.job.transitions import Refused, checked
from redundant_mbd.program.build import JointLimits
from redundant_mbd.program.detour import State
from redundant_mbd.program.model import ruckig_peaks
from redundant_mbd.sweep import LocalEngine

#: Three pieces of the fan-blade's leading edge (rows of its path file).
PIECES = ((0, 150), (170, 320), (340, 500))
JOB = """
scene = "scene.toml"
[strokes]
files = ["s*.csv"]
[problem]
reachable_from_rest = true
jerk_limited = true
"""


def _tour_cost(nodes, up, dur, out, cost):
    return (
        up[nodes[0]]
        + sum(dur[n] for n in nodes)
        + sum(cost[a, b] for a, b in itertools.pairwise(nodes))
        + out[nodes[-1]]
    )


def _random_instance(rng, strokes, per):
    group = np.repeat(np.arange(strokes), per)
    n = len(group)
    return (
        group,
        rng.uniform(0, 1, n),
        rng.uniform(0, 1, n),
        rng.uniform(0, 1, n),
        rng.uniform(0, 1, (n, n)),
    )


@pytest.mark.parametrize("strokes, per", [(2, 3), (4, 2), (5, 3), (6, 2)])
def test_exact_order_is_the_best_of_every_order_and_variant(rng, strokes, per):
    group, up, dur, out, cost = _random_instance(rng, strokes, per)
    members = [np.flatnonzero(group == g) for g in range(strokes)]
    brute = min(
        _tour_cost([members[g][v] for g, v in zip(perm, pick, strict=True)], up, dur, out, cost)
        for perm in itertools.permutations(range(strokes))
        for pick in itertools.product(range(per), repeat=strokes)
    )
    tour = best_tour(group, up, dur, out, cost, "free")
    assert tour.exact
    assert sorted(group[list(tour.nodes)]) == list(range(strokes))
    assert tour.cycle == pytest.approx(_tour_cost(tour.nodes, up, dur, out, cost), abs=1e-12)
    assert tour.cycle == pytest.approx(brute, abs=1e-12)
    # the fixed order: the best variant of each stroke, in the given order
    fixed = best_tour(group, up, dur, out, cost, "fixed")
    assert [int(group[n]) for n in fixed.nodes] == list(range(strokes))
    best_fixed = min(
        _tour_cost([members[g][v] for g, v in enumerate(pick)], up, dur, out, cost)
        for pick in itertools.product(range(per), repeat=strokes)
    )
    assert fixed.cycle == pytest.approx(best_fixed, abs=1e-12)


def test_local_search_gives_a_valid_tour_no_better_than_the_exact_one(rng):
    for _ in range(5):
        group, up, dur, out, cost = _random_instance(rng, 7, 2)
        exact = exact_tour(group, up, dur, out, cost)
        found = heuristic_tour(group, up, dur, out, cost)
        assert not found.exact
        assert sorted(group[list(found.nodes)]) == list(range(7))
        assert found.cycle == pytest.approx(_tour_cost(found.nodes, up, dur, out, cost))
        assert found.cycle >= exact.cycle - 1e-12
        # its nodes are the best for its own order (the chain DP is exact)
        _, best = chain([int(group[n]) for n in found.nodes], group, up, dur, out, cost)
        assert found.cycle == pytest.approx(best)


def test_a_stroke_that_cannot_be_joined_gives_an_infinite_tour(rng):
    group, up, dur, out, cost = _random_instance(rng, 3, 1)
    cost[:, 2] = cost[2, :] = math.inf  # stroke 2 can be neither reached nor left
    assert math.isinf(best_tour(group, up, dur, out, cost).cycle)


def test_a_backwards_stroke_is_the_plan_at_one_minus_s(rng):
    basis = MonomialBasis(9)
    theta = rng.normal(size=(6, 10))
    s = np.linspace(0.0, 1.0, 11)
    back = reversed_theta(theta)
    for order in range(3):
        # d^k/ds^k q(1 - s) = (-1)^k q^(k)(1 - s)
        expected = (-1) ** order * basis.evaluate(1 - s, order) @ theta.T
        assert np.allclose(basis.evaluate(s, order) @ back.T, expected, atol=1e-10)
    assert np.allclose(reversed_theta(back), theta, atol=1e-10)


def test_whole_turns_keep_every_placement_and_the_limits(dual_arm, rng):
    limits = JointLimits(dual_arm)
    prismatic = np.zeros(len(dual_arm.joints), dtype=bool)
    constant = int(np.flatnonzero(MonomialBasis(3).powers == 0)[0])
    reference = np.zeros((6, 4))
    wound = np.zeros((6, 4))
    wound[:, constant] = [2 * np.pi, 0.1, -2 * np.pi + 0.2, 0.0, 2 * np.pi - 0.1, 0.3]
    plans = [
        [StrokePlan(k, 0, theta, 1.0, 1.0, None)] for k, theta in enumerate((reference, wound))
    ]
    turned = align_turns(plans, limits, prismatic)[1][0]
    assert turned.turns == pytest.approx((-1, 0, 1, 0, -1, 0))
    lo, hi = poly_range(turned.theta, 0)
    assert np.all(lo >= limits.lower) and np.all(hi <= limits.upper)
    basis = MonomialBasis(3)
    for s in (0.0, 0.4, 1.0):
        q_a = (basis.evaluate(np.array([s])) @ wound.T)[0]
        q_b = (basis.evaluate(np.array([s])) @ turned.theta.T)[0]
        for arm, cols in (
            (dual_arm.tool, dual_arm.tool_slice),
            (dual_arm.workpiece, dual_arm.workpiece_slice),
        ):
            a, b = arm.tcp_placement(q_a[cols]), arm.tcp_placement(q_b[cols])
            assert np.allclose(pin.log6(a.inverse() * b).vector, 0.0, atol=1e-12)


def _state(rng, limits, share=0.5):
    span = limits.upper - limits.lower
    return State(
        limits.lower + span * rng.uniform(0.3, 0.7, len(span)),
        limits.v * rng.uniform(-share, share, len(span)),
        limits.a * rng.uniform(-share, share, len(span)),
    )


@pytest.mark.parametrize("kind", ["flying", "stop"])
def test_a_transition_reaches_the_next_state_within_every_limit(dual_arm, rng, kind):
    limits = JointLimits(dual_arm)
    for _ in range(5):
        start, end = _state(rng, limits), _state(rng, limits)
        made = checked(start, end, limits, kind, None, "transition")
        for t, state in ((0.0, start), (made.duration, end)):
            got = made.motion.at_time(t)
            for x, y, scale in zip(got, state, (1.0, limits.v, limits.a), strict=True):
                assert np.all(np.abs(np.asarray(x) - y) <= 1e-9 * scale)
        peaks = ruckig_peaks(made.motion, len(limits.v))
        assert np.all(peaks.velocity <= limits.v * (1 + 1e-9))
        assert np.all(peaks.acceleration <= limits.a * (1 + 1e-9))
        assert np.all(peaks.jerk <= limits.j * (1 + 1e-9))
        if kind == "stop":  # at rest where the brake ends
            brake = made.motion.parts[0]
            _, v, a = brake.at_time(brake.duration)
            assert np.allclose(v, 0.0, atol=1e-9) and np.allclose(a, 0.0, atol=1e-9)
        else:  # the flying motion is never slower than stopping on the way
            stop = checked(start, end, limits, "stop", None, "transition")
            assert made.duration <= stop.duration + 1e-9


def test_a_transition_through_a_position_limit_is_refused(dual_arm):
    limits = JointLimits(dual_arm)
    n = len(limits.v)
    start = State(limits.upper - 0.01, 0.9 * limits.v, np.zeros(n))
    end = State(limits.upper - 0.02, -0.9 * limits.v, np.zeros(n))
    with pytest.raises(Refused, match="passes the position limits of") as err:
        checked(start, end, limits, "flying", None, "transition from stroke 1 to stroke 2")
    assert "transition from stroke 1 to stroke 2" in str(err.value)
    assert err.value.joint in limits.names


def _pieces(folder: Path) -> list[Path]:
    rows = np.loadtxt(ROOT / "paths" / "fanblade_leading_edge.csv", delimiter=",", skiprows=1)
    files = []
    for k, (a, b) in enumerate(PIECES):
        file = folder / f"s{k}.csv"
        np.savetxt(file, rows[a:b], delimiter=",", header="x,y", comments="", fmt="%.12f")
        files.append(file)
    return files


def _job_folder(folder: Path, body: str = JOB, objective: str | None = "t_f") -> Path:
    fanblade_copy(
        folder,
        objective=objective,
        replace={
            "tool_angles = [5.12, 0.00, 1.04, 0.56, 4.76, 1.22, 4.98, 6.01]": "tool_angles = [5.12, 0.00]"
        },
    )
    _pieces(folder)
    file = folder / "job.toml"
    file.write_text(body)
    return file


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    folder = tmp_path_factory.mktemp("job")
    spec = load_job(_job_folder(folder))
    plan = plan_job(spec, folder / "out", LocalEngine(workers=2))
    write_job(plan, folder / "out")
    return folder, spec, plan


def test_a_job_is_one_program_that_verifies(planned):
    folder, spec, plan = planned
    program = plan.program
    kinds = [p.kind for p in program.phases]
    assert kinds[0] == "run-up" and kinds[-1] == "run-out"
    assert kinds[1:-1] == ["stroke", "transition"] * (len(spec.strokes) - 1) + ["stroke"]
    assert sorted(p.stroke for p in program.phases if p.tool_on) == [0, 1, 2]
    assert program.cycle_time == pytest.approx(sum(p.duration for p in program.phases))
    assert program.joins() < 1e-9
    assert all(lim.within for lim in program.limit_ratios())
    # constant TCP speed: each stroke's length over its duration, its points evenly spaced
    for stroke in spec.strokes:
        phase = next(p for p in program.phases if p.tool_on and p.stroke == stroke.index)
        assert plan.speeds[stroke.index] == pytest.approx(stroke.length / phase.duration)
    check = verify_job(folder / "out")
    assert check.ok, check.problems
    assert check.samples > 100 and check.cycle_time == pytest.approx(program.cycle_time)
    doc = json.loads((folder / "out" / "job.json").read_text())
    assert doc["cycle_time"] == pytest.approx(program.cycle_time)
    assert sorted(doc["order"]) == [0, 1, 2]
    with (folder / "out" / "program.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["t [s]", "stroke", "phase", "tool_on"]
    assert all((r[3] == "1") == (r[2] == "stroke") for r in rows[1:])
    for arm in ("workpiece", "tool"):
        assert (folder / "out" / f"{arm}_trajectory.yaml").is_file()


def test_the_chosen_order_and_flying_transitions_are_never_slower(planned):
    folder, spec, plan = planned
    cycles = {}
    for order, transitions in itertools.product(("fixed", "free"), ("stop", "flying")):
        options = dict(order=order, direction=order, transitions=transitions)
        cycles[order, transitions] = plan_job(
            spec.with_options(**options), folder / "out"
        ).program.cycle_time
    # no collision model: every direct motion is the one made, so the search is exact over
    # the same motions; ruckig's flying motion is time-optimal, stopping is one of its options
    assert cycles["free", "flying"] <= cycles["fixed", "flying"] + 1e-9
    assert cycles["free", "stop"] <= cycles["fixed", "stop"] + 1e-9
    assert cycles["fixed", "flying"] <= cycles["fixed", "stop"] + 1e-9
    assert cycles["free", "flying"] == pytest.approx(plan.program.cycle_time)


def test_a_uniform_or_given_speed_is_every_strokes_speed(planned):
    folder, spec, plan = planned
    uniform = plan_job(spec.with_options(tcp_speed="uniform"), folder / "out")
    assert max(uniform.speeds) == pytest.approx(min(uniform.speeds), rel=1e-12)
    assert min(uniform.speeds) <= min(plan.speeds)
    given = plan_job(spec.with_options(tcp_speed=2.5), folder / "out")
    assert given.speeds == pytest.approx([2.5] * 3, rel=1e-12)
    with pytest.raises(JobError, match=r"stroke \d \(s\d\.csv\): cannot keep tcp_speed 1000 m/s"):
        plan_job(spec.with_options(tcp_speed=1000.0), folder / "out")


def test_the_cli_reruns_from_the_cache_and_replans_a_changed_stroke(planned, capsys, tmp_path):
    folder, _, _ = planned
    work = tmp_path / "job"
    shutil.copytree(folder, work, ignore=shutil.ignore_patterns("out"))
    shutil.copytree(folder / "out" / "strokes", work / "out" / "strokes")
    assert main(["job", str(work / "job.toml"), "--out", str(work / "out")]) == 0
    text = capsys.readouterr().out
    assert "3 strokes (0 planned now, 3 from the cache)" in text
    assert "cycle" in text and "wrote" in text
    rows = np.loadtxt(work / "s1.csv", delimiter=",", skiprows=1)
    np.savetxt(work / "s1.csv", rows[:-5], delimiter=",", header="x,y", comments="", fmt="%.12f")
    assert main(["job", str(work / "job.toml"), "--out", str(work / "out")]) == 0
    assert "(1 planned now, 2 from the cache)" in capsys.readouterr().out
    assert main(["verify", str(work / "out")]) == 0
    # a program file that is not the planned motion does not verify
    lines = (work / "out" / "program.csv").read_text().splitlines()
    cells = lines[10].split(",")
    cells[5] = repr(float(cells[5]) + 1e-3)
    lines[10] = ",".join(cells)
    (work / "out" / "program.csv").write_text("\n".join(lines) + "\n")
    capsys.readouterr()
    assert main(["verify", str(work / "out")]) == 1
    assert "row 10 column" in capsys.readouterr().err


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: "speed = 1\n" + t, "unknown key 'speed'"),
        (lambda t: t + "speed = 1\n", "'problem.speed' is not a scene key"),
        (
            lambda t: t.replace('scene = "scene.toml"', 'scene = "scene.toml"\norder = "best"'),
            "order must be one of fixed, free, got 'best'",
        ),
        (
            lambda t: t.replace('scene = "scene.toml"', 'scene = "scene.toml"\ntcp_speed = -1'),
            "tcp_speed must be max, uniform or a speed > 0 m/s",
        ),
        (lambda t: t.replace('["s*.csv"]', '["s*.csv", "missing.csv"]'), "missing.csv"),
        (
            lambda t: t.replace('["s*.csv"]', '["s0.csv", "copy.csv"]'),
            "strokes 0 (s0.csv) and 1 (copy.csv) have the same points",
        ),
        (lambda t: t.replace('["s*.csv"]', '["s0.csv", "empty.csv"]'), "empty.csv"),
        (lambda t: t.replace("jerk_limited = true", "jerk_limit = true"), "jerk_limit"),
        (lambda t: t + "[initial_guess]\ntool_angle = [1.0]\n", "initial_guess.tool_angle"),
        (
            lambda t: t.replace("[strokes]", "[strokes]\nraster = 'r.json'"),
            "[strokes] takes one key",
        ),
    ],
)
def test_bad_job_files_are_one_line_errors_and_write_nothing(tmp_path, capsys, edit, message):
    file = _job_folder(tmp_path)
    shutil.copy(tmp_path / "s0.csv", tmp_path / "copy.csv")
    (tmp_path / "empty.csv").write_text("")
    file.write_text(edit(JOB))
    assert main(["job", str(file), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists()


def test_a_stroke_out_of_reach_is_named(tmp_path, capsys):
    file = _job_folder(tmp_path)
    rows = np.loadtxt(tmp_path / "s2.csv", delimiter=",", skiprows=1)
    np.savetxt(
        tmp_path / "s2.csv",
        rows + np.array([0.0, 40.0]),
        delimiter=",",
        header="x,y",
        comments="",
        fmt="%.12f",
    )
    assert main(["job", str(file), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "stroke 2 (s2.csv)" in err, err
    assert not (tmp_path / "out" / "job.json").exists()


def test_the_same_job_on_a_local_ray_is_the_same_program(planned, tmp_path):
    pytest.importorskip("ray", reason="pip install '.[cluster]'")
    from redundant_mbd.sweep import RayEngine

    folder, spec, _ = planned
    plan = plan_job(spec, tmp_path / "ray", RayEngine(workers=2))
    assert plan.sweep.ran == len(spec.strokes)  # planned there, not read from a cache
    write_job(plan, tmp_path / "ray")
    assert (tmp_path / "ray" / "program.csv").read_bytes() == (
        folder / "out" / "program.csv"
    ).read_bytes()


def test_each_stroke_traces_its_file_in_the_direction_sprayed(planned):
    """At the path points' times, the tool is on the stroke's points within the tolerance:
    forwards in the file's order, backwards in reverse (the reverse-time plan)."""
    from redundant_mbd.path import CartesianPath
    from redundant_mbd.scene import Scene

    _, spec, plan = planned
    scene = Scene.load(spec.scene_file)
    chain, tolerance = scene.dual_arm.chain, scene.problem.tolerance
    chosen = {plan.variants[n].stroke: plan.variants[n] for n in plan.tour.nodes}
    for phase in plan.program.phases:
        if not phase.tool_on:
            continue
        points = CartesianPath.from_csv(spec.strokes[phase.stroke].file).points
        if chosen[phase.stroke].backwards:
            points = points[::-1]
        t = np.linspace(0.0, phase.duration, len(points))
        traced = chain.relative_position(phase.evaluate(t)[0])[:, :2]
        assert np.max(np.linalg.norm(traced - points, axis=1)) <= tolerance * (1 + 1e-9)


def test_a_job_folder_replays_and_plots(planned, tmp_path, capsys):
    import base64
    import re

    folder, spec, _ = planned
    html = tmp_path / "job.html"
    assert main(["replay", str(folder / "out"), "--html", str(html)]) == 0
    assert "job, cycle" in capsys.readouterr().out
    text = html.read_text()
    payload = b"".join(base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", text))
    assert b"set_animation" in payload
    assert len(set(re.findall(rb"part/strokes/(\d+)", payload))) == len(spec.strokes)
    pytest.importorskip("matplotlib")
    assert main(["plot", str(folder / "out"), "--out", str(tmp_path / "plots")]) == 0
    import matplotlib.image as mpimg

    img = mpimg.imread(tmp_path / "plots" / "job.png")
    assert img.shape[0] > 300 and len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 50


def test_a_refused_transition_is_searched_around_and_named_when_unavoidable(planned, monkeypatch):
    """The lazy search: a motion refused when it is made leaves the tour, the order is searched
    again; when every transition is refused, the error names the strokes and the bodies."""
    import redundant_mbd.job.plan as job_plan

    folder, spec, plan = planned
    first = plan.tour.nodes[:2]  # the best tour's first transition
    made = job_plan.checked

    def refuse_first(start, end, limits, kind, collision, what):
        a, b = (plan.variants[n] for n in first)
        if np.array_equal(start.p, a.end.p) and np.array_equal(end.p, b.begin.p):
            raise Refused(
                f"the {what} brings tool/link2 within 1 mm of part", ("tool/link2", "part")
            )
        return made(start, end, limits, kind, collision, what)

    monkeypatch.setattr(job_plan, "checked", refuse_first)
    again = plan_job(spec, folder / "out")
    assert again.searches >= 2 and len(again.refused) == 1
    assert tuple(again.tour.nodes[:2]) != tuple(first)
    pairs = set(itertools.pairwise(again.tour.nodes))
    assert tuple(first) not in pairs
    assert again.program.cycle_time >= plan.program.cycle_time - 1e-9

    def refuse_all(start, end, limits, kind, collision, what):
        if what.startswith("transition"):
            raise Refused(
                f"the {what} brings tool/link2 within 1 mm of part", ("tool/link2", "part")
            )
        return made(start, end, limits, kind, collision, what)

    monkeypatch.setattr(job_plan, "checked", refuse_all)
    with pytest.raises(
        JobError,
        match=r"no order of the strokes can be joined by checked motions: "
        r"the transition from stroke \d \(s\d\.csv.*\) to stroke \d .* tool/link2",
    ):
        plan_job(spec, folder / "out")


def test_a_job_overrides_the_scenes_starts(tmp_path):
    file = _job_folder(tmp_path, JOB + "[initial_guess]\ntool_angles = [1.04]\n")
    spec = load_job(file)
    assert spec.scene["initial_guess"]["tool_angles"] == [1.04]
    assert spec.scene["problem"]["jerk_limited"] is True
    assert [s.name for s in spec.strokes] == ["s0.csv", "s1.csv", "s2.csv"]


def test_a_jobs_strokes_minimise_t_f_unless_the_job_or_its_scene_says_otherwise(tmp_path):
    """A scene's default objective, the cycle, weighs a run-up from home that a job's strokes do
    not make: the strokes minimise t_f unless the job (or the scene) sets the objective."""
    for name in "abc":
        (tmp_path / name).mkdir()
    default = load_job(_job_folder(tmp_path / "a", objective=None))
    assert Scene.load(FANBLADE).objective == "cycle"  # what the scene alone would solve
    assert default.scene["problem"]["objective"] == JOB_STROKE_OBJECTIVE == "t_f"
    cycle_job = JOB.replace("[problem]\n", '[problem]\nobjective = "cycle"\n')
    given = load_job(_job_folder(tmp_path / "b", cycle_job, objective=None))
    assert given.scene["problem"]["objective"] == "cycle"
    scene_says = load_job(_job_folder(tmp_path / "c", objective="cycle"))
    assert scene_says.scene["problem"]["objective"] == "cycle"


def test_a_jobs_strokes_are_held_near_their_starts_unless_the_job_says_otherwise(tmp_path):
    """The strokes' plans keep :data:`JOB_STROKE_LEASH` of their starts (what the leash does:
    tests/test_scp.py) unless the job or its scene sets ``[solver.scp] leash``."""
    for name in "ab":
        (tmp_path / name).mkdir()
    default = load_job(_job_folder(tmp_path / "a"))
    assert default.scene["solver"]["scp"]["leash"] == JOB_STROKE_LEASH
    given = load_job(_job_folder(tmp_path / "b", JOB + "[solver.scp]\nleash = 2.0\n"))
    assert given.scene["solver"]["scp"]["leash"] == 2.0
    assert Scene.from_dict(given.scene, given.scene_file).scp.leash == 2.0


def test_the_shipped_job_names_the_rasters_strokes(tmp_path):
    from redundant_mbd.exceptions import URDFError
    from redundant_mbd.robot import example_robot_data_dir

    try:
        example_robot_data_dir()
    except URDFError:
        pytest.skip("needs example-robot-data: pip install '.[robots]'")
    spec = load_job(ROOT / "jobs" / "panel.toml")
    raster = json.loads((ROOT / "paths" / "panel" / "raster.json").read_text())
    assert [s.name for s in spec.strokes] == [s["file"] for s in raster["strokes"]]
    # Evenly spaced in arc length: a chord is shorter than its arc by about (h kappa)^2 / 24
    # (h = 2 mm; 1e-4 takes a curvature radius under 4 cm), so the TCP speed is constant to 1e-4.
    assert all(s.spacing_spread < 1e-4 for s in spec.strokes)
    assert (spec.order, spec.direction, spec.transitions) == ("free", "free", "flying")
    # Its commented keys are the defaults, and where a user uncomments them they stay the same
    # options (top-level keys above the tables, the leash in [solver.scp]).
    text = (ROOT / "jobs" / "panel.toml").read_text()
    uncommented = re.sub(r"^# (\w+ = |\[solver)", r"\1", text, flags=re.M)
    assert uncommented != text
    same = tmp_path / "panel.toml"
    same.write_text(uncommented.replace('"../', f'"{ROOT}/'))
    given = load_job(same)
    assert given.scene == spec.scene
    assert (given.order, given.direction, given.tcp_speed, given.transitions) == (
        spec.order,
        spec.direction,
        spec.tcp_speed,
        spec.transitions,
    )
