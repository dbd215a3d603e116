"""A Franka Panda (fingers locked) traces the helix on a part held by a UR5.

Both robots come from ``example-robot-data`` (``pip install ".[robots]"``); the Panda's finger
joints are removed with Pinocchio's reduced model (``locked_joints`` in the scene). Same task as
``two_ur5_helix.py``: 1 mm position tolerance, the hand's z axis within 0.05 rad of the normals.
Run: ``python examples/panda_ur5_helix.py``.
"""

from __future__ import annotations

from pathlib import Path

from two_ur5_helix import run

SCENE = Path(__file__).resolve().parents[1] / "robots" / "panda_ur5_helix.toml"

if __name__ == "__main__":
    run(SCENE)
