"""Collision checking: bodies and pairs from the scene, distances against closed forms, coal and
Pinocchio, the covering spheres' bound, the linearised distance, the solvers and the CLI."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from conftest import FANBLADE, PLANAR_URDF, POST_SCENE, RAISED, ROOT, fanblade_copy
from redundant_mbd import Scene
from redundant_mbd.cli import main
from redundant_mbd.collision import CollisionModel, CollisionSettings, Shape, covering_spheres
from redundant_mbd.exceptions import InputError

#: coal's GJK stops within this fraction of the distance (its default tolerance, a relative
#: criterion; metres below 1 m) of the exact distance between two convex bodies; sphere-sphere and
#: sphere-box have closed forms in coal (no tolerance).
GJK_TOL = 1e-6


def gjk_atol(distance: float) -> float:
    """How far two GJK answers for one pair may differ: each within the tolerance of the truth."""
    return 2 * GJK_TOL * max(1.0, abs(distance))


def _model(scene: Scene, **settings) -> CollisionModel:
    return CollisionModel(scene.dual_arm, CollisionSettings(geometry="visual", **settings), "test")


def _placements(model: CollisionModel, q: np.ndarray):
    rot, pos = model.body_placements(model.joint_placements(q))
    return rot[0], pos[0]


def _index(model: CollisionModel, a: str, b: str) -> int:
    for p in range(len(model.pairs)):
        if set(model.pair_names(p)) == {a, b}:
            return p
    raise AssertionError(f"pair {a} - {b} not checked")


# --- distances against closed forms ---------------------------------------------------------


def test_sphere_part_against_sphere_and_box_obstacles_closed_forms(scene, rng):
    """A sphere held at the workpiece TCP against a sphere and a box in the world: the signed
    distance is the closed form (centre distance minus radii; point-to-box distance minus the
    radius), separated and penetrating."""
    model = _model(
        scene,
        part=(Shape("sphere", radius=0.05, xyz=(0.1, 0.0, 0.0)),),
        obstacles=(
            ("ball", Shape("sphere", radius=0.2, xyz=(0.0, 2.0, 0.0))),
            ("block", Shape("box", size=(0.4, 0.2, 0.6), xyz=(0.3, 2.2, 0.0))),
        ),
    )
    work = scene.dual_arm.workpiece
    box_lo, box_hi = np.array([0.1, 2.1, -0.3]), np.array([0.5, 2.3, 0.3])
    for _ in range(20):
        q = rng.uniform(scene.dual_arm.lower, scene.dual_arm.upper)
        centre = np.asarray(work.tcp_placement(q[:3]) * np.array([0.1, 0.0, 0.0]))
        rot, pos = _placements(model, q)
        ball = model.pair_distance(_index(model, "part", "obstacle/ball"), rot, pos)
        assert ball == pytest.approx(np.linalg.norm(centre - [0, 2, 0]) - 0.25, abs=1e-12)
        outside = np.linalg.norm(np.maximum(0, np.maximum(box_lo - centre, centre - box_hi)))
        if outside > 0:
            block = model.pair_distance(_index(model, "part", "obstacle/block"), rot, pos)
            assert block == pytest.approx(outside - 0.05, abs=gjk_atol(outside))


def test_a_placed_penetration_is_negative(scene):
    """The part sphere placed 3 cm into the ball obstacle: distance -0.03 m."""
    q = np.zeros(6)
    work = scene.dual_arm.workpiece
    centre = np.asarray(work.tcp_placement(q[:3]).translation)
    model = _model(
        scene,
        part=(Shape("sphere", radius=0.05),),
        obstacles=(
            ("ball", Shape("sphere", radius=0.2, xyz=tuple(centre + np.array([0.22, 0.0, 0.0])))),
        ),
    )
    rot, pos = _placements(model, q)
    d = model.pair_distance(_index(model, "part", "obstacle/ball"), rot, pos)
    assert d == pytest.approx(-0.03, abs=1e-12)


# --- against Pinocchio --------------------------------------------------------------------


def test_self_collision_distances_match_pinocchio_compute_distances(scene, rng):
    """Non-adjacent links of one arm (self_collision): the model's distances equal Pinocchio's
    ``computeDistances`` on the same URDF geometry at random configurations (placements from
    Pinocchio's own forward kinematics and geometry update; the base at the origin)."""
    model = _model(scene, self_collision=True)
    arm = scene.dual_arm.tool
    geometry = pin.buildGeomFromUrdf(arm.model, str(arm.urdf_path), pin.GeometryType.VISUAL)
    names = [f"tool/{arm.model.frames[o.parentFrame].name}" for o in geometry.geometryObjects]
    pairs = [
        p
        for p in range(len(model.pairs))
        if all(n.startswith("tool/") for n in model.pair_names(p))
    ]
    assert pairs, "a 3R arm has a non-adjacent link pair"
    for p in pairs:
        a, b = model.pair_names(p)
        geometry.addCollisionPair(pin.CollisionPair(names.index(a), names.index(b)))
    data = geometry.createData()
    for _ in range(20):
        q = rng.uniform(scene.dual_arm.lower, scene.dual_arm.upper)
        pin.computeDistances(arm.model, arm.model.createData(), geometry, data, q[3:])
        rot, pos = _placements(model, q)
        for k, p in enumerate(pairs):
            expected = data.distanceResults[k].min_distance
            assert model.pair_distance(p, rot, pos) == pytest.approx(
                expected, abs=gjk_atol(expected)
            )


def _joint_placements_match_pinocchio(scene: Scene, rng: np.random.Generator) -> None:
    model = scene.problem.collision or _model(scene)
    dual = scene.dual_arm
    q = rng.uniform(dual.lower, dual.upper, (20, dual.n_joints))
    placements = model.joint_placements(q)
    for owner, arm, sl in (
        ("tool", dual.tool, dual.tool_slice),
        ("workpiece", dual.workpiece, dual.workpiece_slice),
    ):
        data = arm.model.createData()
        for k in range(len(q)):
            pin.forwardKinematics(arm.model, data, q[k, sl])
            for j in range(arm.model.njoints):
                world = arm.base * data.oMi[j]
                # rounding of a few compositions of unit rotations and metre-sized offsets
                np.testing.assert_allclose(placements[owner][0][k, j], world.rotation, atol=1e-12)
                np.testing.assert_allclose(
                    placements[owner][1][k, j], world.translation, atol=1e-12
                )


def test_joint_placements_match_pinocchio_forward_kinematics(scene, rng):
    """The vectorised joint placements (the serial chains) against Pinocchio's forward
    kinematics of each arm, base placement composed, on random configurations."""
    _joint_placements_match_pinocchio(scene, rng)


def test_joint_placements_match_pinocchio_on_two_ur5s(rng):
    from redundant_mbd import URDFError
    from redundant_mbd.robot import example_robot_data_dir

    try:
        example_robot_data_dir()
    except URDFError:
        pytest.skip("needs example-robot-data: pip install '.[robots]'")
    _joint_placements_match_pinocchio(Scene.load(ROOT / "robots" / "two_ur5_helix_post.toml"), rng)


def test_covering_spheres_are_a_lower_bound_on_random_configurations(scene, rng):
    """The covering-sphere bound of every checked pair never exceeds the exact distance."""
    model = _model(
        scene,
        part=(Shape("box", size=(0.3, 0.2, 0.1)),),
        obstacles=(("post", Shape("capsule", radius=0.1, length=0.4, xyz=(-0.4, 3.0, 0.0))),),
    )
    q = rng.uniform(scene.dual_arm.lower, scene.dual_arm.upper, (200, 6))
    rot, pos = model.body_placements(model.joint_placements(q))
    bounds = model.lower_bounds(rot, pos)
    for k in range(len(q)):
        exact = [model.pair_distance(p, rot[k], pos[k]) for p in range(len(model.pairs))]
        assert np.all(bounds[k] <= np.array(exact) + 1e-12)


def test_profile_is_the_minimum_over_every_pair(post_scene, rng):
    """The screened profile equals the brute-force minimum over all checked pairs."""
    model = post_scene.problem.collision
    q = rng.uniform(post_scene.dual_arm.lower, post_scene.dual_arm.upper, (60, 6))
    profile = model.profile(q)
    rot, pos = model.body_placements(model.joint_placements(q))
    for k in range(len(q)):
        exact = [model.pair_distance(p, rot[k], pos[k]) for p in range(len(model.pairs))]
        assert profile.distance[k] == min(exact)
        assert exact[profile.pair[k]] == profile.distance[k]


def test_capped_profile_is_the_minimum_or_the_cap(post_scene, rng):
    """With a cap, the profile is min(exact minimum, cap), configuration by configuration."""
    model = post_scene.problem.collision
    q = rng.uniform(post_scene.dual_arm.lower, post_scene.dual_arm.upper, (80, 6))
    exact = model.profile(q).distance
    for cap in (0.0, 0.05, 0.3):
        np.testing.assert_array_equal(model.profile(q, cap=cap).distance, np.minimum(exact, cap))


def test_linearised_distance_matches_finite_differences(scene, rng):
    """``near``'s gradient from the witness points and normal against central differences of
    the distance, for pairs with one unique nearest point (a sphere held as the part and a
    sphere obstacle against the box links; two parallel box faces have no unique witness points
    and no derivative). Step 1e-5 rad: the check's 1e-4 relative room is far above the
    difference's truncation error and the closed forms' rounding."""
    model = _model(
        scene,
        part=(Shape("sphere", radius=0.1, xyz=(0.2, 0.0, 0.0)),),
        obstacles=(("ball", Shape("sphere", radius=0.3, xyz=(-0.4, 2.5, 0.0))),),
    )
    checked = 0
    while checked < 30:
        q = rng.uniform(scene.dual_arm.lower, scene.dual_arm.upper)
        for _, p, d, grad in model.near(q[None], band=1.0):
            if not any(n in ("part", "obstacle/ball") for n in model.pair_names(p)) or d <= 0:
                continue
            direction = rng.normal(size=6)
            h = 1e-5
            plus = model.pair_distance(p, *_placements(model, q + h * direction))
            minus = model.pair_distance(p, *_placements(model, q - h * direction))
            fd = (plus - minus) / (2 * h)
            assert grad @ direction == pytest.approx(fd, rel=1e-4, abs=1e-7)
            checked += 1


# --- pairs ----------------------------------------------------------------------------------


def test_default_pairs_and_allowed_ones(scene):
    """Tool links against workpiece links, arms against the part (not the links on the TCP
    joints), static pairs left out; an allowed pair is dropped; adjacent links never checked."""
    model = _model(
        scene,
        part=(Shape("box", size=(0.2, 0.2, 0.2)),),
        obstacles=(("post", Shape("sphere", radius=0.1, xyz=(3.0, 0.0, 0.0))),),
        allowed=(("tool/link1", "workpiece/link1"),),
    )
    names = {frozenset(model.pair_names(p)) for p in range(len(model.pairs))}
    assert frozenset(("tool/link1", "workpiece/link1")) not in names
    assert frozenset(("tool/link2", "workpiece/link1")) in names
    assert frozenset(("part", "workpiece/link3")) not in names  # it holds the part
    assert frozenset(("part", "tool/link3")) not in names  # the tool works on it
    assert frozenset(("part", "tool/link2")) in names
    assert frozenset(("part", "obstacle/post")) in names
    assert frozenset(("tool/base_link", "obstacle/post")) not in names  # neither moves
    assert not any(len({n.split("/")[0] for n in pair}) == 1 for pair in names)
    info = model.describe()
    assert ("tool/base_link", "workpiece/base_link") in info["static"]
    reasons = {(a, b): why for a, b, why in info["allowed"]}
    assert reasons[("tool/link1", "workpiece/link1")] == "allowed in the scene"
    self_model = _model(scene, self_collision=True)
    own = [
        self_model.pair_names(p)
        for p in range(len(self_model.pairs))
        if all(n.startswith("tool/") for n in self_model.pair_names(p))
    ]
    # The chain base_link - link1 - link2 - link3: the pairs two or more joints apart.
    assert sorted(own) == [
        ("tool/base_link", "tool/link2"),
        ("tool/base_link", "tool/link3"),
        ("tool/link1", "tool/link3"),
    ]


# --- verification and solvers ---------------------------------------------------------------


def test_verification_catches_a_colliding_trajectory(post_scene):
    """The fastest plan without collision checking drives a link through the post: its
    re-verification with the post reports the penetration and not feasible, while the same
    plan meets every other constraint."""
    from redundant_mbd.solvers.scp import solve_scp

    problem = post_scene.problem
    theta0 = post_scene.initial_guess(post_scene.starts[0]).theta0
    free = solve_scp(problem.without_collision(), theta0)
    assert free.feasible
    ver = problem.verify(free.theta)
    assert ver.min_clearance < 0 and not ver.feasible
    assert "obstacle/post" in ver.clearance_pair
    assert ver.max_error <= problem.tolerance


@pytest.fixture(scope="module")
def post_result(post_scene, tmp_path_factory):
    """``scp`` on start 0 of the post scene, and its result file."""
    from redundant_mbd.results import result_to_dict, write_json_atomic
    from redundant_mbd.solvers.scp import solve_scp

    problem = post_scene.problem
    result = solve_scp(problem, post_scene.initial_guess(post_scene.starts[0]).theta0)
    doc = result_to_dict(result, problem, str(post_scene.file), 5.12, 0, method="scp")
    return result, write_json_atomic(doc, tmp_path_factory.mktemp("result") / "post.json")


def test_scp_keeps_the_clearance_and_the_json_says_so(post_scene, post_result):
    """``scp`` with the post: feasible in the dense re-verification (clearance on ten times the
    path points), within 15 % of the fastest plan without the post, and the result file carries
    the clearance that ``verify`` recomputes."""
    from redundant_mbd.solvers.scp import solve_scp

    problem = post_scene.problem
    result, out = post_result
    free = solve_scp(problem.without_collision(), result.theta0)
    ver = result.verification
    assert result.feasible and ver.min_clearance >= problem.collision.clearance
    assert result.duration <= 1.15 * free.duration
    np.testing.assert_allclose(problem.dense_clearance(result.theta)[0], ver.min_clearance)
    doc = json.loads(out.read_text())
    assert doc["clearance"] == 0.02 and doc["min_clearance"] == ver.min_clearance
    assert doc["clearance_pair"] == list(ver.clearance_pair)
    assert main(["verify", str(out), "--scene", str(post_scene.file)]) == 0


def test_mbd_linearised_clearances_are_coal_distances_at_the_reference(post_scene, monkeypatch):
    """MBD's sample clearances: at the trajectory they are linearised at, the smallest contact is
    coal's smallest pair distance at the contact points (band widened so that every pair of the
    post scene is a contact); away from it, every sample's value is the smallest of
    ``d + g . (q - q_ref)`` over the contacts that ``near`` reports, summed here one by one."""
    from redundant_mbd.solvers import mbd_run

    monkeypatch.setattr(mbd_run, "CONTACT_BAND", 1.0)
    problem = post_scene.problem
    theta0 = post_scene.initial_guess(post_scene.starts[0]).theta0
    clear = mbd_run.Clearances(problem)
    clear.update(theta0)
    q_points = (theta0 @ clear.basis.T).T
    exact = problem.collision.profile(q_points).distance.min()
    assert exact < clear.cap  # the reference has contacts: the comparison is not the cap
    assert clear.minimum(theta0) == pytest.approx(exact, abs=1e-12)
    near = problem.collision.near(q_points, 1.0)
    rng = np.random.default_rng(7)
    thetas = theta0 + 0.005 * rng.standard_normal((5, *theta0.shape))  # up to ~0.05 rad
    for theta in thetas:
        q = (theta @ clear.basis.T).T
        brute = min(d + g @ (q[k] - q_points[k]) for k, _, d, g in near)
        assert clear.minimum(theta) == pytest.approx(min(brute, clear.cap), abs=1e-12)


@pytest.fixture(scope="module")
def mbd_post(tmp_path_factory):
    """The planar post scene with the post where MBD's answer (start 1, 50 steps) without
    collision checking swings the workpiece arm through it, while theta0 keeps 8 cm away: the
    scene, theta0, the settings and that answer."""
    from redundant_mbd import solve_mbd

    scene = Scene.load(
        fanblade_copy(
            tmp_path_factory.mktemp("mbd_post"),
            replace=RAISED,
            append=POST_SCENE.replace("xyz = [-0.45, 3.1, 0.1]", "xyz = [1.3, 3.2, 0.1]"),
        )
    )
    theta0 = scene.initial_guess(scene.starts[1]).theta0
    settings = replace(scene.solver, steps=50)
    free = solve_mbd(scene.problem.without_collision(), theta0, settings)
    return scene, theta0, settings, free


def test_mbd_keeps_the_clearance_where_it_would_hit_the_post(mbd_post):
    """MBD with the collision table returns a plan that keeps the clearance in the dense exact
    re-verification where its answer without the table goes through the post, still faster
    than theta0, and its history follows the iterate's clearance and its weight."""
    from redundant_mbd import solve_mbd

    scene, theta0, settings, free = mbd_post
    problem = scene.problem
    clearance = problem.collision.clearance
    assert problem.verify(theta0).min_clearance > clearance
    free_ver = problem.verify(free.theta)
    assert free_ver.min_clearance < 0 and "obstacle/post" in free_ver.clearance_pair
    result = solve_mbd(problem, theta0, settings)
    assert result.feasible and result.verification.min_clearance >= clearance
    assert result.duration < problem.verify(theta0).duration
    assert len(result.history["min_clearance"]) == settings.steps
    assert (result.history["clearance_weight"] >= 0).all()


def test_a_plan_the_linearised_clearances_pass_is_still_checked_exactly(mbd_post):
    """The samples' clearances are not a bound: linearised at theta0, where no pair comes
    within the band of the clearance, they put MBD's colliding answer at the cap, far above the
    clearance; the re-verification (exact, dense) reports its penetration and not feasible, and
    that is what a solve returns (the same plan through ``best_verified``)."""
    from redundant_mbd.solvers import mbd_run

    scene, theta0, _, free = mbd_post
    problem = scene.problem
    clear = mbd_run.Clearances(problem)
    clear.update(theta0)
    assert clear.feasible(clear.minimum(free.theta))  # the approximation alone would pass it
    ver = problem.verify(free.theta)
    assert ver.min_clearance < 0 and not ver.feasible
    _, _, chosen = problem.best_verified([("colliding", free.theta)])
    assert not chosen.feasible


def test_plot_adds_the_clearance_along_the_path(post_scene, post_result, tmp_path):
    pytest.importorskip("matplotlib", reason="needs matplotlib: pip install '.[plots]'")
    import matplotlib.image as mpimg

    out = tmp_path / "plots"
    assert (
        main(["plot", str(post_result[1]), "--scene", str(post_scene.file), "--out", str(out)]) == 0
    )
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "clearance.png",
        "error.png",
        "history.png",
        "joints.png",
        "path.png",
        "program.png",
    ]
    img = mpimg.imread(out / "clearance.png")
    assert len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 50


