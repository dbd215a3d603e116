"""Result files (JSON, schema ``redundant_mbd.result/1``): writing atomically, reading, checking.

A result holds everything needed to re-verify it independently: the joint order, the basis (with
the powers, so that ``q_j(s) = sum_k theta[j][k] * s**powers[k]``), ``theta`` and the scene it
belongs to. docs/result-file.md lists the keys.
"""

from __future__ import annotations

import json
import math
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .constants import RESULT_SCHEMA
from .exceptions import ResultError
from .files import write_text_atomic
from .problem import MinTimeProblem
from .solvers.solution import Solution

#: Keys every result file has.
REQUIRED_KEYS = (
    "schema",
    "scene",
    "joints",
    "basis",
    "theta",
    "theta0",
    "tool_angle",
    "t_f",
    "max_error",
    "tolerance",
    "feasible",
    "initial",
    "runtime_s",
    "seed",
    "settings",
)


def versions() -> dict[str, str]:
    """Versions of the library, Python and the numerical dependencies."""
    out = {"python": platform.python_version()}
    for dist in ("redundant_mbd", "pin", "numpy", "numba"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def result_to_dict(
    result: Solution,
    problem: MinTimeProblem,
    scene: str,
    tool_angle: float | None,
    seed: int | None,
    method: str = "mbd",
) -> dict[str, Any]:
    """The JSON document of a solve (plain Python types only)."""
    dual = problem.dual_arm
    return {
        "schema": RESULT_SCHEMA,
        "scene": scene,
        "method": method,
        "joints": [{"arm": j.arm, "name": j.name} for j in dual.joints],
        "basis": problem.basis.to_dict(),
        "theta": result.theta.tolist(),
        "theta0": result.theta0.tolist(),
        "tool_angle": None if tool_angle is None else float(tool_angle),
        "t_f": result.duration,
        "path_speed": 1.0 / result.duration if result.duration > 0 else None,
        "max_error": result.max_error,
        "tolerance": problem.tolerance,
        "feasible": result.feasible,
        "position_violation": result.verification.position_violation,
        "max_angle_error": result.verification.max_angle_error,
        "dense_max_error": result.verification.dense_max_error,
        "angle_tolerance": problem.angle_tolerance,
        **_clearance_keys(result),
        "rest_reachability": result.verification.rest_reachability,
        "max_jerk_ratio": result.verification.max_jerk_ratio,
        "objective": problem.objective,
        "tcp_speed": problem.tcp_speed,
        "min_t_f": result.verification.min_duration,
        # null where it is not finite (no motion to or from rest at the plan's own speed).
        "cycle_estimate": _finite_or_none(result.verification.cycle),
        "initial": {"t_f": result.initial_duration, "max_error": result.initial_max_error},
        "source": result.source,
        "runtime_s": result.runtime_s,
        "n_evaluations": result.n_evaluations,
        "n_invalid": result.n_invalid,
        "seed": seed,
        "settings": result.settings.to_dict(),
        "history": {
            k: [x if np.isfinite(x) else None for x in np.asarray(v, dtype=float).tolist()]
            for k, v in result.history.items()
        },
        "versions": versions(),
    }


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _clearance_keys(result: Solution) -> dict[str, Any]:
    """``clearance`` (required, m, or null), ``min_clearance`` (m; negative: penetration; null
    without checked pairs), ``clearance_pair``, ``clearance_s``."""
    ver = result.verification
    distance = ver.min_clearance
    return {
        "clearance": ver.clearance,
        "min_clearance": distance if distance is not None and np.isfinite(distance) else None,
        "clearance_pair": None if ver.clearance_pair is None else list(ver.clearance_pair),
        "clearance_s": ver.clearance_s,
    }


def write_json_atomic(doc: dict[str, Any], file: str | Path) -> Path:
    """Write ``doc`` as JSON to ``file`` atomically (see :func:`write_text_atomic`)."""
    return write_text_atomic(json.dumps(doc, indent=1, allow_nan=False) + "\n", file)


def read_result(file: str | Path) -> dict[str, Any]:
    """Read and check a result file.

    Raises:
        ResultError: Missing or unreadable file, invalid JSON, another schema, a missing key, or a
            ``theta`` that is not a rectangular array matching ``joints`` and ``basis``.
    """
    file = Path(file)
    try:
        doc = json.loads(file.read_text())
    except FileNotFoundError:
        raise ResultError(f"{file}: result file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultError(f"{file}: cannot read result file ({exc})") from exc
    except json.JSONDecodeError as exc:
        raise ResultError(f"{file}: invalid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise ResultError(f"{file}: a result file holds a JSON object")
    if doc.get("schema") != RESULT_SCHEMA:
        raise ResultError(f"{file}: schema is {doc.get('schema')!r}, expected {RESULT_SCHEMA!r}")
    for key in REQUIRED_KEYS:
        if key not in doc:
            raise ResultError(f"{file}: missing key {key!r}")
    n_joints = len(doc["joints"]) if isinstance(doc["joints"], list) else -1
    basis = doc["basis"] if isinstance(doc["basis"], dict) else {}
    n_coeffs = len(basis.get("powers", [])) if isinstance(basis.get("powers"), list) else -1
    for key in ("theta", "theta0"):
        try:
            arr = np.asarray(doc[key], dtype=float)
        except (TypeError, ValueError):
            raise ResultError(f"{file}: {key} is not a numeric array") from None
        if arr.shape != (n_joints, n_coeffs):
            raise ResultError(
                f"{file}: {key} has shape {arr.shape}, expected ({n_joints}, {n_coeffs}) from "
                "'joints' and 'basis.powers'"
            )
        if not np.all(np.isfinite(arr)):
            raise ResultError(f"{file}: {key} has non-finite values")
    return doc


def check_against_problem(doc: dict[str, Any], problem: MinTimeProblem, file: str | Path) -> None:
    """Raise :class:`ResultError` unless the result's joints and basis match ``problem``."""
    joints = [(j["arm"], j["name"]) for j in doc["joints"]]
    expected = [(j.arm, j.name) for j in problem.dual_arm.joints]
    if joints != expected:
        raise ResultError(f"{file}: joints {joints} do not match the scene's {expected}")
    expected_basis = problem.basis.to_dict()
    if doc["basis"].get("kind") != expected_basis["kind"] or doc["basis"].get(
        "powers"
    ) != expected_basis.get("powers"):
        raise ResultError(f"{file}: basis {doc['basis']} does not match the scene's")
