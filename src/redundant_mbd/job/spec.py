"""A job file read and checked (:func:`load_job`): the scene, its strokes, the problem options
every stroke is planned with, and how the strokes become one program (order, directions, TCP
speed, transitions). docs/job.md has the format."""

from __future__ import annotations

import copy
import glob
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..exceptions import InputError, RedundantMBDError
from ..files import read_toml
from ..path import CartesianPath
from ..scene_keys import check_scene_value

#: Top-level keys of a job file.
_TOP_KEYS = (
    "scene",
    "strokes",
    "problem",
    "solver",
    "initial_guess",
    "order",
    "direction",
    "tcp_speed",
    "transitions",
    "rate",
)
ORDERS = ("fixed", "free")
DIRECTIONS = ("fixed", "free")
TRANSITIONS = ("flying", "stop")
#: ``tcp_speed`` words (else a number, m/s).
SPEEDS = ("max", "uniform")
#: Program sample rate, Hz, without ``rate``.
DEFAULT_RATE = 250.0
#: The strokes' ``[problem] objective`` where neither the job nor its scene gives one.
JOB_STROKE_OBJECTIVE = "t_f"
#: The strokes' ``[solver.scp] leash`` (rad, or m) where neither the job nor its scene gives one:
#: each stroke's plan stays this near its start, so that the strokes, started alike, stay near
#: each other and the motions between them short (benchmarks/job.py compares others).
JOB_STROKE_LEASH = 0.3


class JobError(InputError):
    """A job file is missing, malformed, or names strokes that cannot be one program."""


@dataclass(frozen=True)
class Stroke:
    """One stroke of a job: its path file and what the job knows of it.

    Attributes:
        index: Its place in the job file's list (raster order), from 0.
        file: The path file (CSV in the workpiece TCP frame).
        length: The polyline's length, m.
        spacing_spread: ``max / min - 1`` of its point spacings: the tool's speed along the
            stroke varies by this share (0 for the raster's evenly spaced strokes).
    """

    index: int
    file: Path
    length: float
    spacing_spread: float

    @property
    def name(self) -> str:
        return self.file.name


@dataclass(frozen=True)
class JobSpec:
    """A parsed job file.

    Attributes:
        file: The job file.
        scene_file: The scene (arms, ``[problem]``, ``[collision]``, homes).
        scene: The scene's TOML with the job's ``[problem]`` and ``[solver]`` applied.
        strokes: The strokes, in the file's order.
        order, direction: ``fixed`` or ``free``.
        tcp_speed: ``"max"``, ``"uniform"`` or a speed in m/s.
        transitions: ``flying`` or ``stop``.
        rate: Sample rate of ``program.csv`` and the YAML, Hz.
    """

    file: Path
    scene_file: Path
    scene: dict[str, Any]
    strokes: tuple[Stroke, ...]
    order: str = "free"
    direction: str = "free"
    tcp_speed: str | float = "max"
    transitions: str = "flying"
    rate: float = DEFAULT_RATE

    def with_options(self, **options: Any) -> JobSpec:
        """The same job with other order/direction/speed/transition options (checked)."""
        raw = {k: getattr(self, k) for k in ("order", "direction", "tcp_speed", "transitions")}
        raw.update(options)
        checked = _options(raw, self.file)
        return JobSpec(
            self.file, self.scene_file, self.scene, self.strokes, rate=self.rate, **checked
        )


def load_job(file: str | Path) -> JobSpec:
    """Parse and check a job file.

    Raises:
        JobError: Unreadable file or TOML, an unknown key or option value, a scene that is
            itself invalid, a ``[problem]``/``[solver]`` key that is not a scene key or of the
            wrong type, no strokes, a stroke file missing, empty or unreadable, two strokes with
            the same points; one line naming the file, the key or the stroke.
    """
    file = Path(file)
    raw = read_toml(file, "job", JobError)
    for key in raw:
        if key not in _TOP_KEYS:
            raise JobError(f"{file}: unknown key {key!r}; valid keys: {', '.join(_TOP_KEYS)}")
    scene_file, scene = _scene(raw, file)
    strokes = _strokes(raw.get("strokes"), file)
    rate = raw.get("rate", DEFAULT_RATE)
    if (
        isinstance(rate, bool)
        or not isinstance(rate, int | float)
        or not (math.isfinite(rate) and rate > 0)
    ):
        raise JobError(f"{file}: rate must be a number > 0 (Hz), got {rate!r}")
    options = _options(raw, file)
    return JobSpec(file, scene_file, scene, strokes, rate=float(rate), **options)