def _marker_clip(replay, name: str):
    """The animation clip of the closest-pair marker (or line) ``name``."""
    for path, clip in replay.animation.clips.items():
        if path.lower().endswith(f"closest/{name}"):
            return clip
    raise AssertionError(f"no animation of the marker {name}")


def _marker_positions(replay, name: str) -> np.ndarray:
    """Per frame, the animated position (3,) of the closest-pair marker ``name``."""
    return np.array(_marker_clip(replay, name).tracks["position"].values, dtype=float)


def test_replay_draws_the_obstacle_and_the_closest_pair(post_scene, post_result):
    """The post is drawn, and the closest pair's witness points carry the green markers at
    every frame (the plan keeps the clearance), the red ones stay parked out of view."""
    from redundant_mbd.trajectory import Trajectory
    from redundant_mbd.viz import MeshcatServer, build_replay, static_html

    result = post_result[0]
    trajectory = Trajectory(result.theta, result.duration, post_scene.dual_arm.joints)
    with MeshcatServer.start() as server:
        replay = build_replay(post_scene.problem, trajectory, server.visualizer())
        assert len(static_html(replay)) > 1000
    assert any("collision/obstacle/post/" in path for path in replay.collision)
    ok, low = _marker_positions(replay, "ok_a"), _marker_positions(replay, "low_a")
    assert np.all(np.abs(ok).max(axis=1) < 10) and np.all(low[:, 2] < -1e3)


