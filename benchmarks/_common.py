"""Shared helpers of the benchmark scripts: machine description, timing, test chains."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "robots" / "fanblade.toml"


def machine() -> str:
    """One line describing the machine and the versions."""
    import numba
    import pinocchio

    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, numba {numba.__version__} ({numba.get_num_threads()} "
        f"threads), numpy {np.__version__}, pin {pinocchio.__version__}, "
        f"Python {platform.python_version()}"
    )


def median_time(fn: Callable[[], object], repeat: int = 7, warmup: int = 1) -> float:
    """Median wall time of ``fn()`` in seconds."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def seven_dof_urdf(name: str) -> str:
    """A spatial 7-DoF arm (iiwa-like axes z, y, z, -y, z, y, z and offsets), for benchmarks."""
    axes = ["0 0 1", "0 1 0", "0 0 1", "0 -1 0", "0 0 1", "0 1 0", "0 0 1"]
    origins = [
        "0 0 0.1575",
        "0 0 0.2025",
        "0 0.2045 0",
        "0 0 0.2155",
        "0 0.1845 0",
        "0 0 0.2155",
        "0 0.081 0",
    ]
    rpys = [
        "0 0 0",
        "1.5708 0 3.1416",
        "1.5708 0 3.1416",
        "1.5708 0 0",
        "-1.5708 3.1416 0",
        "1.5708 0 0",
        "-1.5708 3.1416 0",
    ]
    links = "".join(f'<link name="l{k}"/>' for k in range(8)) + '<link name="tcp"/>'
    joints = "".join(
        f'<joint name="j{k + 1}" type="revolute"><parent link="l{k}"/><child link="l{k + 1}"/>'
        f'<origin xyz="{origins[k]}" rpy="{rpys[k]}"/><axis xyz="{axes[k]}"/>'
        f'<limit lower="-2.9" upper="2.9" velocity="1.5" effort="100"/></joint>'
        for k in range(7)
    )
    tcp = (
        '<joint name="tcp_joint" type="fixed"><parent link="l7"/><child link="tcp"/>'
        '<origin xyz="0 0 0.126" rpy="0 0 0"/></joint>'
    )
    return f'<?xml version="1.0"?><robot name="{name}">{links}{joints}{tcp}</robot>'


def _toml_value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        import json

        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise TypeError(f"no TOML form for {value!r}")


def toml_text(table: dict, path: str = "") -> str:
    """A TOML document of ``table`` (nested dicts become tables, lists of dicts arrays of
    tables): what the benchmarks write their scene variants with."""
    lines: list[str] = []
    nested = lambda v: isinstance(v, dict)  # noqa: E731
    array = lambda v: isinstance(v, list) and v and all(isinstance(x, dict) for x in v)  # noqa: E731
    scalars = [(k, v) for k, v in table.items() if not nested(v) and not array(v)]
    if path:
        lines.append(f"[{path}]")
    lines += [f"{k} = {_toml_value(v)}" for k, v in scalars]
    for key, value in table.items():
        name = f"{path}.{key}" if path else key
        if nested(value):
            lines += ["", toml_text(value, name).rstrip()]
        elif array(value):
            for item in value:
                lines += ["", f"[[{name}]]", *(f"{k} = {_toml_value(v)}" for k, v in item.items())]
    return "\n".join(lines).lstrip() + "\n"


def write_scene_variant(source: Path, out: Path, change) -> Path:
    """The scene ``source`` with ``change(table)`` applied (in place, on the parsed TOML), written
    to ``out`` with its URDF and path files relative to ``out``'s folder; returns ``out``."""
    import copy
    import os
    import tomllib

    table = tomllib.loads(source.read_text())
    table = copy.deepcopy(table)
    for arm in ("tool_arm", "workpiece_arm"):
        urdf = table[arm]["urdf"]
        if not urdf.startswith("example-robot-data:"):
            table[arm]["urdf"] = os.path.relpath((source.parent / urdf).resolve(), out.parent)
    table["path"]["file"] = os.path.relpath(
        (source.parent / table["path"]["file"]).resolve(), out.parent
    )
    change(table)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(
        f"# Written by benchmarks/ from {source.name}: do not edit.\n" + toml_text(table)
    )
    return out


#: The objective of the benchmarks of the paper's problem (a scene's own default is the cycle,
#: docs/program.md): their results files stay comparable with the paper and with each other.
PAPER_OBJECTIVE = "t_f"


def paper_scene(file: Path):  # -> redundant_mbd.Scene
    """The scene at ``file`` with the paper's objective, ``t_f``."""
    import dataclasses

    from redundant_mbd import Scene

    return dataclasses.replace(Scene.load(file), objective=PAPER_OBJECTIVE)
