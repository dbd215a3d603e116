"""Render the replay screenshots of this folder: solve the first start of each shipped scene
with the default method, build its meshcat replay and screenshot the static page in headless
Chromium (Debian: ``apt-get install chromium``).

Run from the repository root: ``python docs/images/render.py [IMAGE ...]`` (about a minute per
spatial scene on two cores; needs ``pip install '.[robots]'``).
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from redundant_mbd import Scene
from redundant_mbd.solvers.registry import DEFAULT_METHOD, solve
from redundant_mbd.trajectory import Trajectory
from redundant_mbd.viz import MeshcatServer, build_replay, static_html

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
#: (scene, image name, build_replay options)
SHOTS = [
    ("fanblade", "replay_fanblade", {}),
    ("two_ur5_helix", "replay_two_ur5_helix", {}),
    ("two_ur5_helix", "replay_two_ur5_helix_path", {"frame": "path", "colours": "mesh"}),
    ("panda_ur5_helix", "replay_panda_ur5_helix", {}),
    ("two_ur5_helix_post", "replay_two_ur5_helix_post", {"colours": "mesh"}),
    ("two_ur5_panel", "replay_two_ur5_panel", {"colours": "mesh"}),
]
#: Chromium flags of the browser test (tests/test_viz_export.py): software GL, no sandbox.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--run-all-compositor-stages-before-draw",
]


def render(scene_name: str, image: str, options: dict, size=(1000, 700)) -> Path:
    """Solve start 0 of ``robots/<scene_name>.toml`` and write ``<image>.png`` here."""
    scene = Scene.load(ROOT / "robots" / f"{scene_name}.toml")
    guess = scene.initial_guess(scene.starts[0])
    result = solve(DEFAULT_METHOD, scene.problem, guess.theta0[None])[0]
    trajectory = Trajectory(result.theta, result.duration, scene.dual_arm.joints)
    png = HERE / f"{image}.png"
    with tempfile.TemporaryDirectory() as tmp, MeshcatServer.start() as server:
        html = Path(tmp) / "replay.html"
        html.write_text(
            static_html(build_replay(scene.problem, trajectory, server.visualizer(), **options))
        )
        chromium = shutil.which("chromium") or shutil.which("chromium-browser") or "chromium"
        subprocess.run(
            [
                chromium,
                *FLAGS,
                f"--user-data-dir={tmp}/profile",
                f"--window-size={size[0]},{size[1]}",
                "--virtual-time-budget=3000",
                f"--screenshot={png}",
                html.as_uri(),
            ],
            capture_output=True,
            timeout=180,
            check=True,
        )
    print(f"{png.relative_to(ROOT)}: t_f {result.duration:.3f} s, feasible {result.feasible}")
    return png


if __name__ == "__main__":
    import sys

    wanted = set(sys.argv[1:])  # image names; none: all
    for name, image, options in SHOTS:
        if not wanted or image in wanted:
            render(name, image, options)
