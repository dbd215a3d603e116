"""Meshcat replay of a result: both arms, both TCP frames, the desired and the traced path.

The desired path and the traced path hang off the workpiece TCP (so they move with the part), and
the trajectory plays in real time at the optimised t_f as a meshcat animation that the browser can
scrub. Arms are drawn from their URDF visuals through Pinocchio's ``MeshcatVisualizer``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from ..exceptions import InputError
from ..problem import MinTimeProblem
from ..robot import Arm
from ..trajectory import Trajectory
from .server import MeshcatServer

logger = logging.getLogger(__name__)

#: Frames per second of the replay animation.
FPS = 30


@dataclass
class ReplayScene:
    """A meshcat visualizer holding the scene and its animation (see :func:`build_replay`)."""

    viewer: Any  # meshcat.Visualizer
    animation: Any  # meshcat.animation.Animation
    duration: float
    server: MeshcatServer | None = None  # the server build_replay started, if it started one

    def close(self) -> None:
        """Stop the server that :func:`build_replay` started (a viewer passed in is left alone)."""
        if self.server is not None:
            self.server.close()


def _arm_visualizer(arm: Arm, viewer: Any, name: str, color: np.ndarray) -> Any:
    from pinocchio.visualize import MeshcatVisualizer

    if arm.urdf_path is None:
        raise InputError(f"{arm.source}: the {name} arm has no URDF file to draw")
    try:
        visual = pin.buildGeomFromUrdf(
            arm.model, str(arm.urdf_path), pin.GeometryType.VISUAL, None, list(arm.package_dirs)
        )
    except Exception as exc:  # missing meshes, unknown package:// paths
        raise InputError(f"{arm.urdf_path}: cannot load the visual geometry: {exc}") from exc
    import coal

    for obj in visual.geometryObjects:
        if isinstance(obj.geometry, coal.ShapeBase):  # primitives get one colour per arm
            obj.meshColor = color
    viz = MeshcatVisualizer(arm.model, pin.GeometryModel(), visual)
    viz.initViewer(viewer=viewer)
    viz.loadViewerModel(rootNodeName=name)
    viewer[name].set_transform(arm.base.homogeneous)
    return viz


def build_replay(
    problem: MinTimeProblem, trajectory: Trajectory, viewer: Any | None = None
) -> ReplayScene:
    """Load the scene into meshcat and record the replay animation.

    Args:
        problem: The scene's problem (arms and desired path).
        trajectory: The result's trajectory.
        viewer: A ``meshcat.Visualizer`` to draw into; by default one connected to a new
            :class:`.MeshcatServer` on 127.0.0.1 (stop it with :meth:`ReplayScene.close`).
    """
    if viewer is None:
        server = MeshcatServer.start()
        try:
            viewer = server.visualizer()
            replay = _build(problem, trajectory, viewer)
        except BaseException:
            server.close()
            raise
        replay.server = server
        return replay
    return _build(problem, trajectory, viewer)


def _build(problem: MinTimeProblem, trajectory: Trajectory, viewer: Any) -> ReplayScene:
    import meshcat.geometry as g
    from meshcat.animation import Animation

    dual = problem.dual_arm
    viewer.delete()
    vizs = {
        "workpiece": _arm_visualizer(
            dual.workpiece, viewer, "workpiece", np.array([0.35, 0.55, 0.85, 1.0])
        ),
        "tool": _arm_visualizer(dual.tool, viewer, "tool", np.array([0.95, 0.5, 0.1, 1.0])),
    }
    desired = problem.desired
    if desired.shape[1] == 2:
        desired = np.column_stack([desired, np.zeros(len(desired))])
    q_path = problem.joint_positions(trajectory.theta)  # (n, N) at the path points
    traced = dual.chain.relative_position(q_path.T)
    if problem.task_dim == 2:
        traced[:, 2] = 0.0
    part = viewer["part"]
    part["desired"].set_object(
        g.Line(g.PointsGeometry(desired.T.astype(np.float32)), g.LineBasicMaterial(color=0x2266DD))
    )
    part["traced"].set_object(
        g.Line(g.PointsGeometry(traced.T.astype(np.float32)), g.LineBasicMaterial(color=0xDD3311))
    )
    part["tcp"].set_object(g.triad(0.3))
    viewer["tool_tcp"].set_object(g.triad(0.3))

    times = np.linspace(
        0.0, trajectory.duration, max(2, int(np.ceil(trajectory.duration * FPS)) + 1)
    )
    q_t = trajectory.sample(times)[0]
    animation = Animation(default_framerate=FPS)
    for frame, q in enumerate(q_t):
        q_tool, q_work = dual.split(q)
        with animation.at_frame(viewer, frame) as f:
            for name, arm_q in (("workpiece", q_work), ("tool", q_tool)):
                viz = vizs[name]
                viz.viewer = f
                viz.display(arm_q)
                f[name].set_transform(getattr(dual, name).base.homogeneous)
            f["part"].set_transform(dual.workpiece.tcp_placement(q_work).homogeneous)
            f["tool_tcp"].set_transform(dual.tool.tcp_placement(q_tool).homogeneous)
    for viz in vizs.values():
        viz.viewer = viewer
    _frame_camera(viewer, dual, q_t)
    viewer.set_animation(animation, play=True, repetitions=0)
    return ReplayScene(viewer=viewer, animation=animation, duration=trajectory.duration)


def _frame_camera(viewer: Any, dual: Any, q_t: np.ndarray) -> None:
    """Aim the camera at the middle of both arms, from above and to the side."""
    import meshcat.transformations as tf

    points = [dual.tool.base.translation, dual.workpiece.base.translation]
    for q in q_t[:: max(1, len(q_t) // 10)]:
        q_tool, q_work = dual.split(q)
        points += [
            dual.tool.tcp_placement(q_tool).translation,
            dual.workpiece.tcp_placement(q_work).translation,
        ]
    pts = np.array(points)
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    size = float(np.max(pts.max(axis=0) - pts.min(axis=0))) + 1.0
    viewer["/Cameras/default"].set_transform(tf.translation_matrix(centre))
    # The camera's "rotated" frame has y up (three.js): look from above, slightly to the side.
    viewer["/Cameras/default/rotated/<object>"].set_property(
        "position", [0.2 * size, 0.9 * size, 0.45 * size]
    )


def static_html(replay: ReplayScene) -> str:
    """A self-contained HTML page of the scene and its animation (no server, no network)."""
    return replay.viewer.static_html()


def close_viewer(viewer: Any) -> None:
    """Stop the meshcat server process a plain ``meshcat.Visualizer()`` started (0.3.2's
    ``close()`` raises instead). Such a server listens on every interface: prefer
    :class:`.MeshcatServer`."""
    proc = getattr(getattr(viewer, "window", None), "server_proc", None)
    if proc is not None and proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except Exception:  # still alive: kill it
            proc.kill()
            proc.wait(timeout=5)
