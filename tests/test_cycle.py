"""The cycle as the objective: each joint's run-up and run-out time against closed forms and
ruckig's own multi-joint motions, their secants, the plan's ends, SCP's model of them, a cycle
plan against the programs it makes, and the options' checks."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import fanblade_copy
from redundant_mbd import InputError, MinTimeProblem, Scene, SceneError
from redundant_mbd.cli import main
from redundant_mbd.cycle import Limits, end_slopes, end_times
from redundant_mbd.program import build_program, fastest_program
from redundant_mbd.solvers import SCPSettings, solve, solve_scp
from redundant_mbd.solvers.scp.model import Model
from redundant_mbd.solvers.scp.run import Run
from redundant_mbd.solvers.scp.subproblem import Subproblem

ruckig = pytest.importorskip("ruckig", reason="needs ruckig (a required dependency)")

V, A, J = 2.0, 20.0, 400.0
ONE = Limits(np.array([V]), np.array([A]), np.array([J]))
CYCLE = "[problem]\ntolerance = 0.005"
CYCLE_KEYS = '[problem]\nobjective = "cycle"\ntolerance = 0.005'


def _states(q, v, a, end=0):
    """One joint's state at one end, the other end at rest there, shape (2, 3, 1)."""
    states = np.zeros((2, 3, 1))
    states[end, :, 0] = q, v, a
    states[1 - end, 0, 0] = q
    return states


def test_a_rest_to_rest_move_takes_the_closed_form_time():
    """From rest to rest over a distance that reaches neither the velocity nor the acceleration
    limit, the jerk-limited time-optimal motion is four equal jerk pieces: ``T = 4 (D / 2J)^(1/3)``;
    over a long distance the velocity limit holds for ``D / V - (V / A + A / J)`` and the time is
    ``D / V + V / A + A / J``."""
    short = 0.004  # (D / 2J)^(1/3) = 0.0171 s: peak acceleration 6.8 < 20, velocity 0.12 < 2
    times = end_times(_states(short, 0.0, 0.0), np.array([0.0]), ONE).times
    assert times[0, 0] == pytest.approx(4.0 * (short / (2.0 * J)) ** (1.0 / 3.0), rel=1e-9)
    far = 3.0
    times = end_times(_states(far, 0.0, 0.0), np.array([0.0]), ONE).times
    assert times[0, 0] == pytest.approx(far / V + V / A + A / J, rel=1e-9)


def test_a_run_out_is_a_run_up_played_backwards(rng):
    """The run-out from a state to rest at home equals ruckig's own motion in that direction
    (computed forwards here, from the state), for random reachable states."""
    for _ in range(20):
        q, home = rng.uniform(-1, 1, size=2)
        v, a = rng.uniform(-0.5 * V, 0.5 * V), rng.uniform(-0.3 * A, 0.3 * A)
        ours = end_times(_states(q, v, a, end=1), np.array([home]), ONE).times[1, 0]
        inp = ruckig.InputParameter(1)
        inp.current_position, inp.current_velocity, inp.current_acceleration = [q], [v], [a]
        inp.target_position, inp.target_velocity, inp.target_acceleration = [home], [0.0], [0.0]
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = [V], [A], [J]
        out = ruckig.Trajectory(1)
        ruckig.Ruckig(1).calculate(inp, out)
        assert ours == pytest.approx(out.duration, rel=1e-9, abs=1e-12)


def test_the_slowest_joint_sets_a_synchronised_motion(rng):
    """Ruckig's time-synchronised motion of all joints lasts at least the slowest joint's own
    time and, on random states (no blocked interval in practice), as long."""
    n = 6
    limits = Limits(np.full(n, V), np.full(n, A), np.full(n, J))
    for _ in range(10):
        states = np.zeros((2, 3, n))
        states[0, 0] = rng.uniform(-1, 1, n)
        states[0, 1] = rng.uniform(-0.5 * V, 0.5 * V, n)
        homes = rng.uniform(-1, 1, n)
        up = end_times(states, homes, limits).run_up
        inp = ruckig.InputParameter(n)
        inp.current_position = list(homes)
        inp.current_velocity = inp.current_acceleration = [0.0] * n
        inp.target_position, inp.target_velocity = list(states[0, 0]), list(states[0, 1])
        inp.target_acceleration = [0.0] * n
        inp.max_velocity, inp.max_acceleration = [V] * n, [A] * n
        inp.max_jerk = [J] * n
        out = ruckig.Trajectory(n)
        ruckig.Ruckig(n).calculate(inp, out)
        assert up <= out.duration + 1e-12
        assert out.duration == pytest.approx(up, rel=1e-9)


