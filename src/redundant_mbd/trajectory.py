"""Time-parameterised joint trajectories from a result: sampling, limit checks and CSV export.

At constant path speed ``s_dot = 1 / t_f``, joint ``j`` is ``q_j(t) = p(t / t_f) theta_j`` with
``dq/dt = p'(s) theta_j / t_f`` and ``d2q/dt2 = p''(s) theta_j / t_f**2``.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .basis import MonomialBasis
from .dual_arm import JointRef
from .exceptions import InputError
from .files import write_text_atomic


@dataclass(frozen=True)
class Trajectory:
    """A joint trajectory ``q(t)``, ``t`` in [0, duration].

    Attributes:
        theta: Monomial coefficients, shape (n_joints, degree + 1).
        duration: ``t_f``, seconds (> 0).
        joints: Joint of each row of ``theta``.
    """

    theta: np.ndarray
    duration: float
    joints: tuple[JointRef, ...]

    def __post_init__(self) -> None:
        if not np.isfinite(self.duration) or self.duration <= 0:
            raise InputError(f"trajectory duration must be > 0 s, got {self.duration!r}")

    @property
    def basis(self) -> MonomialBasis:
        return MonomialBasis(self.theta.shape[1] - 1)

    @classmethod
    def from_result(cls, doc: dict) -> Trajectory:
        """From a result document (see :func:`redundant_mbd.results.read_result`)."""
        joints = tuple(JointRef(j["arm"], j["name"]) for j in doc["joints"])
        return cls(np.asarray(doc["theta"], dtype=float), float(doc["t_f"]), joints)

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities and accelerations at ``times`` (s), each (len(times), n_joints)."""
        s = np.clip(np.asarray(times, dtype=float) / self.duration, 0.0, 1.0)
        basis = self.basis
        q = basis.evaluate(s, 0) @ self.theta.T
        qd = basis.evaluate(s, 1) @ self.theta.T / self.duration
        qdd = basis.evaluate(s, 2) @ self.theta.T / self.duration**2
        return q, qd, qdd

    def times(self, rate: float) -> np.ndarray:
        """Sample times at ``rate`` Hz from 0 to ``duration`` (the end point included)."""
        if not np.isfinite(rate) or rate <= 0:
            raise InputError(f"rate must be > 0 Hz, got {rate!r}")
        n = int(np.floor(self.duration * rate + 1e-9)) + 1
        t = np.arange(n) / rate
        return t if np.isclose(t[-1], self.duration) else np.append(t, self.duration)


def limit_ratios(
    qd: np.ndarray, qdd: np.ndarray, velocity_limits: np.ndarray, acceleration_limits: np.ndarray
) -> tuple[float, float]:
    """Largest ``|qd| / velocity limit`` and ``|qdd| / acceleration limit`` over all samples."""
    return float(np.max(np.abs(qd) / velocity_limits)), float(
        np.max(np.abs(qdd) / acceleration_limits)
    )


def export_csv(
    trajectory: Trajectory,
    rate: float,
    file: str | Path,
    prismatic: np.ndarray | None = None,
) -> tuple[np.ndarray, ...]:
    """Write ``t, q..., qd..., qdd...`` at ``rate`` Hz to ``file`` (atomically).

    Columns are ``t [s]`` then ``<arm>/<joint>/q [rad]``, ``.../qd [rad/s]`` and
    ``.../qdd [rad/s^2]`` for every joint (``m``, ``m/s``, ``m/s^2`` for the joints flagged in
    ``prismatic``, shape (n_joints,)). Returns ``(t, q, qd, qdd)``.
    """
    t = trajectory.times(rate)
    q, qd, qdd = trajectory.sample(t)
    names = [f"{j.arm}/{j.name}" for j in trajectory.joints]
    linear = np.zeros(len(names), bool) if prismatic is None else np.asarray(prismatic, bool)
    units = {
        "q": ("rad", "m"),
        "qd": ("rad/s", "m/s"),
        "qdd": ("rad/s^2", "m/s^2"),
    }
    header = ["t [s]"] + [
        f"{n}/{k} [{units[k][int(lin)]}]"
        for k in ("q", "qd", "qdd")
        for n, lin in zip(names, linear, strict=True)
    ]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(header)
    for row in np.column_stack([t, q, qd, qdd]):
        writer.writerow([f"{v:.10g}" for v in row])
    write_text_atomic(buf.getvalue(), file)
    return t, q, qd, qdd