def _marker_red(img: np.ndarray) -> np.ndarray:
    """Pixels of the markers' flat (unlit) red, TOO_CLOSE, within 8 of 255 per channel (the
    triads' pure red and the traced path's shaded 0xDD3311 are further away)."""
    from redundant_mbd.viz.meshcat_replay import TOO_CLOSE

    rgb = np.round(255 * np.array(TOO_CLOSE)).astype(int)
    return np.abs(img - rgb).max(axis=-1) <= 8


def test_a_collision_shows_red_markers_in_the_browser(post_scene, post_result, tmp_path):
    """A plan held still where a link is inside the post: the red markers sit on the witness
    points and show in headless Chromium's rendering; the collision-free plan shows none."""
    pytest.importorskip("matplotlib", reason="needs matplotlib: pip install '.[plots]'")
    from redundant_mbd.trajectory import Trajectory
    from redundant_mbd.viz import MeshcatServer, build_replay, static_html
    from test_viz_export import screenshot

    problem = post_scene.problem
    q = np.array([-2.03, -0.6, -1.74, 1.77, 0.86, 1.28])  # workpiece link1 across the post
    still = np.zeros(problem.theta_shape)
    still[:, -1] = q
    distance, pair, _ = problem.dense_clearance(still)
    assert distance < 0 and "obstacle/post" in pair
    counts = []
    clear = post_result[0]
    for name, theta, duration in (("collide", still, 0.5), ("clear", clear.theta, clear.duration)):
        trajectory = Trajectory(theta, duration, post_scene.dual_arm.joints)
        with MeshcatServer.start() as server:
            replay = build_replay(problem, trajectory, server.visualizer())
            html = tmp_path / f"{name}.html"
            html.write_text(static_html(replay))
        low, ok = _marker_positions(replay, "low_a"), _marker_positions(replay, "ok_a")
        colliding = name == "collide"
        assert np.all((np.abs(low).max(axis=1) < 10) == colliding)
        assert np.all((ok[:, 2] < -1e3) == colliding)
        # the line joins the two witness points: its middle between them, its length theirs
        shown = "low" if colliding else "ok"
        a, b = (_marker_positions(replay, f"{shown}_{end}") for end in "ab")
        line = _marker_clip(replay, f"{shown}_line")
        middle = np.array(line.tracks["position"].values, dtype=float)
        length = np.array(line.tracks["scale"].values, dtype=float)[:, 1]
        np.testing.assert_allclose(middle, 0.5 * (a + b), atol=1e-12)
        # metres; the drawn length is clamped at 1 um (a line of zero length cannot be scaled)
        np.testing.assert_allclose(length, np.linalg.norm(b - a, axis=1), rtol=0, atol=1e-6)
        # red copies of the pair's two bodies while below the clearance, none for the clear plan
        copies = [p for p in replay.animation.clips if "closest/red/" in p.lower()]
        assert len(copies) == (2 if colliding else 0)
        # Software GL in a busy headless Chromium sometimes shows the page before the scene is
        # drawn (seen once in CI: no marker pixel, and none of anything else): a page that shows
        # none of the arms is taken again with more virtual time, three times at most.
        for attempt, budget in enumerate((3000, 6000, 12000)):
            img = screenshot(
                html, tmp_path / f"{name}.png", tmp_path / f"profile_{name}_{attempt}", budget
            )
            if _drawn(img):
                break
        assert _drawn(img), f"{name}: the page shows no arm after three renderings"
        counts.append(int(_marker_red(img).sum()))
    assert counts[0] >= 20 and counts[1] == 0, counts