def test_without_a_home_only_the_end_speed_costs_time():
    """A joint without a home rests at the plan's own end: any position costs the same, zero
    velocity costs nothing, and the time grows like the square root of a small velocity (the
    run-up backs off and comes in): a kink that the secants show as forward > backward."""
    nan = np.array([np.nan])
    at = [end_times(_states(q, 0.3, 0.0), nan, ONE).times[0, 0] for q in (-1.0, 0.0, 2.0)]
    assert at[0] == at[1] == at[2] > 0
    assert end_times(_states(0.7, 0.0, 0.0), nan, ONE).times[0, 0] == 0.0
    small = [end_times(_states(0.0, v, 0.0), nan, ONE).times[0, 0] for v in (1e-4, 4e-4)]
    assert small[1] / small[0] == pytest.approx(2.0, rel=0.02)
    steps = np.full((2, 3, 1), 1e-3)
    slopes = end_slopes(_states(0.0, 0.0, 0.0), nan, ONE, steps)[0, 0]
    assert slopes[1, 0] == pytest.approx(-slopes[1, 1], rel=1e-9) and slopes[1, 0] > 0
    assert np.all(slopes[0] == 0.0)  # no slope in position without a home


def _stop_distance(v: float) -> float:
    """How far a joint at ``v >= A^2 / (2 J)``, no acceleration, travels before it turns back when
    it brakes as hard as the limits allow: the jerk ramps the deceleration to ``A`` (``A / J``)
    and it holds until the joint stops, still decelerating (the quickest way back; closed form
    of the two pieces)."""
    ramp = A / J
    d1 = v * ramp - J * ramp**3 / 6.0
    v1 = v - A * A / (2.0 * J)
    return d1 + v1 * v1 / (2.0 * A)


def test_a_run_up_or_run_out_past_a_position_limit_has_no_time():
    """Without a home, a run-out brakes past the plan's end and comes back, a run-up backs off
    before it comes in: a position limit within the braking distance (closed form) of the end
    leaves the joint no motion at its own speed (inf), one just beyond it does not."""
    v, q = 1.5, 0.3
    d = _stop_distance(v)
    nan = np.array([np.nan])

    def times(lower, upper, end):
        limits = ONE._replace(lower=np.array([lower]), upper=np.array([upper]))
        return end_times(_states(q, v, 0.0, end=end), nan, limits).times[end, 0]

    free = end_times(_states(q, v, 0.0, end=1), nan, ONE).times[1, 0]
    assert times(-10.0, q + d + 1e-6, end=1) == pytest.approx(free, rel=1e-12)
    assert times(-10.0, q + d - 1e-6, end=1) == np.inf
    # The run-up into the same state backs off below q by as much.
    assert np.isfinite(times(q - d - 1e-6, 10.0, end=0))
    assert times(q - d + 1e-6, 10.0, end=0) == np.inf


def test_secants_become_the_derivative_where_the_time_is_smooth():
    """Away from the kinks, forward and backward secants agree with a central difference of a
    much smaller step as the step shrinks (first order)."""
    home = np.array([-0.5])
    state = _states(0.2, 0.6, 3.0)
    at = end_times(state, home, ONE).times[0, 0]

    def central(k, h=1e-7):
        up, down = state.copy(), state.copy()
        up[0, k, 0] += h
        down[0, k, 0] -= h
        return (end_times(up, home, ONE).times[0, 0] - end_times(down, home, ONE).times[0, 0]) / (
            2 * h
        )

    assert at > 0
    for k in range(3):
        errors = []
        for h in (1e-3, 1e-4):
            slopes = end_slopes(state, home, ONE, np.full((2, 3, 1), h))[0, 0, k]
            errors.append(np.abs(slopes - central(k)).max())
        assert errors[1] <= 0.2 * errors[0] + 1e-7, (k, errors)


