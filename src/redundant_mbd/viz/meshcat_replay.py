"""Meshcat replay of a result: both arms link by link, both TCP frames, the desired and the traced
path (and, optionally, the tolerance tube and the tool-axis directions).

Every visual geometry of both URDFs is sent to meshcat as :mod:`.meshes` converts it, not by
meshcat's loaders. The camera: :mod:`.camera`.

The paths hang off the workpiece TCP (they move with the part), drawn as tubes whose radius follows
the scene's size; the camera frames the bounding box of both arms over the whole trajectory. The
trajectory plays in real time at the optimised t_f as a meshcat animation that the browser can
scrub.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from ..exceptions import InputError
from ..problem import MinTimeProblem
from ..program import Program
from ..robot import Arm
from ..trajectory import Trajectory
from .camera import frame_camera
from .meshes import meshcat_geometry, visual_model
from .server import MeshcatServer

if TYPE_CHECKING:  # a job's program, replayed like one (no import at run time)
    from ..job import JobProgram

#: Frames per second of the replay animation.
FPS = 30
#: Colours of the arms (RGB in [0, 1]) with ``palette="arms"``.
ARM_COLOURS = {"workpiece": (0.35, 0.55, 0.85), "tool": (0.95, 0.5, 0.1)}
#: The colourings of :func:`build_replay`.
COLOUR_MODES = ("arms", "mesh", "links")
#: Path tube radius as a fraction of the scene's size (the largest extent of both arms' bounding
#: box over the trajectory); the traced path's tube is thinner and drawn inside the desired one.
PATH_RADIUS = 0.006
#: Tool-axis markers: their length as a fraction of the scene's size.
AXIS_LENGTH = 0.05
#: The meshcat node everything is drawn under; it is shifted so that the scene's centre sits at
#: the origin, where meshcat's camera looks.
ROOT = "replay"


@dataclass
class ReplayScene:
    """A meshcat visualizer holding the scene and its animation (see :func:`build_replay`).

    Attributes:
        viewer: The ``meshcat.Visualizer``.
        animation: The ``meshcat.animation.Animation``.
        duration: The trajectory's t_f, seconds.
        links: Meshcat paths of every drawn body, with the colour (RGB in [0, 1]) it got.
        server: The server :func:`build_replay` started, if it started one.
        collision: Meshcat paths of the part's and obstacles' bodies (scenes with collision
            checking).
    """

    viewer: Any
    animation: Any
    duration: float
    links: dict[str, tuple[float, float, float]]
    server: MeshcatServer | None = None
    collision: list[str] = field(default_factory=list)

    def close(self) -> None:
        """Stop the server that :func:`build_replay` started (a viewer passed in is left alone)."""
        if self.server is not None:
            self.server.close()


def distinct_colours(n: int) -> list[tuple[float, float, float]]:
    """``n`` saturated colours of well separated hues (RGB in [0, 1]), none grey."""
    return [colorsys.hsv_to_rgb((k * 0.618034) % 1.0, 0.9, 0.95) for k in range(n)]


def _hex(rgb: tuple[float, float, float]) -> int:
    r, g, b = (round(255 * max(0.0, min(1.0, c))) for c in rgb)
    return (r << 16) | (g << 8) | b


@dataclass
class _ArmView:
    """One arm's drawn bodies: their meshcat paths and colours, local box corners."""

    arm: Arm
    geometry: pin.GeometryModel
    paths: list[str]
    colours: list[tuple[float, float, float]]
    corners: list[np.ndarray]

    def __post_init__(self) -> None:
        self.data = self.arm.model.createData()
        self.geometry_data = self.geometry.createData()

    def placements(self, q: np.ndarray) -> list[np.ndarray]:
        """World placements (4 x 4) of every drawn body at configuration ``q`` (meshcat applies
        a primitive's own intrinsic transform itself)."""
        pin.forwardKinematics(self.arm.model, self.data, q)
        pin.updateGeometryPlacements(self.arm.model, self.data, self.geometry, self.geometry_data)
        base = self.arm.base.homogeneous
        return [base @ placement.homogeneous for placement in self.geometry_data.oMg]


