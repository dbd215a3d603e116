"""The keys of a scene file and their TOML types (docs/scene-file.md), and the checks of a value's
type that name the file and the key: what :mod:`redundant_mbd.scene` reads and what a sweep's
``set`` may change."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path
from typing import Any

from .exceptions import SceneError
from .solvers.mbd import MBDSettings

ARM_KEYS = {
    "urdf": "str",
    "tcp_frame": "str",
    "base_xyz": "vec3",
    "base_rpy": "vec3",
    "acceleration_limits": "floats",
    "velocity_limits": "floats",
    "jerk_limits": "floats",
    "home": "floats",
    "position_lower": "floats",
    "position_upper": "floats",
    "locked_joints": "table_floats",
    "package_dirs": "strs",
}
ARM_REQUIRED = ("urdf", "tcp_frame", "acceleration_limits")
SECTIONS = (
    "tool_arm",
    "workpiece_arm",
    "path",
    "problem",
    "initial_guess",
    "solver",
    "collision",
)
#: Keys of the ``[collision]`` table and of its ``[[collision.part]]`` / ``[[collision.obstacle]]``
#: entries, with their TOML types.
COLLISION_TYPES = {
    "clearance": "float",
    "geometry": "str",
    "self_collision": "bool",
    "allowed": "pairs",
    "part": "shapes",
    "obstacle": "shapes",
}
SHAPE_TYPES = {
    "shape": "str",
    "size": "vec3",
    "radius": "float",
    "length": "float",
    "file": "str",
    "scale": "vec3",
    "xyz": "vec3",
    "rpy": "vec3",
    "decomposition": "str",
    "concavity": "float",
}
SOLVER_TYPES = {f.name: f.type for f in fields(MBDSettings)}
#: Keys of ``[problem]`` and ``[initial_guess]`` with their TOML types.
PROBLEM_TYPES = {
    "tolerance": "float",
    "basis": "str",
    "degree": "int",
    "tool_axis": "str",
    "angle_tolerance": "float",
    "reachable_from_rest": "bool",
    "jerk_limited": "bool",
    "rest_velocity_fraction": "float",
    "objective": "str",
    "tcp_speed": "float",
}
GUESS_TYPES = {
    "workpiece_tcp_xyz": "vec3",
    "workpiece_tcp_rpy": "vec3",
    "tool_angles": "floats",
    "tool_rpys": "vec3s",
    "ik_seed": "int",
    "alternatives": "bool",
}
#: Keys of the ``[solver.scp]`` table and their TOML types.
SCP_TYPES = {
    "iterations": "int",
    "trust_radius": "float",
    "min_trust_radius": "float",
    "max_trust_radius": "float",
    "accept_ratio": "float",
    "shrink": "float",
    "expand": "float",
    "penalty": "float",
    "feasibility_time_weight": "float",
    "min_improvement": "float",
    "margins": "floats",
    "screen": "float",
    "neighbours": "int",
    "generation_band": "float",
    "stride": "int",
    "proximal_weight": "float",
    "corrections": "int",
    "restorations": "int",
    "restoration_radius": "float",
    "generation_rounds": "int",
    "solver": "str",
    "solver_options": "table",
    "collision_first": "bool",
    "leash": "float",
}
#: ``[solver.scp]`` keys of earlier versions: what replaced them (a one-line error, not "unknown").
SCP_REMOVED = {
    "penalty_growth": "an infeasible start now runs a feasibility phase instead of raising the "
    "penalty (docs/solvers.md#infeasible-starts); remove the key",
    "max_penalty_increases": "an infeasible start now runs a feasibility phase instead of "
    "raising the penalty (docs/solvers.md#infeasible-starts); remove the key",
}


def solver_kind(key: str) -> str:
    if key == "seed":
        return "int"
    return {"int": "int", "float": "float", "bool": "bool"}.get(str(SOLVER_TYPES[key]), "str")


def key_tables() -> dict[str, dict[str, str]]:
    """Every scene key a value can be given to, by table, with its TOML type."""
    solver = {k: solver_kind(k) for k in (*SOLVER_TYPES, "seed")}
    return {
        "tool_arm": ARM_KEYS,
        "workpiece_arm": ARM_KEYS,
        "path": {"file": "str"},
        "problem": PROBLEM_TYPES,
        "initial_guess": GUESS_TYPES,
        "solver": solver,
        "solver.scp": SCP_TYPES,
        "collision": COLLISION_TYPES,
    }


def check_scene_value(key: str, value: Any, file: Path) -> None:
    """Check that ``key`` (a dotted scene key path such as ``workpiece_arm.base_xyz`` or
    ``solver.scp.stride``) names a scene key and that ``value`` has its TOML type; the rules of
    a value's range are the scene's own (checked when the scene is read).

    Raises:
        SceneError: An unknown table or key (the message lists the valid ones), or a value of
            the wrong type; the message names ``file`` and ``key``.
    """
    tables = key_tables()
    table, _, name = key.rpartition(".")
    if table not in tables:
        raise SceneError(
            f"{file}: {key!r} is not a scene key: tables are {sorted(tables)} (write table.key)"
        )
    if name not in tables[table]:
        raise SceneError(
            f"{file}: {key!r} is not a scene key; valid keys of [{table}]: {sorted(tables[table])}"
        )
    kind = tables[table][name]
    if kind in TYPED_KINDS:
        typed_value(value, kind, file, key)
    elif kind == "vec3s":
        if not isinstance(value, list) or not value:
            raise SceneError(f"{file}: {key} must be a list of [x, y, z], got {value!r}")
        for k, v in enumerate(value):
            typed_value(v, "vec3", file, f"{key}[{k}]")
    elif kind == "table" and not isinstance(value, dict):
        raise SceneError(f"{file}: {key} must be a table, got {value!r}")
    elif kind in ("pairs", "shapes") and not isinstance(value, list):
        raise SceneError(f"{file}: {key} must be a list, got {value!r}")


#: The kinds :func:`typed_value` checks.
TYPED_KINDS = ("str", "int", "bool", "float", "floats", "vec3", "table_floats", "strs")


def check_known(table: dict[str, Any], keys: tuple[str, ...], file: Path, section: str) -> None:
    for key in table:
        if key not in keys:
            where = f"[{section}] " if section else ""
            raise SceneError(f"{file}: {where}unknown key {key!r}; valid keys: {sorted(keys)}")


def typed_value(value: Any, kind: str, file: Path, key: str) -> Any:
    """Check a TOML value's type; numbers are returned as Python floats/ints, lists as tuples."""

    def fail(what: str) -> SceneError:
        return SceneError(f"{file}: {key} must be {what}, got {value!r}")

    def number(v: Any) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise fail("a finite number" if kind == "float" else "a list of finite numbers")
        return float(v)

    if kind == "str":
        if not isinstance(value, str) or not value:
            raise fail("a non-empty string")
        return value
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail("an integer")
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            raise fail("true or false")
        return value
    if kind == "float":
        return number(value)
    if kind == "table_floats":
        if not isinstance(value, dict) or not value:
            raise fail("a table of joint = value")
        return {str(k): number(v) for k, v in value.items()}
    if kind == "strs":
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            raise fail("a list of non-empty strings")
        return tuple(value)
    if kind in ("floats", "vec3"):
        if not isinstance(value, list) or not value:
            raise fail("a non-empty list of numbers")
        out = tuple(number(v) for v in value)
        if kind == "vec3" and len(out) != 3:
            raise fail("a list of 3 numbers")
        return out
    raise AssertionError(kind)
