"""Shared fixtures: the shipped fan-blade scene and a small spatial test arm."""

from __future__ import annotations

import contextlib
import dataclasses
import ipaddress
import os
import re
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from redundant_mbd import Scene

ROOT = Path(__file__).resolve().parents[1]
FANBLADE = ROOT / "robots" / "fanblade.toml"
PLANAR_URDF = ROOT / "robots" / "planar_3r.urdf"

# Tolerances of comparisons between two float64 evaluations of one quantity by different code
# (NumPy against Pinocchio, CasADi or the compiled kernels). They follow from units and
# conditioning, never from the digits one CPU, BLAS build or thread count happens to produce
# (CONTRIBUTING.md, "Tolerances").

#: Forward kinematics at a given configuration: a chain of about 2 m reach composed of a few
#: rotations agrees to a few ulp of its reach (~1e-15 m); 1 pm leaves three orders of margin.
FK_ATOL = 1e-12  # m
#: Anything evaluated from monomial coefficients theta (joint positions, the tracking error, the
#: joint-limit excess): p(s) @ theta sums terms of alternating sign, and the degree-9 monomial basis
#: has condition number ~4e6 on the path points, so two evaluations of q may differ by about
#: kappa * eps ~ 1e-9 rad, 2e-9 m at a 2 m reach. 10 nm (10 nrad) covers that, and is five orders
#: below the 5 mm tolerance and two below the float32 kernels' 1 um.
THETA_ATOL = 1e-8  # m or rad
#: V(theta) and t_f: maxima of (squared) derivative ratios from the same coefficients, relative
#: error about 2 * kappa * eps ~ 2e-9; a wrong term changes V by far more than 1e-7.
THETA_RTOL = 1e-7
#: A result's numbers against a second run of the same float64 verification on the same theta:
#: equal up to the summation order a BLAS may pick (MKL without conditional reproducibility).
REVERIFY_RTOL = 1e-12

#: A spatial arm with unaligned revolute axes, a prismatic joint and rotated joint origins.
SPATIAL_URDF = """<?xml version="1.0"?>
<robot name="spatial_test">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/><link name="l4"/>
  <link name="tool"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3" rpy="0 0 0.4"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2.0" effort="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.1 0 0.2" rpy="1.5707963 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" velocity="1.5" effort="1"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0.4 0.05 0" rpy="0 0.3 0"/><axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="0.5" velocity="0.5" effort="1"/></joint>
  <joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/>
    <origin xyz="0.3 0 0.1" rpy="0.2 -0.5 0.1"/><axis xyz="0.3 -0.5 0.8"/>
    <limit lower="-3" upper="3" velocity="2.5" effort="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="l4"/><child link="tool"/>
    <origin xyz="0.05 0.02 0.15" rpy="0.1 0.2 0.3"/></joint>
</robot>
"""


#: The paper's objective. The fan-blade fixtures solve the paper's problem (minimum t_f: what the
#: closed forms, MBD and the comparison methods are checked on); the scenes' default objective,
#: the cycle, has its own tests (test_cycle.py, test_cli.py::test_the_shipped_scene_plans_for_the_cycle).
PAPER = "t_f"


@pytest.fixture(scope="session")
def scene() -> Scene:
    """The shipped fan-blade scene with the paper's objective."""
    return dataclasses.replace(Scene.load(FANBLADE), objective=PAPER)


@pytest.fixture(scope="session")
def problem(scene):
    return scene.problem


@pytest.fixture(scope="session")
def dual_arm(scene):
    return scene.dual_arm


@pytest.fixture(scope="session")
def guesses(scene):
    """Initial guesses of the first three tool angles of the scene."""
    return [scene.initial_guess(phi) for phi in scene.tool_angles[:3]]


