"""Scene files (TOML): two arms, a path, the problem, the initial guess and solver settings.

A scene is a public contract; docs/scene-file.md documents every key. File paths inside a
scene are relative to the scene file. Unknown keys, missing required keys and wrong types raise
:class:`~redundant_mbd.exceptions.SceneError` naming the file and the key.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from .basis import make_basis
from .collision import CollisionModel, CollisionSettings
from .constants import DEFAULT_SCENE_OBJECTIVE, DEFAULT_TOLERANCE, OBJECTIVES
from .dual_arm import DualArm
from .exceptions import InputError, SceneError
from .initial_guess import InitialGuess, initial_guess, initial_guess_numerical
from .path import CartesianPath
from .problem import MinTimeProblem
from .robot import Arm, resolve_urdf
from .scene_keys import (
    ARM_KEYS,
    ARM_REQUIRED,
    COLLISION_TYPES,
    GUESS_TYPES,
    PROBLEM_TYPES,
    SCP_REMOVED,
    SCP_TYPES,
    SECTIONS,
    SHAPE_TYPES,
    SOLVER_TYPES,
    check_known,
    check_scene_value,  # noqa: F401 (the sweep's import)
    solver_kind,
    typed_value,
)
from .shapes import SHAPES, Shape
from .solvers.mbd import MBDSettings
from .solvers.scp.settings import SCPSettings


@dataclass(frozen=True)
class ArmSpec:
    """One ``[tool_arm]`` / ``[workpiece_arm]`` table, with paths resolved."""

    urdf: Path
    tcp_frame: str
    acceleration_limits: tuple[float, ...]
    base_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_limits: tuple[float, ...] | None = None
    position_lower: tuple[float, ...] | None = None
    position_upper: tuple[float, ...] | None = None
    locked_joints: dict[str, float] | None = None
    package_dirs: tuple[str, ...] = ()
    jerk_limits: tuple[float, ...] | None = None
    home: tuple[float, ...] | None = None

    def load(self, name: str, scene_file: Path) -> Arm:
        """Build the :class:`~redundant_mbd.robot.Arm` (errors name the scene file and table)."""
        if (self.position_lower is None) != (self.position_upper is None):
            raise SceneError(
                f"{scene_file}: [{name}_arm] give both position_lower and position_upper, or neither"
            )
        limits = None
        if self.position_lower is not None and self.position_upper is not None:
            limits = (self.position_lower, self.position_upper)
        try:
            return Arm.from_urdf(
                self.urdf,
                self.tcp_frame,
                self.acceleration_limits,
                base_xyz=self.base_xyz,
                base_rpy=self.base_rpy,
                velocity_limits=self.velocity_limits,
                position_limits=limits,
                name=name,
                package_dirs=self.package_dirs,
                locked_joints=self.locked_joints,
                jerk_limits=self.jerk_limits,
                home=self.home,
            )
        except InputError as exc:
            raise exc.prefixed(f"{scene_file}: [{name}_arm] ") from exc


@dataclass(frozen=True)
class Scene:
    """A parsed and validated scene file.

    Attributes:
        file: The scene file.
        tool_arm: The tool arm A.
        workpiece_arm: The workpiece arm B.
        path_file: The path CSV.
        tolerance: Cartesian tolerance, metres.
        basis: Basis kind (``"monomial"``).
        degree: Basis degree.
        workpiece_tcp_xyz: Where B holds the part (its TCP position), metres.
        workpiece_tcp_rpy: B's TCP orientation, roll-pitch-yaw, radians.
        tool_axis: Tool TCP axis that follows the path's normals (orientation task).
        angle_tolerance: Angle tolerance of the orientation task, radians (paths with normals).
        reachable_from_rest: The plan's end states must be reachable from rest and stoppable
            under the jerk limits (:class:`~redundant_mbd.problem.MinTimeProblem`); None: as
            the objective decides (on with ``"cycle"``).
        jerk_limited: The plan keeps the jerk limits at the path points; None: as the objective
            decides.
        objective: ``"cycle"`` (run-up + t_f + run-out, the default:
            :data:`~redundant_mbd.constants.DEFAULT_SCENE_OBJECTIVE`) or ``"t_f"`` (the
            paper's problem).
        tcp_speed: A recipe's tool speed along the path, m/s, or None.
        rest_velocity_fraction: Velocity share allowed at the ends with ``reachable_from_rest``
            (None: the objective's default).
        tool_angles: Tool TCP angles of the starts (planar 3R arms, analytic IK), radians.
        tool_rpys: Tool TCP orientations of the starts (any arms, numerical IK), roll-pitch-yaw
            in the world frame, radians.
        ik_seed: Seed of the numerical IK's random restarts.
        alternatives: A start whose theta0 misses a tolerance or collides tries the other IK
            branches and, where the path's normals leave it free, other twists about the tool
            axis (:func:`~redundant_mbd.initial_guess.initial_guess_numerical`; planar scenes:
            the better elbow branch, always).
        solver: MBD settings (``[solver]``, every key optional).
        scp: SCP settings (``[solver.scp]``, every key optional).
        seed: Random seed of the solver.
        collision: Collision checking (``[collision]``), or None.
    """

    file: Path
    tool_arm: ArmSpec
    workpiece_arm: ArmSpec
    path_file: Path
    tolerance: float = DEFAULT_TOLERANCE
    basis: str = "monomial"
    degree: int = 9
    workpiece_tcp_xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    workpiece_tcp_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tool_axis: str = "z"
    angle_tolerance: float | None = None
    reachable_from_rest: bool | None = None
    jerk_limited: bool | None = None
    rest_velocity_fraction: float | None = None
    objective: str = DEFAULT_SCENE_OBJECTIVE
    tcp_speed: float | None = None
    tool_angles: tuple[float, ...] = ()
    tool_rpys: tuple[tuple[float, float, float], ...] = ()
    ik_seed: int = 0
    alternatives: bool = True
    solver: MBDSettings = field(default_factory=MBDSettings)
    scp: SCPSettings = field(default_factory=SCPSettings)
    seed: int = 0
    collision: CollisionSettings | None = None

    @classmethod
    def load(cls, file: str | Path) -> Scene:
        """Parse and validate a scene file (nothing is loaded yet besides the TOML)."""
        file = Path(file)
        try:
            text = file.read_text()
        except FileNotFoundError:
            raise SceneError(f"{file}: scene file not found") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise SceneError(f"{file}: cannot read scene file ({exc})") from exc
        try:
            raw = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"{file}: invalid TOML: {exc}") from None
        return cls.from_dict(raw, file)

    @classmethod
    def from_dict(cls, raw: dict[str, Any], file: Path) -> Scene:
        """Validate a parsed TOML document; ``file`` anchors relative paths and messages."""
        base = file.parent
        check_known(raw, SECTIONS, file, "")
        for section in ("tool_arm", "workpiece_arm", "path", "initial_guess"):
            if section not in raw:
                raise SceneError(f"{file}: missing table [{section}]")
        for section in SECTIONS:
            if section in raw and not isinstance(raw[section], dict):
                raise SceneError(f"{file}: [{section}] must be a table")
        path_file = _path_file(raw["path"], file, base)
        problem = _problem_values(raw.get("problem", {}), file)
        guess = _guess_values(raw["initial_guess"], file)
        solver = _solver_values(dict(raw.get("solver", {})), file)
        return cls(
            file=file,
            tool_arm=_arm_spec(raw, "tool_arm", file, base),
            workpiece_arm=_arm_spec(raw, "workpiece_arm", file, base),
            path_file=path_file,
            **problem,
            **_workpiece_tcp(raw["initial_guess"], file),
            **guess,
            **solver,
            collision=_collision_settings(raw["collision"], file) if "collision" in raw else None,
        )

    # --- building the objects ---------------------------------------------------------------------

    @cached_property
    def dual_arm(self) -> DualArm:
        """Both arms, loaded from their URDFs."""
        return DualArm(
            tool=self.tool_arm.load("tool", self.file),
            workpiece=self.workpiece_arm.load("workpiece", self.file),
        )

    @cached_property
    def path(self) -> CartesianPath:
        """The desired path."""
        return CartesianPath.from_csv(self.path_file)

    @cached_property
    def problem(self) -> MinTimeProblem:
        """The minimum-time problem of this scene."""
        collision = None
        if self.collision is not None:
            try:
                collision = CollisionModel(self.dual_arm, self.collision, str(self.file))
            except InputError as exc:
                message = str(exc)
                prefix = "" if message.startswith(str(self.file)) else f"{self.file}: [collision] "
                raise exc.prefixed(prefix) from exc
        try:
            return MinTimeProblem(
                self.dual_arm,
                self.path,
                self.tolerance,
                make_basis(self.basis, self.degree),
                tool_axis=self.tool_axis,
                angle_tolerance=self.angle_tolerance,
                collision=collision,
                reachable_from_rest=self.reachable_from_rest,
                jerk_limited=self.jerk_limited,
                rest_velocity_fraction=self.rest_velocity_fraction,
                objective=self.objective,
                tcp_speed=self.tcp_speed,
            )
        except InputError as exc:
            raise exc.prefixed(f"{self.file}: [problem] ") from exc

    @property
    def starts(self) -> tuple[float | tuple[float, float, float], ...]:
        """The starts: tool angles (planar scenes) or tool orientations (numerical IK)."""
        return self.tool_angles if self.tool_angles else self.tool_rpys

    def initial_guess(self, start: float | tuple[float, float, float]) -> InitialGuess:
        """theta0 for one start: a tool angle (radians, analytic planar IK) or a tool orientation
        ``(roll, pitch, yaw)`` (numerical IK)."""
        xyz, rpy = np.asarray(self.workpiece_tcp_xyz), np.asarray(self.workpiece_tcp_rpy)
        if np.ndim(start) == 0:
            return initial_guess(self.problem, float(start), xyz, rpy)  # type: ignore[arg-type]
        return initial_guess_numerical(
            self.problem,
            np.asarray(start, dtype=float),
            xyz,
            rpy,
            seed=self.ik_seed,
            alternatives=self.alternatives,
        )


def _path_file(table: dict[str, Any], file: Path, base: Path) -> Path:
    """The ``[path]`` table's CSV file, resolved against the scene's folder."""
    check_known(table, ("file",), file, "path")
    if "file" not in table:
        raise SceneError(f"{file}: [path] missing key 'file'")
    return (base / typed_value(table["file"], "str", file, "path.file")).resolve()


def _problem_values(problem: dict[str, Any], file: Path) -> dict[str, Any]:
    """The ``[problem]`` table's values, checked, as :class:`Scene` fields."""
    check_known(problem, tuple(PROBLEM_TYPES), file, "problem")
    rest = jerk_limited = None
    if "reachable_from_rest" in problem:
        rest = typed_value(
            problem["reachable_from_rest"], "bool", file, "problem.reachable_from_rest"
        )
    if "jerk_limited" in problem:
        jerk_limited = typed_value(problem["jerk_limited"], "bool", file, "problem.jerk_limited")
    objective = typed_value(
        problem.get("objective", DEFAULT_SCENE_OBJECTIVE), "str", file, "problem.objective"
    )
    if objective not in OBJECTIVES:
        raise SceneError(
            f"{file}: problem.objective must be one of {', '.join(OBJECTIVES)}, got {objective!r}"
        )
    for key, value in (("jerk_limited", jerk_limited), ("reachable_from_rest", rest)):
        if objective == "cycle" and value is False:
            raise SceneError(
                f"{file}: problem.{key} = false: objective = 'cycle'"
                + ("" if "objective" in problem else " (the default)")
                + " plans run at their own speed, so it must be true (or left out); "
                "objective = 't_f' is the paper's problem"
            )
    fraction = None
    if "rest_velocity_fraction" in problem:
        fraction = typed_value(
            problem["rest_velocity_fraction"], "float", file, "problem.rest_velocity_fraction"
        )
    if fraction is not None and not 0.0 < fraction < 1.0:
        raise SceneError(
            f"{file}: problem.rest_velocity_fraction must be in (0, 1), got {fraction}"
        )
    tool_axis = typed_value(problem.get("tool_axis", "z"), "str", file, "problem.tool_axis")
    angle_tolerance = None
    if "angle_tolerance" in problem:
        angle_tolerance = typed_value(
            problem["angle_tolerance"], "float", file, "problem.angle_tolerance"
        )
    tolerance = typed_value(
        problem.get("tolerance", DEFAULT_TOLERANCE), "float", file, "problem.tolerance"
    )
    if not tolerance > 0:
        raise SceneError(f"{file}: problem.tolerance must be > 0 (metres), got {tolerance}")
    basis = typed_value(problem.get("basis", "monomial"), "str", file, "problem.basis")
    degree = typed_value(problem.get("degree", 9), "int", file, "problem.degree")
    try:
        make_basis(basis, degree)
    except InputError as exc:
        raise SceneError(f"{file}: [problem] {exc}") from None
    if basis != "monomial":
        raise SceneError(
            f"{file}: problem.basis = {basis!r}: results store monomial coefficients; the "
            "solver samples in Bernstein coordinates already (solver.coordinates)"
        )
    return {
        "tolerance": tolerance,
        "basis": basis,
        "degree": degree,
        "tool_axis": tool_axis,
        "angle_tolerance": angle_tolerance,
        "reachable_from_rest": rest,
        "jerk_limited": jerk_limited,
        "rest_velocity_fraction": fraction,
        "objective": objective,
        "tcp_speed": _tcp_speed(problem, file),
    }


def _tcp_speed(problem: dict[str, Any], file: Path) -> float | None:
    """``[problem] tcp_speed``, m/s > 0, or None."""
    if "tcp_speed" not in problem:
        return None
    speed = typed_value(problem["tcp_speed"], "float", file, "problem.tcp_speed")
    if not speed > 0:
        raise SceneError(f"{file}: problem.tcp_speed must be > 0 (m/s), got {speed}")
    return speed


def _guess_values(guess: dict[str, Any], file: Path) -> dict[str, Any]:
    """The ``[initial_guess]`` table's tool-arm values, checked, as :class:`Scene` fields (the
    workpiece TCP: :func:`_workpiece_tcp`)."""
    check_known(guess, tuple(GUESS_TYPES), file, "initial_guess")
    if "workpiece_tcp_xyz" not in guess:
        raise SceneError(f"{file}: [initial_guess] missing key 'workpiece_tcp_xyz'")
    if ("tool_angles" in guess) == ("tool_rpys" in guess):
        raise SceneError(
            f"{file}: [initial_guess] give either tool_angles (planar 3R arms, analytic IK) "
            "or tool_rpys (any arms, numerical IK)"
        )
    angles: tuple[float, ...] = ()
    rpys: tuple[tuple[float, float, float], ...] = ()
    if "tool_angles" in guess:
        angles = typed_value(guess["tool_angles"], "floats", file, "initial_guess.tool_angles")
    else:
        value = guess["tool_rpys"]
        if not isinstance(value, list) or not value:
            raise SceneError(
                f"{file}: initial_guess.tool_rpys must be a list of [roll, pitch, yaw], got "
                f"{value!r}"
            )
        rpys = tuple(
            typed_value(v, "vec3", file, f"initial_guess.tool_rpys[{k}]")
            for k, v in enumerate(value)
        )
    ik_seed = typed_value(guess.get("ik_seed", 0), "int", file, "initial_guess.ik_seed")
    alternatives = typed_value(
        guess.get("alternatives", True), "bool", file, "initial_guess.alternatives"
    )
    return {
        "tool_angles": angles,
        "tool_rpys": rpys,
        "ik_seed": ik_seed,
        "alternatives": alternatives,
    }


def _workpiece_tcp(guess: dict[str, Any], file: Path) -> dict[str, Any]:
    """The workpiece arm's TCP of the initial guess (``[initial_guess]``), as Scene fields."""
    return {
        "workpiece_tcp_xyz": typed_value(
            guess["workpiece_tcp_xyz"], "vec3", file, "initial_guess.workpiece_tcp_xyz"
        ),
        "workpiece_tcp_rpy": typed_value(
            guess.get("workpiece_tcp_rpy", [0.0, 0.0, 0.0]),
            "vec3",
            file,
            "initial_guess.workpiece_tcp_rpy",
        ),
    }


def _solver_values(table: dict[str, Any], file: Path) -> dict[str, Any]:
    """The ``[solver]`` table (MBD's settings, ``seed``, ``[solver.scp]``), checked, as
    :class:`Scene` fields."""
    check_known(table, (*SOLVER_TYPES, "seed", "scp"), file, "solver")
    seed = typed_value(table.pop("seed", 0), "int", file, "solver.seed")
    scp = _scp_settings(table.pop("scp", {}), file)
    values = {
        key: typed_value(v, solver_kind(key), file, f"solver.{key}") for key, v in table.items()
    }
    try:
        settings = MBDSettings(**values)
    except InputError as exc:
        raise SceneError(f"{file}: [solver] {exc}") from None
    return {"solver": settings, "scp": scp, "seed": seed}


def _arm_spec(raw: dict[str, Any], section: str, file: Path, base: Path) -> ArmSpec:
    """One arm's table: its keys checked, its URDF and package folders resolved."""
    table = raw[section]
    check_known(table, tuple(ARM_KEYS), file, section)
    for key in ARM_REQUIRED:
        if key not in table:
            raise SceneError(f"{file}: [{section}] missing key {key!r}")
    values = {
        k: typed_value(table[k], kind, file, f"{section}.{k}")
        for k, kind in ARM_KEYS.items()
        if k in table
    }
    try:
        values["urdf"], shipped = resolve_urdf(values["urdf"], base)
    except InputError as exc:
        raise exc.prefixed(f"{file}: [{section}] urdf: ") from exc
    mine = tuple((base / d).resolve() for d in values.get("package_dirs", ()))
    for d in mine:
        if not d.is_dir():
            raise SceneError(f"{file}: {section}.package_dirs: {str(d)!r} is not a folder")
    values["package_dirs"] = (*shipped, *(str(d) for d in mine))
    return ArmSpec(**values)


def _collision_settings(table: Any, file: Path) -> CollisionSettings:
    """The ``[collision]`` table: typed, shapes checked, mesh files resolved."""
    if not isinstance(table, dict):
        raise SceneError(f"{file}: [collision] must be a table")
    check_known(table, tuple(COLLISION_TYPES), file, "collision")
    values: dict[str, Any] = {}
    for key in ("clearance", "geometry", "self_collision"):
        if key in table:
            values[key] = typed_value(table[key], COLLISION_TYPES[key], file, f"collision.{key}")
    allowed = table.get("allowed", [])
    if not isinstance(allowed, list) or not all(
        isinstance(p, list) and len(p) == 2 and all(isinstance(n, str) and n for n in p)
        for p in allowed
    ):
        raise SceneError(
            f"{file}: collision.allowed must be a list of [body, body] name pairs, got {allowed!r}"
        )
    values["allowed"] = tuple((a, b) for a, b in allowed)
    values["part"] = tuple(
        shape for _, shape in _shapes(table.get("part", []), file, "collision.part", named=False)
    )
    values["obstacles"] = tuple(_shapes(table.get("obstacle", []), file, "collision.obstacle"))
    try:
        return CollisionSettings(**values)
    except InputError as exc:
        raise SceneError(f"{file}: [collision] {exc}") from None


def _shapes(entries: Any, file: Path, key: str, named: bool = True) -> list[tuple[str, Shape]]:
    """``[[collision.part]]`` / ``[[collision.obstacle]]`` entries as ``(name, Shape)``."""
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise SceneError(f"{file}: {key} must be an array of tables ([[{key}]])")
    out = []
    for k, entry in enumerate(entries):
        where = f"{key}[{k}]"
        keys = (*SHAPE_TYPES, "name") if named else tuple(SHAPE_TYPES)
        check_known(entry, keys, file, where)
        if "shape" not in entry:
            raise SceneError(f"{file}: {where} missing key 'shape' (one of {', '.join(SHAPES)})")
        if named and "name" not in entry:
            raise SceneError(f"{file}: {where} missing key 'name'")
        values = {
            name: typed_value(entry[name], kind, file, f"{where}.{name}")
            for name, kind in SHAPE_TYPES.items()
            if name in entry
        }
        kind = values.pop("shape")
        if "file" in values:
            values["file"] = (file.parent / values["file"]).resolve()
        try:
            shape = Shape(kind, **values)
        except InputError as exc:
            raise SceneError(f"{file}: {where}: {exc}") from None
        name = typed_value(entry["name"], "str", file, f"{where}.name") if named else "part"
        out.append((name, shape))
    return out


def _scp_settings(table: Any, file: Path) -> SCPSettings:
    """The ``[solver.scp]`` table: every key of :class:`SCPSettings`, typed and validated."""
    if not isinstance(table, dict):
        raise SceneError(f"{file}: solver.scp must be a table, got {table!r}")
    for key in table:
        if key in SCP_REMOVED:
            raise SceneError(f"{file}: [solver.scp] {key} was removed: {SCP_REMOVED[key]}")
    check_known(table, tuple(SCP_TYPES), file, "solver.scp")
    values: dict[str, Any] = {}
    for key, value in table.items():
        kind = SCP_TYPES[key]
        if kind == "table":
            if not isinstance(value, dict):
                raise SceneError(f"{file}: solver.scp.{key} must be a table, got {value!r}")
            values[key] = dict(value)
        else:
            values[key] = typed_value(value, kind, file, f"solver.scp.{key}")
    try:
        return SCPSettings(**values)
    except InputError as exc:
        raise SceneError(f"{file}: [solver.scp] {exc}") from None