def _drawn(img: np.ndarray) -> bool:
    """Whether a screenshot shows the scene: the tool arm's orange covers pixels."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return int(((r > 180) & (g > 64) & (g < 166) & (b < 90)).sum()) > 200


def test_verify_with_the_collision_table_reports_the_penetration(post_scene, tmp_path, capsys):
    """A plan solved without the post (same arms and path, no [collision]) re-verified with
    the post's scene: a negative clearance between the post and a link, ``feasible False``, and
    exit code 1; the recorded ``feasible: true`` of the plan does not survive."""
    free_scene = fanblade_copy(tmp_path, "free.toml", replace=RAISED)
    out = tmp_path / "free.json"
    assert main(["solve", str(free_scene), "--output", str(out)]) == 0
    capsys.readouterr()
    assert main(["verify", str(out), "--scene", str(post_scene.file)]) == 1
    printed = capsys.readouterr().out
    clearance = float(printed.split("smallest clearance ")[1].split(" mm")[0])
    assert clearance < 0 and "obstacle/post" in printed and "feasible False" in printed


def test_methods_that_do_not_avoid_collisions_say_so(post_scene, capsys, tmp_path):
    """bilevel on a scene with [collision]: a note on stderr, the clearance columns in the table,
    and the JSON's feasibility is the collision-aware re-verification's; mbd avoids collisions
    and says nothing."""
    out = tmp_path / "bilevel.json"
    main(
        [
            "solve",
            str(post_scene.file),
            "--method",
            "bilevel",
            "--iterations",
            "3",
            "--output",
            str(out),
        ]
    )
    captured = capsys.readouterr()
    assert "bilevel does not avoid collisions" in captured.err
    assert "scp, mbd-scp, mbd, mbd-paper avoid them" in captured.err
    assert "clearance (mm)" in captured.out
    doc = json.loads(out.read_text())
    theta = np.asarray(doc["theta"])
    assert doc["feasible"] == post_scene.problem.verify(theta).feasible
    assert doc["min_clearance"] == post_scene.problem.dense_clearance(theta)[0]
    main(["solve", str(post_scene.file), "--method", "mbd", "--steps", "3", "--output", str(out)])
    assert "does not avoid collisions" not in capsys.readouterr().err


# --- CLI and bad input ----------------------------------------------------------------------


def test_collisions_command_lists_pairs_and_theta0_clearances(post_scene, capsys):
    assert main(["collisions", str(post_scene.file), "--all"]) == 0
    out = capsys.readouterr().out
    assert "obstacle/post" in out and "checked pairs, clearance 20 mm" in out
    assert "not checked: tool/base_link - workpiece/base_link (neither moves)" in out
    rows = [line for line in out.splitlines() if line.strip().endswith("mm")]
    assert len(rows) == len(post_scene.problem.collision.pairs)


def test_collisions_command_without_a_collision_table(capsys):
    assert main(["collisions", str(FANBLADE)]) == 2
    assert "no [collision] table" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("append", "message"),
    [
        ("[collision]\nclearance = -0.01\n", "clearance must be a number >= 0"),
        ("[collision]\ngeometry = 'mesh'\n", "geometry must be one of collision, visual"),
        ("[collision]\ncolour = 1\n", "[collision] unknown key 'colour'"),
        ("[collision]\nallowed = [['tool/link9', 'part']]\n", "unknown body 'tool/link9'"),
        ("[collision]\nallowed = ['tool/link1']\n", "collision.allowed must be a list"),
        ("[[collision.part]]\nshape = 'cone'\n", "shape 'cone': choose one of"),
        ("[[collision.part]]\nshape = 'box'\n", "a box needs 'size'"),
        ("[[collision.part]]\nshape = 'box'\nsize = [0.1, 0.0, 0.1]\n", "size must be > 0"),
        ("[[collision.part]]\nshape = 'sphere'\nradius = -1.0\n", "radius must be > 0"),
        ("[[collision.part]]\nshape = 'mesh'\nfile = 'nowhere.stl'\n", "nowhere.stl' not found"),
        ("[[collision.obstacle]]\nshape = 'sphere'\nradius = 0.1\n", "missing key 'name'"),
        ("[[collision.part]]\nradius = 0.1\n", "collision.part[0] missing key 'shape'"),
        (
            "[[collision.obstacle]]\nname = 'a'\nshape = 'sphere'\nradius = 0.1\n"
            "[[collision.obstacle]]\nname = 'a'\nshape = 'sphere'\nradius = 0.2\n",
            "obstacle name 'a' must be unique",
        ),
    ],
)
def test_bad_collision_tables_are_one_line_errors(append, message, tmp_path, capsys):
    if not append.startswith("[collision]"):
        append = "[collision]\ngeometry = 'visual'\n" + append
    scene = fanblade_copy(tmp_path, append=append)
    assert main(["collisions", str(scene)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(scene) in err and len(err.strip().splitlines()) == 1


def test_package_uris_resolve_through_the_scenes_package_dirs(tmp_path):
    """A user's URDF whose collision mesh is ``package://myarm/meshes/link1.stl``: the tool arm's
    ``package_dirs`` (relative to the scene) holds ``myarm/``, and the mesh's hull is the body
    (its distance to a sphere obstacle is coal's, from the mesh's extent)."""
    trimesh = pytest.importorskip("trimesh")
    meshes = tmp_path / "packages" / "myarm" / "meshes"
    meshes.mkdir(parents=True)
    trimesh.creation.box(extents=(2.0, 0.12, 0.08)).export(meshes / "link1.stl")
    urdf = PLANAR_URDF.read_text().replace(
        '<visual><origin xyz="1.0 0 0" rpy="0 0 0"/><geometry><box size="2.0 0.12 0.08"/>',
        '<collision><origin xyz="1.0 0 0" rpy="0 0 0"/><geometry>'
        '<mesh filename="package://myarm/meshes/link1.stl"/></geometry></collision>'
        '<visual><origin xyz="1.0 0 0" rpy="0 0 0"/><geometry><box size="2.0 0.12 0.08"/>',
    )
    (tmp_path / "arm.urdf").write_text(urdf)
    replace = {
        f'urdf = "{PLANAR_URDF}"\ntcp_frame = "tcp"\nbase_xyz = [0.0, 0.0, 0.0]': (
            'urdf = "arm.urdf"\ntcp_frame = "tcp"\npackage_dirs = ["packages"]\n'
            "base_xyz = [0.0, 0.0, 0.0]"
        )
    }
    append = (
        "[collision]\nclearance = 0.0\n[[collision.obstacle]]\nname = 'ball'\n"
        "shape = 'sphere'\nradius = 0.1\nxyz = [1.0, 0.5, 0.0]\n"
    )
    scene = Scene.load(fanblade_copy(tmp_path, replace=replace, append=append))
    model = scene.problem.collision
    assert "tool/link1" in model.body_names()
    q = np.zeros((1, scene.dual_arm.n_joints))  # link1 along +x from the origin
    pair = next(
        p
        for p in range(len(model.pairs))
        if set(model.pair_names(p)) == {"tool/link1", "obstacle/ball"}
    )
    rot, pos = model.body_placements(model.joint_placements(q))
    assert model.pair_distance(pair, rot[0], pos[0]) == pytest.approx(0.5 - 0.06 - 0.1, abs=1e-6)

    missing = {**replace}
    missing[next(iter(replace))] = replace[next(iter(replace))].replace('"packages"', '"nowhere"')
    with pytest.raises(InputError, match=r"tool_arm\.package_dirs: .*nowhere.* is not a folder"):
        Scene.load(fanblade_copy(tmp_path, name="bad.toml", replace=missing, append=append))


def test_a_junk_mesh_file_is_a_one_line_error(tmp_path, capsys):
    """A file that is no mesh (here: text and NUL bytes named ``.stl``) as an obstacle: one line
    that names the file and gives assimp's reason, none of the C++ loader's location lines."""
    junk = tmp_path / "junk.stl"
    junk.write_bytes(b"not a mesh\x00\x01\x02")
    append = (
        "[collision]\ngeometry = 'visual'\n[[collision.obstacle]]\nname = 'junk'\n"
        f"shape = 'mesh'\nfile = '{junk}'\n"
    )
    scene = fanblade_copy(tmp_path, append=append)
    assert main(["collisions", str(scene)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert str(junk) in err and "cannot read the mesh" in err
    assert "From file" not in err and "in function" not in err and ".cpp" not in err


def test_urdf_without_collision_elements_uses_visuals_with_a_warning(tmp_path, caplog):
    scene = Scene.load(fanblade_copy(tmp_path, append="[collision]\n"))
    with caplog.at_level("WARNING"):
        model = scene.problem.collision
    assert any("no <collision> elements" in r.getMessage() for r in caplog.records)
    assert "tool/link2" in model.body_names()


def test_shape_checks_its_own_values():
    with pytest.raises(InputError, match="length"):
        Shape("cylinder", radius=0.1)
    assert Shape("capsule", radius=0.1, length=0.2).geometry().radius == pytest.approx(0.1)


@pytest.mark.parametrize("name", ["two_ur5_helix", "two_ur5_helix_post"])
def test_shipped_spatial_collision_scenes_load(name):
    """The UR5 scenes' collision meshes resolve through example-robot-data's package dirs."""
    from redundant_mbd.robot import example_robot_data_dir

    try:
        example_robot_data_dir()
    except Exception:
        pytest.skip("needs example-robot-data: pip install '.[robots]'")
    model = Scene.load(ROOT / "robots" / f"{name}.toml").problem.collision
    assert "tool/upper_arm_link" in model.body_names() and "part" in model.body_names()


def test_a_mesh_part_is_its_convex_hull(scene, tmp_path, rng):
    """A part given as an STL file of a box (scaled by 2) has the distances of the same box as a
    primitive: the mesh is read with its scale and checked as its hull."""
    trimesh = pytest.importorskip("trimesh")
    stl = tmp_path / "cube.stl"
    trimesh.creation.box(extents=(0.1, 0.15, 0.05)).export(stl)
    meshed = _model(scene, part=(Shape("mesh", file=stl, scale=(2.0, 2.0, 2.0)),))
    boxed = _model(scene, part=(Shape("box", size=(0.2, 0.3, 0.1)),))
    q = rng.uniform(scene.dual_arm.lower, scene.dual_arm.upper, (30, 6))
    a, b = meshed.profile(q).distance, boxed.profile(q).distance
    np.testing.assert_allclose(a, b, atol=2 * GJK_TOL)


def test_collisions_command_on_a_result_and_a_bad_start(post_scene, post_result, capsys):
    assert main(["collisions", str(post_scene.file), "--result", str(post_result[1])]) == 0
    assert f"over {post_result[1]}" in capsys.readouterr().out
    assert main(["collisions", str(post_scene.file), "--start", "9"]) == 2
    assert "--start 9" in capsys.readouterr().err


def _mesh(vertices: np.ndarray, faces: np.ndarray):
    """A coal triangle mesh (what Pinocchio loads from a URDF's mesh file)."""
    import coal

    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(faces), len(vertices))
    for a, b, c in faces:
        bvh.addTriangle(vertices[a], vertices[b], vertices[c])
    bvh.endModel()
    return bvh