@pytest.fixture(scope="session")
def spatial_urdf(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("urdf") / "spatial_test.urdf"
    path.write_text(SPATIAL_URDF)
    return path


def make_spatial_dual(urdf: Path):
    """Two copies of the spatial test arm with non-identity bases (TCPs "tool" and "l4")."""
    from redundant_mbd import Arm, DualArm

    tool = Arm.from_urdf(
        urdf, "tool", [5.0] * 4, base_xyz=(0.1, -0.2, 0.05), base_rpy=(0.1, -0.2, 0.7), name="tool"
    )
    work = Arm.from_urdf(
        urdf,
        "l4",
        [5.0] * 4,
        base_xyz=(1.2, 0.4, -0.1),
        base_rpy=(-0.3, 0.25, 2.0),
        name="workpiece",
    )
    return DualArm(tool, work)


def make_orientation_problem(spatial_urdf, axis="z", tol=0.1):
    """A reachable 3D path with the directions of the tool's z axis along a smooth trajectory."""
    from redundant_mbd import BernsteinBasis, CartesianPath, MinTimeProblem, MonomialBasis

    dual = make_spatial_dual(spatial_urdf)
    change = BernsteinBasis(9).change_to(MonomialBasis(9))
    rng = np.random.default_rng(3)
    mid = 0.5 * (dual.lower + dual.upper)
    theta = (mid[:, None] + np.cumsum(rng.normal(scale=0.1, size=(8, 10)), 1)) @ change.T
    s = np.linspace(0, 1, 40)
    q = (theta @ MonomialBasis(9).evaluate(s).T).T
    pts = dual.chain.relative_position(q)
    normals = np.array([dual.relative_placement(qi).rotation[:, 2] for qi in q])
    path = CartesianPath(pts, normals=normals)
    return MinTimeProblem(dual, path, 0.01, tool_axis=axis, angle_tolerance=tol), theta


def fanblade_copy(
    folder: Path,
    name: str = "scene.toml",
    replace: dict[str, str] | None = None,
    append: str = "",
    objective: str | None = PAPER,
) -> Path:
    """The fan-blade scene written to ``folder`` with absolute URDF and path files, its
    ``[problem] objective`` set (the paper's; None: left to the default), each ``replace`` key
    (which must occur) replaced by its value and ``append`` added at the end."""
    text = (
        FANBLADE.read_text()
        .replace('"planar_3r.urdf"', f'"{PLANAR_URDF}"')
        .replace(
            '"../paths/fanblade_leading_edge.csv"',
            f'"{ROOT / "paths" / "fanblade_leading_edge.csv"}"',
        )
    )
    for old, new in (replace or {}).items():
        assert old in text, old
        text = text.replace(old, new)
    if objective is not None and "objective = " not in text + append:
        text = text.replace("[problem]\n", f'[problem]\nobjective = "{objective}"\n', 1)
    file = folder / name
    file.write_text(text + append)
    return file


ALL_ANGLES = "tool_angles = [5.12, 0.00, 1.04, 0.56, 4.76, 1.22, 4.98, 6.01]"


#: A post in the plane of the fan-blade arms where the fastest plan without collision checking
#: swings the workpiece arm's first link through it, and theta0 of start 0 stays 0.3 m away.
#: The workpiece arm stands 0.2 m higher than the tool arm: the planar links are 8 cm thick boxes,
#: so arms in one plane would overlap wherever their links cross in the drawing.
POST_SCENE = """
[collision]
clearance = 0.02
geometry = "visual"

[[collision.obstacle]]
name = "post"
shape = "cylinder"
radius = 0.1
length = 0.5
xyz = [-0.45, 3.1, 0.1]
"""
RAISED = {"base_xyz = [0.0, 4.0, 0.0]": "base_xyz = [0.0, 4.0, 0.2]"}


@pytest.fixture(scope="session")
def post_scene(tmp_path_factory) -> Scene:
    folder = tmp_path_factory.mktemp("post")
    return Scene.load(fanblade_copy(folder, replace=RAISED, append=POST_SCENE))


def assert_reverified(result, problem) -> None:
    """``result`` (a ``Solution``) carries the float64 verification of its own ``theta``."""
    ver = problem.verify(result.theta)
    assert result.feasible == ver.feasible
    assert result.duration == pytest.approx(ver.duration, rel=REVERIFY_RTOL)
    assert result.max_error == pytest.approx(ver.max_error, rel=REVERIFY_RTOL, abs=1e-15)


def require(module: str, extra: str):
    """Import ``module`` or skip the test with the install command of the extra that has it."""
    return pytest.importorskip(module, reason=f"needs {module}: pip install '.[{extra}]'")


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@contextlib.contextmanager
def ctrl_c_reaches_children() -> Iterator[None]:
    """While children start, SIGINT is handled (not ignored) here, so that they find it at its
    default (exec resets a handled signal to its default, an ignored one stays ignored), as a
    terminal's Ctrl-C does: a test run started in the background (``nohup``, ``&`` without job
    control) ignores SIGINT, and its children would too."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def cli_process(*args: str) -> subprocess.Popen:
    """``redundant-mbd ARGS`` in a child process (text pipes), which a SIGINT reaches as a
    terminal's Ctrl-C would (:func:`ctrl_c_reaches_children`)."""
    with ctrl_c_reaches_children():
        return subprocess.Popen(
            [sys.executable, "-m", "redundant_mbd.cli", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )


# --- what processes listen on (Linux's /proc) ---------------------------------------------------

#: Whether this machine has the /proc tables the socket readers below use.
HAS_PROC_NET = Path("/proc/net/tcp").exists()


def _proc_address(hex_address: str) -> tuple[str, int]:
    """An address of /proc/net/tcp{,6}: little-endian 32-bit words of hex, and a hex port."""
    host, port = hex_address.split(":")
    raw = bytes.fromhex(host)
    words = b"".join(raw[k : k + 4][::-1] for k in range(0, len(raw), 4))
    return str(ipaddress.ip_address(words)), int(port, 16)


def listening_sockets(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket in LISTEN state that process ``pid`` holds (an empty
    list for a process that is gone or not ours to read)."""
    inodes = set()
    try:
        links = [os.readlink(fd) for fd in Path(f"/proc/{pid}/fd").iterdir() if fd.is_symlink()]
    except (FileNotFoundError, PermissionError, ProcessLookupError):
        return []
    for target in links:
        match = re.fullmatch(r"socket:\[(\d+)\]", target)
        if match:
            inodes.add(match.group(1))
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        if not Path(table).exists():
            continue
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: TCP_LISTEN
                found.append(_proc_address(fields[1]))
    return found


def reachable_from_network(address: str) -> bool:
    """Whether a socket bound to ``address`` (as /proc writes it) accepts other machines: not a
    loopback address, IPv4 mapped into IPv6 (``::ffff:127.0.0.1``) included."""
    parsed = ipaddress.ip_address(address)
    if isinstance(parsed, ipaddress.IPv6Address) and parsed.ipv4_mapped is not None:
        parsed = parsed.ipv4_mapped
    return not parsed.is_loopback


def alive(pid: int) -> bool:
    """Whether process ``pid`` runs (a zombie that its new parent has not reaped yet does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] != "Z"


def descendants(pid: int) -> list[int]:
    """Every process whose chain of parents reaches ``pid`` (children, grandchildren, ...)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
        except (FileNotFoundError, ProcessLookupError, IndexError, ValueError):
            continue
        children.setdefault(parent, []).append(int(entry.name))
    found, stack = [], [pid]
    while stack:
        for child in children.get(stack.pop(), []):
            found.append(child)
            stack.append(child)
    return found


def command_name(pid: int) -> str:
    """The first word of process ``pid``'s command line (a process title for Ray's workers)."""
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
    except (FileNotFoundError, ProcessLookupError):
        return ""