@pytest.fixture(scope="module")
def cycle_problem(problem):
    return MinTimeProblem(
        problem.dual_arm, problem.path, problem.tolerance, problem.basis, objective="cycle"
    )


def test_a_cycle_problem_plans_for_its_own_speed(cycle_problem, problem):
    """``objective = "cycle"`` turns on what a plan run at its own speed needs, with its own
    share at the ends; asking for it with those options off is an error."""
    assert cycle_problem.jerk_limited and cycle_problem.reachable_from_rest
    assert cycle_problem.rest_velocity_fraction == 0.8
    assert not problem.jerk_limited and problem.objective == "t_f"
    with pytest.raises(InputError, match="jerk_limited must be true"):
        MinTimeProblem(problem.dual_arm, problem.path, objective="cycle", jerk_limited=False)
    with pytest.raises(InputError, match="objective must be one of t_f, cycle"):
        MinTimeProblem(problem.dual_arm, problem.path, objective="fast")


def test_the_model_at_zero_step_is_the_cycle(cycle_problem, guesses):
    """SCP's subproblem at an iterate of a cycle problem: its objective at zero step is the true
    cycle estimate (t_f plus the slowest joint at each end), hard and elastic, and the gain it
    predicts in a box goes to zero with the box."""
    model = Model(cycle_problem, SCPSettings())
    theta = guesses[0].theta0
    point = model.point(theta @ model.to_control.T, jacobians=True)
    # SCP's theta went through the Bernstein control points and back (rounding of the change of
    # basis, which a time near a square-root kink amplifies).
    assert point.objective == pytest.approx(cycle_problem.cycle_time(theta), rel=1e-9)
    assert point.objective > point.duration
    run = Run(model, point)
    for elastic in (run.elastic(), None):
        sub = Subproblem(model, point, run.radius, elastic, run.margin)
        true = run.merit(point, elastic) if elastic is not None else point.objective
        assert sub.value_at_zero() == pytest.approx(true, rel=1e-12)
    gains = []
    for radius in (1e-5, 1e-6):
        sub = Subproblem(model, point, radius, None, run.margin)
        dc, value, _, _ = sub.solve()
        assert dc is not None
        gains.append(point.objective - value)
    tol = 1e-7 * (1.0 + point.objective)  # the conic solve's accuracy, relative to the merit
    assert -tol <= gains[1] <= 0.2 * gains[0] + tol


@pytest.fixture(scope="module")
def cycle_plan(cycle_problem, guesses):
    return solve_scp(cycle_problem, guesses[1].theta0)


def test_a_cycle_plan_runs_at_its_own_speed_and_beats_the_paper_plan(
    cycle_plan, cycle_problem, problem, guesses
):
    """The cycle plan is verified at its own duration, its program is built at speed scale 1 with
    every limit kept (build_program checks them exactly) and lasts what the objective estimated
    (ruckig synchronises to the slowest joint); the paper problem's plan of the same start runs
    only slowed down, and its cycle is far longer (measured 0.64 s against 0.43 s)."""
    assert cycle_plan.feasible
    ver = cycle_problem.verify(cycle_plan.theta, cycle_plan.duration)
    assert ver.feasible and ver.duration >= ver.min_duration * (1 - 1e-12)
    program = build_program(cycle_plan, cycle_problem)
    assert program.speed_scale == 1.0
    assert ver.cycle <= program.cycle_time + 1e-9
    assert program.cycle_time == pytest.approx(ver.cycle, rel=1e-3)
    paper = solve_scp(problem, guesses[1].theta0)
    slowed = fastest_program(paper, problem)
    assert slowed is not None and slowed.speed_scale < 0.5
    assert program.cycle_time < 0.8 * slowed.cycle_time


def test_a_shorter_duration_than_the_limits_allow_is_not_feasible(cycle_plan, cycle_problem):
    ver = cycle_problem.verify(cycle_plan.theta, 0.9 * cycle_plan.verification.min_duration)
    assert not ver.feasible
    assert [s.constraint for s in ver.shortfalls()] == ["duration"]
    assert "shorter than the limits allow" in str(ver.shortfalls()[0])