def _hull_distance(vertices: np.ndarray, point: np.ndarray) -> float:
    """Distance from ``point`` to the convex hull of ``vertices`` (brute force, independent of
    coal): the nearest convex combination, a small QP solved by SciPy's SLSQP."""
    from scipy.optimize import minimize

    n = len(vertices)
    res = minimize(
        lambda w: float(np.sum((w @ vertices - point) ** 2)),
        np.full(n, 1.0 / n),
        jac=lambda w: 2.0 * vertices @ (w @ vertices - point),
        bounds=[(0.0, 1.0)] * n,
        constraints=[{"type": "eq", "fun": lambda w: w.sum() - 1.0, "jac": lambda w: np.ones(n)}],
        method="SLSQP",
        options={"ftol": 1e-16, "maxiter": 500},
    )
    return float(np.linalg.norm(res.x @ vertices - point))


def test_a_non_convex_mesh_is_checked_as_its_hull(rng):
    """A non-convex mesh (a T of two boxes) is checked as its convex hull: coal's distance from
    small spheres around it equals the brute-force distance to the hull of its vertices (coal's
    convex wrapper of the mesh itself, not a hull, is off by decimetres for such points)."""
    coal = pytest.importorskip("coal")
    trimesh = pytest.importorskip("trimesh")
    from scipy.spatial import ConvexHull

    from redundant_mbd.collision import convex

    bar = trimesh.creation.box(extents=(0.4, 0.05, 0.05))
    stem = trimesh.creation.box(extents=(0.05, 0.05, 0.3))
    stem.apply_translation((0.0, 0.0, -0.175))
    mesh = trimesh.util.concatenate([bar, stem])
    hull = convex(_mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)))
    vertices = np.asarray(mesh.vertices, dtype=float)
    facets = ConvexHull(vertices).equations  # outward normals: n . x + c <= 0 inside
    radius = 1e-3
    checked = 0
    for _ in range(200):
        point = rng.uniform([-0.3, -0.1, -0.4], [0.3, 0.1, 0.1])
        if (facets[:, :3] @ point + facets[:, 3]).max() < 1e-3:
            continue  # inside or on the hull: SLSQP's distance would be ~0, not a check
        d = coal.distance(
            hull,
            coal.Transform3s(),
            coal.Sphere(radius),
            coal.Transform3s(np.eye(3), point),
            coal.DistanceRequest(),
            coal.DistanceResult(),
        )
        assert d + radius == pytest.approx(_hull_distance(vertices, point), abs=1e-5)
        checked += 1
    assert checked > 50


