"""Meshcat replay (static HTML, server start/stop) and the timed trajectory export."""

from __future__ import annotations

import base64
import csv
import re
import subprocess

import numpy as np
import pytest

from conftest import FANBLADE
from redundant_mbd import MBDSettings, solve_mbd
from redundant_mbd.cli import main
from redundant_mbd.results import result_to_dict, write_json_atomic
from redundant_mbd.trajectory import Trajectory, limit_ratios


@pytest.fixture(scope="module")
def result_file(tmp_path_factory, scene, guesses):
    result = solve_mbd(scene.problem, guesses[0].theta0, MBDSettings(steps=6, samples=32), rng=0)
    doc = result_to_dict(result, scene.problem, str(FANBLADE), scene.tool_angles[0], 0)
    return write_json_atomic(doc, tmp_path_factory.mktemp("res") / "r.json"), result


def test_static_html_is_self_contained_with_animation(result_file, tmp_path, capsys):
    html = tmp_path / "replay.html"
    assert main(["replay", str(result_file[0]), "--html", str(html)]) == 0
    assert "wrote" in capsys.readouterr().out
    text = html.read_text()
    assert len(text) > 100_000  # three.js viewer and the scene are inlined
    # No external resources: every src/href is absent or a data: URI.
    for ref in re.findall(r'(?:src|href)\s*=\s*"([^"]*)"', text):
        assert ref.startswith("data:"), ref
    assert not re.search(r"<script[^>]+src=", text)
    # The embedded commands carry the objects and the animation.
    blobs = [base64.b64decode(b) for b in re.findall(r"base64,([A-Za-z0-9+/=]+)", text)]
    payload = b"".join(blobs)
    assert b"set_animation" in payload and b"set_object" in payload
    assert b"tool" in payload and b"workpiece" in payload


def test_export_reintegrates_and_respects_limits(result_file, scene, tmp_path):
    file, result = result_file
    out = tmp_path / "traj.csv"
    assert main(["export", str(file), "--rate", "1000", "--out", str(out)]) == 0
    rows = list(csv.reader(out.open()))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    assert header[0] == "t [s]" and header[1] == "workpiece/joint1/q [rad]"
    assert header[7] == "workpiece/joint1/qd [rad/s]" and header[-1] == "tool/joint3/qdd [rad/s^2]"
    t, q, qd = data[:, 0], data[:, 1:7], data[:, 7:13]
    assert t[0] == 0.0 and t[-1] == pytest.approx(result.duration)
    assert np.allclose(np.diff(t)[:-1], 1e-3)
    # Velocities re-integrate to the positions (trapezoid rule).
    integrated = q[0] + np.concatenate(
        [np.zeros((1, 6)), np.cumsum(0.5 * (qd[1:] + qd[:-1]) * np.diff(t)[:, None], axis=0)]
    )
    np.testing.assert_allclose(integrated, q, atol=1e-5)
    # The sampled trajectory follows the path: positions at s = t / t_f against the path.
    problem = scene.problem
    s = t / result.duration
    pts = problem.dual_arm.chain.relative_position(q)[:, :2]
    desired = np.column_stack([np.interp(s, problem.path.s, problem.desired[:, k]) for k in (0, 1)])
    assert np.max(np.linalg.norm(pts - desired, axis=1)) < problem.tolerance + 1e-3  # + chord
    vel, acc = limit_ratios(
        qd, data[:, 13:19], problem.dual_arm.velocity_limits, problem.dual_arm.acceleration_limits
    )
    assert vel <= 1.0 + 1e-3 and acc <= 1.0 + 1e-3
    assert max(vel, acc) > 0.99  # the limit is active: t_f is the minimum time


def test_trajectory_sampling_matches_the_problem(result_file, scene):
    _, result = result_file
    traj = Trajectory(result.theta, result.duration, scene.dual_arm.joints)
    t = traj.times(200.0)
    q, qd, _ = traj.sample(t)
    s = t / result.duration
    np.testing.assert_allclose(q, scene.problem.basis.evaluate(s) @ result.theta.T)
    h = 1e-6
    fd = (traj.sample(t[1:-1] + h)[0] - traj.sample(t[1:-1] - h)[0]) / (2 * h)
    np.testing.assert_allclose(qd[1:-1], fd, atol=1e-4)