def _load_arm(
    arm: Arm,
    visual: pin.GeometryModel,
    viewer: Any,
    name: str,
    colours: list[tuple[float, float, float]],
    mode: str,
) -> _ArmView:
    """Send every visual body of ``arm`` to ``viewer`` under ``name/<geometry name>``."""
    import meshcat.geometry as g

    paths, corners = [], []
    for obj, colour in zip(visual.geometryObjects, colours, strict=True):
        geometry, box, vertex_colours = meshcat_geometry(obj, arm)
        path = f"{ROOT}/{name}/{obj.name}"
        if mode == "links":  # flat, unlit colours let a screenshot's pixels be counted per link
            material = g.MeshBasicMaterial(color=_hex(colour))
        elif mode == "mesh" and vertex_colours is not None:
            geometry.color = vertex_colours
            material = g.MeshLambertMaterial(color=0xFFFFFF, vertexColors=True)
        elif mode == "mesh" and obj.overrideMaterial:  # a URDF <material> colour
            material = g.MeshLambertMaterial(color=_hex(tuple(np.asarray(obj.meshColor)[:3])))
        else:
            material = g.MeshLambertMaterial(color=_hex(colour))
        viewer[path].set_object(geometry, material)
        paths.append(path)
        corners.append(box)
    return _ArmView(arm, visual, paths, list(colours), corners)


#: Meshcat paths of the collision drawing: the part's and obstacles' bodies, the closest pair.
COLLISION_ROOT = f"{ROOT}/collision"
#: The colour (RGB in [0, 1]) of the closest pair's markers while it is below the clearance.
TOO_CLOSE = (0.9, 0.05, 0.05)


def collision_mesh(geometry: Any) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and faces (F, 3) of a coal part or obstacle geometry (primitives
    tessellated, convex hulls triangulated), in its own frame."""
    import coal
    import trimesh

    if isinstance(geometry, coal.Box):
        mesh = trimesh.creation.box(extents=2 * np.asarray(geometry.halfSide))
    elif isinstance(geometry, coal.Sphere):
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=geometry.radius)
    elif isinstance(geometry, coal.Capsule):
        mesh = trimesh.creation.capsule(height=2 * geometry.halfLength, radius=geometry.radius)
    elif isinstance(geometry, coal.Cylinder):
        mesh = trimesh.creation.cylinder(radius=geometry.radius, height=2 * geometry.halfLength)
    else:
        mesh = trimesh.convex.convex_hull(np.asarray(geometry.points()))
    return np.asarray(mesh.vertices, dtype=np.float32), np.asarray(mesh.faces, dtype=np.uint32)


def _draw_collision(
    viewer: Any, animation: Any, model: Any, q_t: np.ndarray, radius: float
) -> list[str]:
    """The part's and the obstacles' bodies, and per frame the closest checked pair: a sphere
    on each of its two witness points and a line between them, green at or above the
    clearance, red below, and then a red copy over each of its two bodies. Returns the bodies'
    meshcat paths."""
    import meshcat.geometry as g

    rot, pos = model.body_placements(model.joint_placements(q_t))
    placed = np.zeros((len(q_t), len(model.bodies), 4, 4))
    placed[:, :, :3, :3], placed[:, :, :3, 3], placed[:, :, 3, 3] = rot, pos, 1.0
    moving, drawn = [], []
    for b, body in enumerate(model.bodies):
        if body.owner not in ("part", "world"):
            continue
        path = f"{COLLISION_ROOT}/{body.name}/{b}"
        colour = 0x99A3AD if body.owner == "part" else 0x6B5B4B
        material = g.MeshLambertMaterial(color=colour, transparent=True, opacity=0.6)
        viewer[path].set_object(g.TriangularMeshGeometry(*collision_mesh(body.geometry)), material)
        viewer[path].set_transform(placed[0, b])
        drawn.append(path)
        if body.owner == "part":
            moving.append((path, b))
    closest = model.profile(q_t)
    root = f"{COLLISION_ROOT}/closest"
    low = closest.distance < model.clearance
    witness: list[tuple[np.ndarray, np.ndarray] | None] = []
    for k in range(len(q_t)):
        pair = int(closest.pair[k])
        found = None
        if pair >= 0:
            found = model.pair_distance(pair, rot[k], pos[k], witness=True)[1:3]
        witness.append(found)
    # Drawn over everything (no depth test): a penetration's witness points lie inside bodies.
    markers = {
        "ok": g.MeshBasicMaterial(color=0x22AA44, depthTest=False),
        "low": g.MeshBasicMaterial(color=_hex(TOO_CLOSE), depthTest=False),
    }
    # A red copy of each body that is ever in a pair below the clearance, shown on it meanwhile.
    red = sorted({int(b) for k in np.flatnonzero(low) for b in model.pairs[closest.pair[k]]})
    red_material = g.MeshLambertMaterial(color=_hex(TOO_CLOSE), transparent=True, opacity=0.7)

    def frame(k: int) -> dict[str, tuple[np.ndarray, list[float] | None]]:
        """Frame ``k``'s placement (and line scale) of every marker, line and red copy."""
        out: dict[str, tuple[np.ndarray, list[float] | None]] = {}
        ends = witness[k]
        for name in markers:
            shown = ends is not None and (name == "low") == bool(low[k])
            for end, point in zip(("a", "b"), ends or (None, None), strict=True):
                placement = _placed_at(point) if shown and point is not None else _parked()
                out[f"{root}/{name}_{end}"] = (placement, None)
            if shown and ends is not None:
                out[f"{root}/{name}_line"] = _segment(*ends)
            else:
                out[f"{root}/{name}_line"] = (_parked(), [1.0, 1e-6, 1.0])
        pair = set(model.pairs[closest.pair[k]]) if low[k] else set()
        for b in red:
            out[f"{root}/red/{b}"] = (placed[k, b] if b in pair else _parked(), None)
        return out

    # The scene as set (before any animation frame is applied) is frame 0's.
    objects: dict[str, tuple[Any, Any]] = {}
    for name, material in markers.items():
        for end in ("a", "b"):
            objects[f"{root}/{name}_{end}"] = (g.Sphere(3.0 * radius), material)
        objects[f"{root}/{name}_line"] = (g.Cylinder(1.0, radius), material)
    for b in red:
        objects[f"{root}/red/{b}"] = (
            g.TriangularMeshGeometry(*collision_mesh(model.bodies[b].geometry)),
            red_material,
        )
    for path, (placement, scale) in frame(0).items():
        viewer[path].set_object(*objects[path])
        matrix = placement.copy()
        if scale is not None:
            matrix[:3, :3] = matrix[:3, :3] * np.asarray(scale)
        viewer[path].set_transform(matrix)
    for k in range(len(q_t)):
        with animation.at_frame(viewer, k) as f:
            for path, b in moving:
                f[path].set_transform(placed[k, b])
            for path, (placement, scale) in frame(k).items():
                f[path].set_transform(placement)
                if scale is not None:
                    f[path].set_property("scale", "vector3", scale)
    return drawn