def _ur5_post_model() -> CollisionModel:
    from redundant_mbd.robot import example_robot_data_dir

    try:
        example_robot_data_dir()
    except Exception:
        pytest.skip("needs example-robot-data: pip install '.[robots]'")
    return Scene.load(ROOT / "robots" / "two_ur5_helix_post.toml").problem.collision


@pytest.mark.parametrize("which", ["planar", "ur5"])
def test_a_joint_step_moves_no_pair_distance_more_than_its_reach(which, post_scene, rng):
    """``_moved`` (the pairs' Lipschitz bounds, :mod:`redundant_mbd.collision.reach`) bounds the
    change of every checked pair's exact distance between random configurations and steps of up
    to 0.2 rad in every joint, up to coal's GJK tolerance at both ends. The bounds are finite
    (revolute arms), and a pair on one arm is bounded by the joints between its bodies only."""
    model = post_scene.problem.collision if which == "planar" else _ur5_post_model()
    dual = model.dual_arm
    q0 = rng.uniform(dual.lower, dual.upper, (40, dual.n_joints))
    q1 = q0 + rng.uniform(-0.2, 0.2, q0.shape) * rng.uniform(0, 1, (len(q0), 1))
    moved = model._moved(q0, q1)
    assert np.all(np.isfinite(moved))
    placed = [model.body_placements(model.joint_placements(q)) for q in (q0, q1)]
    for k in range(len(q0)):
        for p in range(len(model.pairs)):
            d0, d1 = (model.pair_distance(p, rot[k], pos[k]) for rot, pos in placed)
            assert abs(d1 - d0) <= moved[k, p] + gjk_atol(d0) + gjk_atol(d1)
    if which == "ur5":
        p = _index(model, "workpiece/wrist_2_link", "part")
        step = np.zeros((1, dual.n_joints))
        work = dual.workpiece_slice
        step[0, work.start : work.stop - 1] = 0.3  # every workpiece joint but the last
        assert model._moved(np.zeros_like(step), step)[0, p] == 0.0