def test_export_rejects_a_bad_rate(result_file, tmp_path, capsys):
    out = tmp_path / "never.csv"
    assert main(["export", str(result_file[0]), "--rate", "-5", "--out", str(out)]) == 2
    assert "rate must be > 0 Hz" in capsys.readouterr().err
    assert not out.exists()


def test_plots_are_written_with_content(result_file, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    out = tmp_path / "plots"
    assert main(["plot", str(result_file[0]), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["error.png", "history.png", "joints.png", "path.png", "program.png"]
    import matplotlib.image as mpimg

    for name in names:
        img = mpimg.imread(out / name)
        assert img.shape[0] > 200 and img.shape[1] > 400
        # Not blank: many distinct colours (lines, labels, limits).
        assert len(np.unique(img.reshape(-1, img.shape[-1]), axis=0)) > 50


CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    # Without it, pages of several megabytes of meshes hung Debian's chromium 156 in two of three
    # runs under --virtual-time-budget (measured; with it, four of four finished in 3 s).
    "--run-all-compositor-stages-before-draw",
]


def _chromium() -> str:
    import os
    import shutil

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed in CI (.ci/run installs Debian's chromium)")
        pytest.skip("chromium not installed (Debian: apt-get install chromium); CI runs this test")
    return chromium


def screenshot(html, png, profile, budget_ms=3000, size=(800, 600)) -> np.ndarray:
    """The page ``html`` rendered by headless Chromium after ``budget_ms`` of virtual time: RGB
    in [0, 255], shape (h, w, 3)."""
    subprocess.run(
        [
            _chromium(),
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            f"--window-size={size[0]},{size[1]}",
            f"--virtual-time-budget={budget_ms}",
            f"--screenshot={png}",
            html.as_uri(),
        ],
        capture_output=True,
        timeout=120,
        check=True,
    )
    import matplotlib.image as mpimg

    return (mpimg.imread(png)[..., :3] * 255).round().astype(int)


def test_static_html_renders_in_headless_chromium(result_file, tmp_path):
    pytest.importorskip("matplotlib", reason="needs matplotlib: pip install '.[plots]'")
    html = tmp_path / "replay.html"
    assert main(["replay", str(result_file[0]), "--html", str(html)]) == 0
    img = screenshot(html, tmp_path / "shot.png", tmp_path / "profile")
    assert img.shape[:2] == (600, 800)
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 100  # not blank
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange = (r > 180) & (g > 64) & (g < 166) & (b < 90)  # the tool arm
    assert orange.sum() > 200


@pytest.mark.parametrize("scene_name", ["two_ur5_helix", "fanblade"])
def test_every_link_is_visible_in_the_browser(scene_name, tmp_path):
    """With a distinct flat colour per link, each colour covers pixels of the screenshot: no link
    (a UR5's upper arm and forearm among them, which meshcat's Collada loader dropped) is
    missing, and the camera has the whole scene in view."""
    pytest.importorskip("matplotlib", reason="needs matplotlib: pip install '.[plots]'")
    from conftest import ROOT
    from redundant_mbd import MBDSettings, Scene, solve_mbd
    from redundant_mbd.trajectory import Trajectory
    from redundant_mbd.viz import MeshcatServer, build_replay, static_html

    if scene_name != "fanblade":
        from redundant_mbd.robot import example_robot_data_dir

        try:
            example_robot_data_dir()
        except Exception:
            pytest.skip("needs example-robot-data: pip install '.[robots]'")
    scene = Scene.load(ROOT / "robots" / f"{scene_name}.toml")
    guess = scene.initial_guess(scene.starts[0])
    result = solve_mbd(scene.problem, guess.theta0, MBDSettings(steps=2, samples=8), rng=0)
    trajectory = Trajectory(result.theta, result.duration, scene.dual_arm.joints)
    with MeshcatServer.start() as server:
        replay = build_replay(scene.problem, trajectory, server.visualizer(), colours="links")
        html = tmp_path / "links.html"
        html.write_text(static_html(replay))
    img = screenshot(html, tmp_path / "links.png", tmp_path / "profile")
    counts = {}
    for path, colour in replay.links.items():
        rgb = np.round(255 * np.array(colour)).astype(int)
        counts[path] = int((np.abs(img - rgb).max(axis=-1) <= 8).sum())
    if scene_name == "two_ur5_helix":
        assert len(counts) == 14  # seven links per UR5
        assert any("upper_arm" in p for p in counts) and any("forearm" in p for p in counts)
    hidden = {p: n for p, n in counts.items() if n < 30}
    assert not hidden, f"links with fewer than 30 pixels of their colour: {hidden}"


def test_a_geometry_meshcat_cannot_draw_becomes_its_box_with_a_warning(scene, caplog):
    """No link is dropped silently: an ellipsoid (no meshcat primitive) is drawn as its
    bounding box, and the warning names the file, the geometry and the link."""
    import coal
    import meshcat.geometry as mg
    import pinocchio as pin

    from redundant_mbd.viz.meshes import meshcat_geometry

    arm = scene.dual_arm.tool
    frame = arm.model.getFrameId("tcp")
    obj = pin.GeometryObject(
        "odd",
        frame,
        arm.model.frames[frame].parentJoint,
        pin.SE3.Identity(),
        coal.Ellipsoid(0.1, 0.2, 0.3),
    )
    with caplog.at_level("WARNING"):
        geometry, corners, _ = meshcat_geometry(obj, arm)
    assert isinstance(geometry, mg.Box)
    np.testing.assert_allclose(geometry.lengths, [0.2, 0.4, 0.6])
    np.testing.assert_allclose(corners.max(axis=0), [0.1, 0.2, 0.3])
    message = caplog.records[-1].getMessage()
    assert "planar_3r.urdf" in message and "'odd'" in message and "of link '" in message


def test_an_unreadable_mesh_becomes_its_box_with_a_warning(scene, tmp_path, caplog):
    """A mesh file that trimesh cannot read is drawn as the box of the geometry Pinocchio
    loaded, and both warnings name the file."""
    import coal
    import meshcat.geometry as mg
    import pinocchio as pin

    from redundant_mbd.viz.meshes import meshcat_geometry

    broken = tmp_path / "broken.dae"
    broken.write_text("<COLLADA>not a mesh")
    mesh = coal.BVHModelOBBRSS()
    mesh.beginModel(1, 3)
    mesh.addTriangle(np.zeros(3), np.array([0.1, 0, 0]), np.array([0, 0.2, 0]))
    mesh.endModel()
    arm = scene.dual_arm.tool
    frame = arm.model.getFrameId("tcp")
    obj = pin.GeometryObject(
        "shell", frame, arm.model.frames[frame].parentJoint, pin.SE3.Identity(), mesh
    )
    obj.meshPath = str(broken)
    with caplog.at_level("WARNING"):
        geometry, corners, colours = meshcat_geometry(obj, arm)
    assert isinstance(geometry, mg.Box) and colours is None
    np.testing.assert_allclose(corners.max(axis=0), [0.1, 0.2, 0.0], atol=1e-12)
    messages = [r.getMessage() for r in caplog.records]
    assert all("broken.dae" in m or "planar_3r.urdf" in m for m in messages)
    assert any(str(broken) in m for m in messages) and "'shell'" in messages[-1]


def test_path_tube_surrounds_the_polyline_at_its_radius():
    from redundant_mbd.viz.meshcat_replay import _tube

    s = np.linspace(0, 4 * np.pi, 200)
    helix = np.column_stack([0.1 * np.cos(s), 0.1 * np.sin(s), 0.02 * s])
    vertices, faces = _tube(helix, 0.003, sides=10)
    assert vertices.shape == (200 * 10, 3) and faces.shape == (2 * 199 * 10, 3)
    assert faces.max() == len(vertices) - 1 and faces.min() == 0
    rings = vertices.reshape(200, 10, 3) - helix[:, None]
    np.testing.assert_allclose(np.linalg.norm(rings, axis=-1), 0.003, rtol=1e-5)  # float32
    tangent = np.gradient(helix, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    assert np.abs(np.einsum("rki,ri->rk", rings, tangent)).max() < 1e-6  # rings across the path


def test_replay_frame_option_is_checked(scene, guesses):
    from redundant_mbd import InputError
    from redundant_mbd.trajectory import Trajectory
    from redundant_mbd.viz import build_replay

    trajectory = Trajectory(guesses[0].theta0, guesses[0].duration, scene.dual_arm.joints)
    with pytest.raises(InputError, match="frame must be 'scene' or 'path', got 'tcp'"):
        build_replay(scene.problem, trajectory, frame="tcp")


@pytest.mark.parametrize(
    "link", ["base", "shoulder", "upperarm", "forearm", "wrist1", "wrist2", "wrist3"]
)
def test_drawn_ur5_meshes_lie_on_the_collision_meshes(link):
    """The triangles sent to meshcat lie on the link's surface: their centroids are within 2 mm
    of the link's collision mesh, a separate STL file read by coal (measured: at most 0.8 mm).
    Wrongly indexed triangles (coal's Collada import of the UR5 wrists) cut across the link,
    up to 27 mm off; a wrong unit or up axis would be off by the link's size."""
    import coal

    from redundant_mbd.robot import example_robot_data_dir
    from redundant_mbd.viz.meshes import load_mesh

    try:
        share = example_robot_data_dir()
    except Exception:
        pytest.skip("needs example-robot-data: pip install '.[robots]'")
    meshes = share / "robots" / "ur_description" / "meshes" / "ur5"
    vertices, faces, colours = load_mesh(str(meshes / "visual" / f"{link}.dae"), np.ones(3))
    assert colours.shape == vertices.shape and np.all((0 <= colours) & (colours <= 1))
    collision = coal.MeshLoader().load(str(meshes / "collision" / f"{link}.stl"), np.ones(3))
    centroids = vertices.astype(float)[faces[::7]].mean(axis=1)
    point, origin = coal.Sphere(1e-9), coal.Transform3s()
    gaps = [
        coal.distance(
            point,
            coal.Transform3s(np.eye(3), c),
            collision,
            origin,
            coal.DistanceRequest(),
            coal.DistanceResult(),
        )
        for c in centroids
    ]
    assert max(gaps) < 2e-3


@pytest.mark.parametrize("extent", [0.2, 1.0, 5.0])
def test_camera_distance_just_fits_every_point(extent):
    """At :func:`camera_distance` every point projects inside the field of view (pinhole model,
    with the 5 % margin), 10 % closer some point does not: a 0.2 m and a 5 m scene alike fill
    the view."""
    from redundant_mbd.viz.camera import (
        CAMERA_DIRECTION,
        FIELD_OF_VIEW,
        MIN_ASPECT,
        camera_distance,
    )

    rng = np.random.default_rng(1)
    points = extent * rng.uniform(-1, 1, (300, 3)) * [1.0, 0.5, 0.3] + [2.0, -1.0, 0.5]
    centre = 0.5 * (points.min(axis=0) + points.max(axis=0))
    u = CAMERA_DIRECTION
    up = np.array([0, 0, 1.0]) - u[2] * u
    up /= np.linalg.norm(up)
    right = np.cross(up, u)

    def widest(d):  # the largest |image coordinate| / its half-size, pinhole at centre + d u
        rel = points - (centre + d * u)
        depth = -(rel @ u)
        half = np.tan(FIELD_OF_VIEW / 2)
        return max(
            np.max(np.abs(rel @ up) / depth / half),
            np.max(np.abs(rel @ right) / depth / (MIN_ASPECT * half)),
        )

    d = camera_distance(points)
    assert widest(d) == pytest.approx(1 / 1.05, rel=1e-9)
    assert widest(0.9 * d) > 1 / 1.05