def _options(raw: dict[str, Any], file: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, choices, default in (
        ("order", ORDERS, "free"),
        ("direction", DIRECTIONS, "free"),
        ("transitions", TRANSITIONS, "flying"),
    ):
        value = raw.get(key, default)
        if value not in choices:
            raise JobError(f"{file}: {key} must be one of {', '.join(choices)}, got {value!r}")
        out[key] = value
    speed = raw.get("tcp_speed", "max")
    if isinstance(speed, str):
        if speed not in SPEEDS:
            raise JobError(
                f"{file}: tcp_speed must be max, uniform or a speed in m/s, got {speed!r}"
            )
    elif (
        isinstance(speed, bool)
        or not isinstance(speed, int | float)
        or not (math.isfinite(speed) and speed > 0)
    ):
        raise JobError(f"{file}: tcp_speed must be max, uniform or a speed > 0 m/s, got {speed!r}")
    else:
        speed = float(speed)
    out["tcp_speed"] = speed
    return out


def _scene(raw: dict[str, Any], file: Path) -> tuple[Path, dict[str, Any]]:
    """The scene file and its TOML with the job's ``[problem]``, ``[solver]`` and
    ``[initial_guess]`` keys set, checked as a scene."""
    from ..scene import Scene

    name = raw.get("scene")
    if not isinstance(name, str) or not name:
        raise JobError(f"{file}: 'scene' must name the scene file (a non-empty string)")
    scene_file = (file.parent / name).resolve()
    try:
        scene = tomllib.loads(scene_file.read_text())
    except FileNotFoundError:
        raise JobError(f"{file}: scene {name!r}: file not found ({scene_file})") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise JobError(f"{file}: scene {name!r}: {exc}") from None
    for table in ("problem", "solver", "initial_guess"):
        given = raw.get(table, {})
        if not isinstance(given, dict):
            raise JobError(f"{file}: [{table}] must be a table")
        for key, value in _leaves(given, table):
            try:
                check_scene_value(key, value, file)
            except InputError as exc:
                raise JobError(str(exc)) from None
            *parents, leaf = key.split(".")
            target = scene
            for part in parents:
                target = target.setdefault(part, {})
            target[leaf] = copy.deepcopy(value)
    # A stroke's cycle objective would weigh a run-up from home that a job does not make (it
    # joins the strokes): its strokes minimise t_f unless the job or its scene says otherwise
    # (benchmarks/job.py measures both).
    problem = scene.setdefault("problem", {})
    if isinstance(problem, dict):
        problem.setdefault("objective", JOB_STROKE_OBJECTIVE)
    # A stroke's plan free to travel radians from its start makes motions between strokes that
    # are long or pass through the part (docs/job.md#strokes-near-each-other).
    solver = scene.setdefault("solver", {})
    scp = solver.setdefault("scp", {}) if isinstance(solver, dict) else None
    if isinstance(scp, dict):
        scp.setdefault("leash", JOB_STROKE_LEASH)
    try:
        Scene.from_dict(copy.deepcopy(scene), scene_file)
    except RedundantMBDError as exc:
        raise JobError(f"{file}: scene {name!r}: {exc}") from None
    return scene_file, scene


def _leaves(table: dict[str, Any], prefix: str) -> list[tuple[str, Any]]:
    out = []
    for key, value in table.items():
        path = f"{prefix}.{key}"
        if isinstance(value, dict) and path == "solver.scp":
            out += _leaves(value, path)
        else:
            out.append((path, value))
    return out


def _strokes(table: Any, file: Path) -> tuple[Stroke, ...]:
    """``[strokes]``: ``files = [globs]`` or ``raster = "raster.json"``; each file read as a
    path, no two with the same points."""
    if (
        not isinstance(table, dict)
        or len(table) != 1
        or next(iter(table))
        not in (
            "files",
            "raster",
        )
    ):
        raise JobError(
            f'{file}: [strokes] takes one key: files = ["glob", ...] or raster = "raster.json"'
        )
    if "raster" in table:
        files = _raster_files(table["raster"], file)
    else:
        patterns = table["files"]
        if (
            not isinstance(patterns, list)
            or not patterns
            or not all(isinstance(p, str) and p for p in patterns)
        ):
            raise JobError(f"{file}: strokes.files must be a non-empty list of file globs")
        files = []
        for pattern in patterns:
            found = sorted(glob.glob(str(file.parent / pattern)))
            if not found and not glob.has_magic(pattern):
                found = [str(file.parent / pattern)]  # a plain name: read below, "not found"
            if not found:
                raise JobError(f"{file}: strokes.files: {pattern!r} matches no file")
            files += [Path(f).resolve() for f in found if Path(f).resolve() not in files]
    strokes: list[Stroke] = []
    seen: dict[str, int] = {}
    for k, path_file in enumerate(files):
        try:
            path = CartesianPath.from_csv(path_file)
        except InputError as exc:
            raise JobError(f"{file}: stroke {k} ({path_file.name}): {exc}") from None
        key = hashlib.sha256(path.points.tobytes()).hexdigest()
        if key in seen:
            raise JobError(
                f"{file}: strokes {seen[key]} ({files[seen[key]].name}) and {k} "
                f"({path_file.name}) have the same points: a stroke is listed twice"
            )
        seen[key] = k
        steps = [float(x) for x in _steps(path)]
        strokes.append(Stroke(k, path_file, path.length, max(steps) / min(steps) - 1.0))
    return tuple(strokes)


def _steps(path: CartesianPath) -> Any:
    import numpy as np

    return np.linalg.norm(np.diff(path.points, axis=0), axis=1)


def _raster_files(name: Any, file: Path) -> list[Path]:
    """The stroke files of a ``raster.json`` (``redundant-mbd raster``), in its order."""
    if not isinstance(name, str) or not name:
        raise JobError(f"{file}: strokes.raster must name a raster.json file")
    raster = (file.parent / name).resolve()
    try:
        doc = json.loads(raster.read_text())
        files = [raster.parent / s["file"] for s in doc["strokes"]]
    except FileNotFoundError:
        raise JobError(f"{file}: strokes.raster: {raster} not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise JobError(f"{file}: strokes.raster: {raster} is not a raster file ({exc})") from None
    if not files:
        raise JobError(f"{file}: strokes.raster: {raster} has no strokes")
    return [f.resolve() for f in files]