def test_methods_that_minimise_t_f_only_refuse_a_cycle_problem(cycle_problem, guesses):
    with pytest.raises(InputError, match="minimised by scp, mbd-scp"):
        solve("mbd", cycle_problem, guesses[0].theta0[None])


def test_the_scene_key_and_the_cli(tmp_path):
    """``[problem] objective = "cycle"`` from a scene file: solve, then verify re-checks the plan
    at its recorded duration and prints the cycle; bad values are one-line errors."""
    scene = fanblade_copy(tmp_path, replace={CYCLE: CYCLE_KEYS})
    out = tmp_path / "plan.json"
    assert main(["solve", str(scene), "--start", "2", "--output", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["objective"] == "cycle" and doc["feasible"]
    assert doc["t_f"] >= doc["min_t_f"] * (1 - 1e-12)
    assert doc["cycle_estimate"] > doc["t_f"]
    assert main(["verify", str(out)]) == 0
    for bad, message in (
        ('objective = "fast"', "problem.objective must be one of t_f, cycle"),
        ('objective = "cycle"\njerk_limited = false', "jerk_limited = false: objective = 'cycle'"),
    ):
        file = fanblade_copy(tmp_path, "bad.toml", replace={CYCLE: f"[problem]\n{bad}"})
        with pytest.raises(SceneError, match=message) as info:
            Scene.load(file)
        assert "\n" not in str(info.value)


def test_a_recipe_speed_fixes_the_duration_and_the_program_keeps_it(problem, guesses):
    """``tcp_speed``: the plan runs in path length / speed exactly, its program at speed scale 1
    moves the tool along the path at that speed (up to the stretch that keeps the limits between
    the path points, parts per million), and the run-up and run-out are what was minimised."""
    speed = 5.0
    recipe = MinTimeProblem(
        problem.dual_arm,
        problem.path,
        problem.tolerance,
        problem.basis,
        objective="cycle",
        tcp_speed=speed,
    )
    plan = solve_scp(recipe, guesses[1].theta0)
    assert plan.feasible
    assert plan.duration == pytest.approx(problem.path.length / speed, rel=1e-12)
    assert plan.verification.min_duration <= plan.duration
    program = build_program(plan, recipe)
    assert program.speed_scale == 1.0
    assert program.tcp_speed == pytest.approx(problem.path.length / program.process_duration)
    assert program.summary()["tcp_speed"] == pytest.approx(speed, rel=1e-4)
    assert program.cycle_time == pytest.approx(plan.verification.cycle, rel=1e-3)


def test_a_recipe_speed_out_of_reach_names_the_fastest(tmp_path, capsys):
    """A tcp_speed faster than the plan can go: not feasible, and one line naming the fastest
    speed the solved plan reaches, which is below the recipe's and is the path length over the
    shortest duration its limits allow."""
    scene = fanblade_copy(tmp_path, replace={CYCLE: "[problem]\ntcp_speed = 20.0"})
    out = tmp_path / "plan.json"
    assert main(["solve", str(scene), "--start", "1", "--output", str(out)]) != 0
    lines = [x for x in capsys.readouterr().err.splitlines() if "tcp_speed" in x]
    assert len(lines) == 1 and "is faster than this plan can go: at most" in lines[0]
    doc = json.loads(out.read_text())
    assert not doc["feasible"] and doc["tcp_speed"] == 20.0
    fastest = Scene.load(scene).problem.path.length / doc["min_t_f"]
    assert f"at most {fastest:.4g} m/s" in lines[0] and fastest < 20.0


def test_a_recipe_speed_needs_evenly_spaced_points(problem):
    from redundant_mbd import CartesianPath

    points = problem.path.points.copy()
    points[1:-1:2] += 0.3 * (points[2::2] - points[1:-1:2])  # every other point moved along
    uneven = CartesianPath(points)
    with pytest.raises(InputError, match=r"evenly spaced points.*resample it evenly"):
        MinTimeProblem(problem.dual_arm, uneven, tcp_speed=1.0)
    with pytest.raises(InputError, match="tcp_speed must be a speed > 0"):
        MinTimeProblem(problem.dual_arm, problem.path, tcp_speed=0.0)