def test_a_prior_changes_no_profile_and_saves_distances(post_scene, rng, monkeypatch):
    """``profile`` with the profile of nearby configurations as its prior gives the same
    distances as without one, bit for bit, and computes fewer exact distances on configurations
    a small step from the prior's."""
    model = post_scene.problem.collision
    dual = model.dual_arm
    q0 = rng.uniform(dual.lower, dual.upper, (80, dual.n_joints))
    q1 = q0 + rng.uniform(-0.01, 0.01, q0.shape)
    calls = []
    original = model.pair_distance
    monkeypatch.setattr(
        model, "pair_distance", lambda *a, **k: calls.append(1) or original(*a, **k)
    )
    for cap in (0.05, np.inf):  # the uncapped one last, checked below
        prior = model.profile(q0, cap=cap)
        calls.clear()
        plain = model.profile(q1, cap=cap)
        n_plain = len(calls)
        calls.clear()
        screened = model.profile(q1, cap=cap, prior=prior)
        np.testing.assert_array_equal(screened.distance, plain.distance)
        assert len(calls) < n_plain if cap == np.inf else len(calls) <= n_plain
    # The pair is one at that distance (two pairs at the same distance: either), and ``lower``
    # bounds every pair's exact distance.
    rot, pos = model.body_placements(model.joint_placements(q1))
    for k in range(len(q1)):
        exact = np.array([original(p, rot[k], pos[k]) for p in range(len(model.pairs))])
        assert exact[screened.pair[k]] == screened.distance[k]
        assert np.all(screened.lower[k] <= exact + 1e-12)  # bounds below the computed distances


@pytest.mark.parametrize("which", ["planar", "ur5"])
def test_compiled_pair_bounds_equal_the_numpy_reference(which, post_scene, rng):
    """The compiled bounds (both chains' kinematics, every covering sphere, the pairs' sphere
    runs) are the NumPy reference's on random configurations; with ``refine``, a pair whose
    bounding spheres are at least that far apart gets their gap, a weaker bound, not below it."""
    model = post_scene.problem.collision if which == "planar" else _ur5_post_model()
    dual = model.dual_arm
    lo, hi = np.maximum(dual.lower, -np.pi), np.minimum(dual.upper, np.pi)
    q = rng.uniform(lo, hi, (300, dual.n_joints))
    rot, pos = model.body_placements(model.joint_placements(q))
    reference = model.lower_bounds(rot, pos)
    np.testing.assert_allclose(model.pair_bounds(q), reference, rtol=0, atol=1e-12)
    refine = 0.1
    per_pair = model.pair_bounds(q, refine)
    refined = per_pair < refine
    assert refined.any() and not refined.all()
    np.testing.assert_allclose(per_pair[refined], reference[refined], rtol=0, atol=1e-12)
    assert np.all(per_pair[~refined] <= reference[~refined] + 1e-12)


