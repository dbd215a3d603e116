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
