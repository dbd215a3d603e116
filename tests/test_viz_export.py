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
    assert names == ["error.png", "history.png", "joints.png", "path.png"]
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
]


def test_static_html_renders_in_headless_chromium(result_file, tmp_path):
    import os
    import shutil

    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed in CI (.ci/run installs Debian's chromium)")
        pytest.skip("chromium not installed (Debian: apt-get install chromium); CI runs this test")
    html = tmp_path / "replay.html"
    assert main(["replay", str(result_file[0]), "--html", str(html)]) == 0
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            chromium,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={tmp_path / 'profile'}",
            "--window-size=800,600",
            "--virtual-time-budget=3000",
            f"--screenshot={shot}",
            html.as_uri(),
        ],
        capture_output=True,
        timeout=120,
        check=True,
    )
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)[..., :3]
    assert img.shape[:2] == (600, 800)
    assert len(np.unique((img * 255).astype(int).reshape(-1, 3), axis=0)) > 100  # not blank
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    orange = (r > 0.7) & (g > 0.25) & (g < 0.65) & (b < 0.35)  # the tool arm
    assert orange.sum() > 200