def _segment(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, list[float]]:
    """Placement and scale of meshcat's unit cylinder (along its y axis, centred) drawn from
    ``a`` to ``b``."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    placement = _placed_at(0.5 * (a + b))
    if length > 1e-12:
        y = axis / length
        helper = np.array([1.0, 0.0, 0.0]) if abs(y[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
        x = np.cross(y, helper)
        x /= np.linalg.norm(x)
        placement[:3, :3] = np.column_stack([x, y, np.cross(x, y)])
    return placement, [1.0, max(length, 1e-6), 1.0]


def _placed_at(point: np.ndarray) -> np.ndarray:
    placement = np.eye(4)
    placement[:3, 3] = point
    return placement


def _parked() -> np.ndarray:
    """Where a marker that is not shown waits: far below the scene, out of the camera's view
    (three.js animates placements, not visibility or colours, in meshcat's pages)."""
    return _placed_at(np.array([0.0, 0.0, -1e4]))


def _tube(points: np.ndarray, radius: float, sides: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """A closed-ring tube mesh along a polyline ``points`` (N, 3): vertices and faces."""
    points = np.asarray(points, dtype=float)
    tangent = np.gradient(points, axis=0)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    ref = np.eye(3)[int(np.argmin(np.abs(tangent.mean(axis=0))))]
    normals = np.empty_like(points)
    n = np.cross(tangent[0], ref)
    for i, t in enumerate(tangent):  # parallel transport: the rings do not twist
        n = n - (n @ t) * t
        n /= max(np.linalg.norm(n), 1e-12)
        normals[i] = n
    binormals = np.cross(tangent, normals)
    angles = 2 * np.pi * np.arange(sides) / sides
    ring = (
        np.cos(angles)[None, :, None] * normals[:, None]
        + np.sin(angles)[None, :, None] * binormals[:, None]
    )
    vertices = (points[:, None] + radius * ring).reshape(-1, 3)
    seg, side = np.meshgrid(np.arange(len(points) - 1), np.arange(sides), indexing="ij")
    a, b = seg * sides + side, seg * sides + (side + 1) % sides
    c, d = a + sides, b + sides
    faces = np.concatenate([np.stack([a, b, c], -1), np.stack([b, d, c], -1)]).reshape(-1, 3)
    return vertices.astype(np.float32), faces.astype(np.uint32)


def build_replay(
    problem: MinTimeProblem,
    trajectory: Trajectory | Program | JobProgram,
    viewer: Any | None = None,
    tube: bool = False,
    colours: str = "arms",
    axis_every: int = 10,
    frame: str = "scene",
) -> ReplayScene:
    """Load the scene into meshcat and record the replay animation.

    Args:
        problem: The scene's problem (arms and desired path).
        trajectory: The result's trajectory, a :class:`~redundant_mbd.program.Program`
            (run-up, process, run-out; the traced path shows while the tool is on), or a job's
            :class:`~redundant_mbd.job.JobProgram` (each stroke appears on the part as it is
            sprayed).
        viewer: A ``meshcat.Visualizer`` to draw into; by default one connected to a new
            :class:`.MeshcatServer` on 127.0.0.1 (stop it with :meth:`ReplayScene.close`).
        tube: Also draw the tolerance tube around the desired path (transparent).
        colours: ``"arms"``: one shaded colour per arm (:data:`ARM_COLOURS`); ``"mesh"``: the
            meshes' own material colours; ``"links"``: a distinct flat colour per body
            (:func:`distinct_colours`), so that every link can be counted in a screenshot (the
            part and the obstacles are then not drawn).
        axis_every: With an orientation task, draw the path's direction at every k-th point.
        frame: What the camera frames: ``"scene"`` (both arms over the whole trajectory) or
            ``"path"`` (the path where the part is at the start, and its surroundings).
    """
    if frame not in ("scene", "path"):
        raise InputError(f"frame must be 'scene' or 'path', got {frame!r}")
    if colours not in COLOUR_MODES:
        raise InputError(f"colours must be one of {', '.join(COLOUR_MODES)}, got {colours!r}")
    if viewer is None:
        server = MeshcatServer.start()
        try:
            replay = _build(
                problem, trajectory, server.visualizer(), tube, colours, axis_every, frame
            )
        except BaseException:
            server.close()
            raise
        replay.server = server
        return replay
    return _build(problem, trajectory, viewer, tube, colours, axis_every, frame)


def _build(
    problem: MinTimeProblem,
    trajectory: Trajectory | Program | JobProgram,
    viewer: Any,
    tube: bool,
    colours: str,
    axis_every: int,
    frame: str = "scene",
) -> ReplayScene:
    dual = problem.dual_arm
    viewer.delete()
    models = {name: visual_model(getattr(dual, name), name) for name in ("workpiece", "tool")}
    total = sum(len(m.geometryObjects) for m in models.values())
    palette = distinct_colours(total)
    views, used = {}, 0
    for name, visual in models.items():
        count = len(visual.geometryObjects)
        flat = palette[used : used + count] if colours == "links" else [ARM_COLOURS[name]] * count
        used += count
        views[name] = _load_arm(getattr(dual, name), visual, viewer, name, flat, colours)
    plan, q_t, tool_on, frames = _frames(dual, views, trajectory)
    # The scene's extent: every body's box corners over the trajectory.
    corners = [
        (placement[:3, :3] @ box.T).T + placement[:3, 3]
        for snapshot in frames[:: max(1, len(frames) // 20)]
        for name in ("workpiece", "tool")
        for placement, box in zip(snapshot[name], views[name].corners, strict=True)
    ]
    pts = np.concatenate(corners)
    size = float(np.max(pts.max(axis=0) - pts.min(axis=0)))
    if _is_job(trajectory):
        desired = _draw_strokes(viewer, dual, trajectory, size)
    else:
        desired = _draw_path(viewer, problem, plan, size, tube, axis_every)
    animation = _animate(viewer, views, frames, tool_on, isinstance(trajectory, Program))
    if _is_job(trajectory):
        _animate_strokes(viewer, animation, trajectory, len(frames))
    drawn = []
    # With flat link colours (for counting each link's pixels) the translucent part and obstacles
    # would blend over the links: they are left out.
    if problem.collision is not None and colours != "links":
        drawn = _draw_collision(viewer, animation, problem.collision, q_t, PATH_RADIUS * size)
    for name in ("workpiece", "tool"):  # the first frame until the animation starts
        for path, placement in zip(views[name].paths, frames[0][name], strict=True):
            viewer[path].set_transform(placement)
    viewer[f"{ROOT}/part"].set_transform(frames[0]["part"])
    viewer[f"{ROOT}/tool_tcp"].set_transform(frames[0]["tool_tcp"])
    if not tool_on[0] and not _is_job(trajectory):
        viewer[f"{ROOT}/part/traced"].set_transform(_parked())
    viewer["/Grid"].set_property("visible", False)  # seen from above, the 10 m grid hides nothing
    if colours == "links":  # a white background: no link colour is also a background colour
        viewer["/Background"].set_property("visible", False)
    if frame == "path":  # the path in the world where the part is held at the start
        start = frames[0]["part"]
        frame_camera(viewer, ROOT, (start[:3, :3] @ desired.T).T + start[:3, 3], zoom_out=2.5)
    else:
        frame_camera(viewer, ROOT, pts)
    viewer.set_animation(animation, play=True, repetitions=0)
    links = {p: c for view in views.values() for p, c in zip(view.paths, view.colours, strict=True)}
    return ReplayScene(
        viewer=viewer,
        animation=animation,
        duration=trajectory.duration,
        links=links,
        collision=drawn,
    )


def _frames(
    dual: Any, views: dict[str, Any], trajectory: Trajectory | Program | JobProgram
) -> tuple[Trajectory, np.ndarray, np.ndarray, list[dict[str, Any]]]:
    """``(the plan, joint positions per frame, whether the tool is on, each frame's
    placements)``: frame k plays at k / FPS and shows the trajectory at that time (the last one
    at its end). A program (run-up, process, run-out) shows the traced path while the tool is
    on; a plan alone all the time; a job each stroke from when it is sprayed."""
    frame_count = max(2, int(np.ceil(trajectory.duration * FPS)) + 1)
    times = np.minimum(np.arange(frame_count) / FPS, trajectory.duration)
    tool_on = np.ones(len(times), dtype=bool)
    if isinstance(trajectory, Program):
        plan = trajectory.process
        q_t = trajectory.evaluate(times)[0]
        start, end = trajectory.tool_on
        tool_on = (times >= start) & (times <= end)
    elif isinstance(trajectory, Trajectory):
        plan = trajectory
        q_t = trajectory.sample(times)[0]
    else:  # a job: its strokes are drawn by _draw_strokes; "plan": the first one
        plan = next(p.motion for p in trajectory.phases if p.tool_on)
        q_t = trajectory.evaluate(times)[0]
        tool_on = trajectory.is_tool_on(times)
    frames = []
    for q in q_t:
        q_tool, q_work = dual.split(q)
        frames.append(
            {
                "workpiece": views["workpiece"].placements(q_work),
                "tool": views["tool"].placements(q_tool),
                "part": dual.workpiece.tcp_placement(q_work).homogeneous,
                "tool_tcp": dual.tool.tcp_placement(q_tool).homogeneous,
            }
        )
    return plan, q_t, tool_on, frames


def _draw_path(
    viewer: Any,
    problem: MinTimeProblem,
    plan: Trajectory,
    size: float,
    tube: bool,
    axis_every: int,
) -> np.ndarray:
    """The desired and the traced path in the part's frame (with the tolerance tube and the
    tool axes where asked), the two TCP triads; the desired path in 3-D."""
    import meshcat.geometry as g

    dual = problem.dual_arm
    desired = problem.desired
    if desired.shape[1] == 2:
        desired = np.column_stack([desired, np.zeros(len(desired))])
    traced = dual.chain.relative_position(problem.joint_positions(plan.theta).T)
    if problem.task_dim == 2:
        traced[:, 2] = 0.0
    radius = PATH_RADIUS * size
    part = viewer[f"{ROOT}/part"]
    part["desired"].set_object(
        g.TriangularMeshGeometry(*_tube(desired, radius)),
        g.MeshLambertMaterial(color=0x2266DD, transparent=True, opacity=0.45),
    )
    part["traced"].set_object(
        g.TriangularMeshGeometry(*_tube(traced, 0.55 * radius)),
        g.MeshLambertMaterial(color=0xDD3311),
    )
    if tube:
        part["tolerance"].set_object(
            g.TriangularMeshGeometry(*_tube(desired, problem.tolerance, sides=16)),
            g.MeshLambertMaterial(color=0x22AA44, transparent=True, opacity=0.2),
        )
    if problem.normals is not None and axis_every > 0:
        for k in range(0, problem.n_points, axis_every):
            ends = np.stack([desired[k], desired[k] + AXIS_LENGTH * size * problem.normals[k]])
            part[f"axes/{k}"].set_object(
                g.TriangularMeshGeometry(*_tube(ends, 0.3 * radius, sides=6)),
                g.MeshLambertMaterial(color=0x22AA44),
            )
    part["tcp"].set_object(g.triad(0.1 * size))
    viewer[f"{ROOT}/tool_tcp"].set_object(g.triad(0.1 * size))
    return desired


def _is_job(trajectory: Any) -> bool:
    """A job's program (:class:`~redundant_mbd.job.JobProgram`: phases, strokes among them)."""
    return hasattr(trajectory, "tool_intervals")


def _draw_strokes(viewer: Any, dual: Any, program: Any, size: float) -> np.ndarray:
    """Each stroke of a job as the tube it traces on the part (in the part's frame, from its
    exact motion), under ``part/strokes/<phase>``; the points of every stroke."""
    import meshcat.geometry as g

    radius = PATH_RADIUS * size
    drawn = []
    for k, phase in enumerate(program.phases):
        if not phase.tool_on:
            continue
        t = np.linspace(0.0, phase.duration, 200)
        traced = dual.chain.relative_position(phase.evaluate(t)[0])
        if traced.shape[1] == 2:
            traced = np.column_stack([traced, np.zeros(len(traced))])
        viewer[f"{ROOT}/part/strokes/{k}"].set_object(
            g.TriangularMeshGeometry(*_tube(traced, 0.55 * radius)),
            g.MeshLambertMaterial(color=0xDD3311),
        )
        drawn.append(traced)
    viewer[f"{ROOT}/part/tcp"].set_object(g.triad(0.1 * size))
    viewer[f"{ROOT}/tool_tcp"].set_object(g.triad(0.1 * size))
    return np.concatenate(drawn)


def _animate_strokes(viewer: Any, animation: Any, program: Any, frame_count: int) -> None:
    """A job's strokes appear on the part when the tool starts each, and stay: the coating as
    it is laid down (meshcat animates placements, not visibility: parked until then)."""
    times = np.minimum(np.arange(frame_count) / FPS, program.duration)
    for k, phase in enumerate(program.phases):
        if not phase.tool_on:
            continue
        node = viewer[f"{ROOT}/part/strokes/{k}"]
        node.set_transform(np.eye(4) if times[0] >= phase.start else _parked())
        for i, t in enumerate(times):
            with animation.at_frame(viewer, i) as f:
                f[f"{ROOT}/part/strokes/{k}"].set_transform(
                    np.eye(4) if t >= phase.start else _parked()
                )


def _animate(
    viewer: Any,
    views: dict[str, Any],
    frames: list[dict[str, Any]],
    tool_on: np.ndarray,
    is_program: bool,
) -> Any:
    """meshcat's animation of the frames' placements."""
    from meshcat.animation import Animation

    animation = Animation(default_framerate=FPS)
    for k, snapshot in enumerate(frames):
        with animation.at_frame(viewer, k) as f:
            for name in ("workpiece", "tool"):
                for path, placement in zip(views[name].paths, snapshot[name], strict=True):
                    f[path].set_transform(placement)
            f[f"{ROOT}/part"].set_transform(snapshot["part"])
            f[f"{ROOT}/tool_tcp"].set_transform(snapshot["tool_tcp"])
            if is_program:  # meshcat animates placements, not visibility: park it
                f[f"{ROOT}/part/traced"].set_transform(np.eye(4) if tool_on[k] else _parked())
    return animation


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
