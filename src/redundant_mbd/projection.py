"""The Gauss-Newton projection of the tool arm onto the path constraint in NumPy
(:meth:`~redundant_mbd.problem.MinTimeProblem.project` without the compiled kernels, whose
generated code does the same per path point: :mod:`._kernelgen`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .problem import MinTimeProblem


def project_numpy(
    problem: MinTimeProblem, theta: np.ndarray, iterations: int, damping: float, stride: int
) -> np.ndarray:
    """:meth:`~redundant_mbd.problem.MinTimeProblem.project` of ``theta`` (..., n, d; a checked
    float copy, changed in place and returned)."""
    from .fast import projection_points  # (fast loads numba's machinery: on first use only)

    lead = theta.shape[:-2]
    tool = problem.dual_arm.tool_slice
    idx = projection_points(problem.n_points, stride, problem.n_coeffs)
    p0, n_sub = problem.p0[idx], len(idx)
    fit = problem.fit_matrix if n_sub == problem.n_points else np.linalg.pinv(p0, rcond=1e-14)
    m, n = problem.task_dim, problem.n_joints
    desired = problem.desired[idx].T.reshape(m, *([1] * len(lead)), n_sub)
    for _ in range(iterations):
        q = theta @ p0.T
        q_cm = np.ascontiguousarray(np.moveaxis(q, -2, 0).reshape(n, -1))
        rel, jac = problem.chain.relative_position_jacobian_cm(q_cm, tool_only=True)
        err = (desired - rel[:m].reshape(m, *lead, n_sub)).reshape(m, -1)
        jac = jac[:m]  # (m, n_tool, M)
        gram = np.einsum("anm,bnm->abm", jac, jac)
        gram[np.arange(m), np.arange(m)] += damping
        x = _solve_small_spd(gram, err)  # (m, M)
        dq = np.einsum("anm,am->nm", jac, x)  # (n_tool, M)
        dq = np.moveaxis(dq.reshape(-1, *lead, n_sub), 0, -2)
        theta[..., tool, :] += dq @ fit.T
    return theta


def _solve_small_spd(gram: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve ``gram[:, :, k] x[:, k] = rhs[:, k]`` for many small SPD systems (m = 2 or 3)."""
    m = gram.shape[0]
    if m == 2:
        a, b, d = gram[0, 0], gram[0, 1], gram[1, 1]
        det = a * d - b * b
        return np.stack([(d * rhs[0] - b * rhs[1]) / det, (a * rhs[1] - b * rhs[0]) / det])
    return np.linalg.solve(np.moveaxis(gram, -1, 0), rhs.T[..., None])[..., 0].T