@pytest.mark.parametrize("shape", ["mesh", "box", "plate", "cylinder", "disc", "capsule"])
def test_covering_spheres_contain_every_point_of_the_body(shape, rng):
    """Random points of the body (convex combinations of a hull's vertices; uniform points of a
    primitive) lie in at least one covering sphere: the union contains the body, not only its
    vertices."""
    coal = pytest.importorskip("coal")
    from redundant_mbd.collision import convex

    if shape == "mesh":
        vertices = rng.normal(size=(200, 3)) * [0.3, 0.05, 0.04]
        vertices[:20] += [0.25, 0.0, 0.08]  # a housing at one end
        from scipy.spatial import ConvexHull

        geometry = convex(_mesh(vertices, ConvexHull(vertices).simplices))
        weights = rng.dirichlet(np.full(len(vertices), 0.05), size=5000)
        points = weights @ vertices
    else:
        geometry = {
            "box": coal.Box(0.3, 0.1, 0.08),
            "plate": coal.Box(1.0, 0.6, 0.02),
            "cylinder": coal.Cylinder(0.03, 0.32),
            "disc": coal.Cylinder(0.2, 0.05),
            "capsule": coal.Capsule(0.05, 0.3),
        }[shape]
        box = rng.uniform(-1.0, 1.0, (20000, 3))
        if shape in ("box", "plate"):
            points = box * np.asarray(geometry.halfSide)
        else:
            r, h = geometry.radius, geometry.halfLength
            radial = np.hypot(box[:, 0], box[:, 1]) <= 1.0
            points = box[radial] * [r, r, h + (r if shape == "capsule" else 0.0)]
            if shape == "capsule":  # the body: within r of the axis segment
                axial = np.clip(points[:, 2], -h, h)
                inside = np.hypot(np.hypot(points[:, 0], points[:, 1]), points[:, 2] - axial) <= r
                points = points[inside]
    spheres = covering_spheres(geometry)
    gaps = np.linalg.norm(points[:, None] - spheres[None, :, :3], axis=-1) - spheres[:, 3]
    assert np.all(gaps.min(axis=1) <= 1e-12)


def test_a_problems_program_checks_the_run_up_and_run_out_for_collisions(post_scene, post_result):
    """The solve table's cycle comes from the problem: its program is checked against the
    clearance in the run-up and run-out as the scene's is (`program --speed-scale auto`), and
    the arms alone check nothing."""
    from redundant_mbd.program import fastest_program

    result = post_result[0]
    by_scene = fastest_program(result, post_scene)
    by_problem = fastest_program(result, post_scene.problem)
    assert by_scene is not None and by_problem is not None
    assert by_problem.clearance is not None and by_problem.clearance == by_scene.clearance
    assert by_problem.speed_scale == by_scene.speed_scale
    assert fastest_program(result, post_scene.dual_arm).clearance is None


def _obstacle_on_the_path(post_scene, tmp_path, clearance: float):
    """The post scene's arms with a 6 cm sphere in the tool arm's plane at the path's middle
    point (every theta0 drives the tool arm's last link into it), and ``clearance`` (m)."""
    from redundant_mbd.initial_guess import tool_path_in_world

    problem = post_scene.problem
    guess = post_scene.initial_guess(post_scene.starts[0])
    middle = tool_path_in_world(problem, guess.q_workpiece)[problem.n_points // 2]
    block = f"""
[collision]
clearance = {clearance}
geometry = "visual"

[[collision.obstacle]]
name = "block"
shape = "sphere"
radius = 0.06
xyz = [{middle[0]}, {middle[1]}, 0.0]
"""
    return fanblade_copy(tmp_path, f"block{clearance}.toml", replace=RAISED, append=block)


def test_a_colliding_theta0_is_reported_and_solved_clear(post_scene, tmp_path, capsys):
    """A 6 cm sphere where the tool's last link passes at the path's middle: both elbows' theta0
    collide. ``solve`` says so before solving (the start, the depth, the pair), and the
    feasibility phase turns the link around it: a plan that keeps the clearance."""
    scene_file = _obstacle_on_the_path(post_scene, tmp_path, 0.02)
    out = tmp_path / "r.json"
    code = main(["solve", str(scene_file), "--start", "0", "--output", str(out)])
    captured = capsys.readouterr()
    notes = [line for line in captured.err.splitlines() if "collides" in line]
    assert len(notes) == 1 and notes[0].startswith("redundant-mbd: note: start 0: theta0 (elbow")
    assert "mm deep: clearance" in notes[0] and "short (" in notes[0]
    assert "obstacle/block" in notes[0]
    doc = json.loads(out.read_text())
    assert code == 0 and doc["feasible"] is True and doc["initial"]["branch"].startswith("elbow ")
    assert doc["min_clearance"] >= 0.02


def test_a_plan_that_cannot_exist_says_what_it_misses(post_scene, tmp_path, capsys):
    """A clearance of 3 m between bodies of arms that hold one part: no plan keeps it; the answer
    is not feasible (exit 1) and the table says which constraint it misses and by how much."""
    scene_file = _obstacle_on_the_path(post_scene, tmp_path, 3.0)
    out = tmp_path / "r.json"
    code = main(
        ["solve", str(scene_file), "--start", "0", "--iterations", "3", "--output", str(out)]
    )
    captured = capsys.readouterr()
    assert code == 1 and json.loads(out.read_text())["feasible"] is False
    row = [line for line in captured.out.splitlines() if str(out) in line]
    assert len(row) == 1 and "clearance " in row[0] and " mm short (" in row[0]
