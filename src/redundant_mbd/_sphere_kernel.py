"""Compiled (numba) covering-sphere bounds of every checked pair's distance, for many dual-arm
configurations.

Plain Python here; :meth:`redundant_mbd.collision.CollisionModel.pair_bounds` compiles it with
numba on first use (cached on disk where numba finds a writable place, else compiled once per
process). Per configuration: forward
kinematics of both serial chains (the arrays of :class:`~redundant_mbd.kinematics.SerialChain`),
every covering sphere and every body's bounding sphere in the world, and per checked pair the
smallest gap between a sphere of one body and a sphere of the other, or, for a pair whose
bounding spheres are far apart, their gap (a weaker lower bound).
:meth:`redundant_mbd.collision.CollisionModel.lower_bounds` is the NumPy reference.
"""

from __future__ import annotations

import numpy as np


def pair_bounds(
    q,
    f_rot,
    f_pos,
    f_start,
    prismatic,
    j_start,
    j_count,
    q_start,
    c_frame,
    c_centre,
    s_radius,
    b_radius,
    pair_a,
    pair_b,
    run_start,
    run_a,
    run_b,
    refine,
    out,
):
    """Per configuration and checked pair, a lower bound of the pair's distance into ``out``
    (M, P), m: the smallest sphere gap of the pair where its bounding spheres' gap is below
    ``refine``, else that gap (a weaker lower bound, for pairs far apart).

    Arrays (float64 or int64, C order): ``q`` (M, n_joints) dual-arm configurations; ``f_rot``
    (F, 3, 3), ``f_pos`` (F, 3) both chains' constant placements, arm ``a``'s ``F_k`` at
    ``f_start[a] + k``; ``prismatic`` (n_frames,) per chain joint, arm ``a``'s joint ``k`` at
    frame ``j_start[a] + k`` of ``j_count[a]``, its value ``q[q_start[a] + k]``; ``c_frame``,
    ``c_centre`` the frame (-1: fixed in the world) and the centre in it of every covering
    sphere (S, radii ``s_radius``) and then of every body's bounding sphere (B, radii
    ``b_radius``); ``pair_a``, ``pair_b`` the checked pairs' bodies, pair ``p``'s sphere pairs
    ``run_a[r], run_b[r]`` for ``r`` in ``run_start[p]:run_start[p + 1]``."""
    n_frames = prismatic.shape[0]
    rot = np.empty((n_frames, 3, 3))
    pos = np.empty((n_frames, 3))
    n_spheres = s_radius.shape[0]
    world = np.empty((c_frame.shape[0], 3))
    r = np.empty((3, 3))
    p = np.empty(3)
    for m in range(q.shape[0]):
        for a in range(2):
            f0 = f_start[a]
            for i in range(3):
                p[i] = f_pos[f0, i]
                for j in range(3):
                    r[i, j] = f_rot[f0, i, j]
            for k in range(j_count[a]):
                frame = j_start[a] + k
                x = q[m, q_start[a] + k]
                if prismatic[frame]:
                    for i in range(3):
                        p[i] += r[i, 2] * x
                else:
                    c, s = np.cos(x), np.sin(x)
                    for i in range(3):
                        r0, r1 = r[i, 0], r[i, 1]
                        r[i, 0] = r0 * c + r1 * s
                        r[i, 1] = r1 * c - r0 * s
                for i in range(3):
                    pos[frame, i] = p[i]
                    for j in range(3):
                        rot[frame, i, j] = r[i, j]
                # then the constant placement that follows joint k: (r, p) <- (r, p) F_{k+1}
                fk = f0 + k + 1
                for i in range(3):
                    p[i] += r[i, 0] * f_pos[fk, 0] + r[i, 1] * f_pos[fk, 1] + r[i, 2] * f_pos[fk, 2]
                for i in range(3):
                    r0, r1, r2 = r[i, 0], r[i, 1], r[i, 2]
                    for j in range(3):
                        r[i, j] = r0 * f_rot[fk, 0, j] + r1 * f_rot[fk, 1, j] + r2 * f_rot[fk, 2, j]
        for u in range(c_frame.shape[0]):  # every centre in the world
            frame = c_frame[u]
            for i in range(3):
                if frame < 0:
                    world[u, i] = c_centre[u, i]
                else:
                    world[u, i] = (
                        pos[frame, i]
                        + rot[frame, i, 0] * c_centre[u, 0]
                        + rot[frame, i, 1] * c_centre[u, 1]
                        + rot[frame, i, 2] * c_centre[u, 2]
                    )
        for pair in range(pair_a.shape[0]):
            ia, ib = pair_a[pair], pair_b[pair]
            dx = world[n_spheres + ia, 0] - world[n_spheres + ib, 0]
            dy = world[n_spheres + ia, 1] - world[n_spheres + ib, 1]
            dz = world[n_spheres + ia, 2] - world[n_spheres + ib, 2]
            best = np.sqrt(dx * dx + dy * dy + dz * dz) - b_radius[ia] - b_radius[ib]
            if best < refine:
                best = np.inf
                for run in range(run_start[pair], run_start[pair + 1]):
                    ua, ub = run_a[run], run_b[run]
                    dx = world[ua, 0] - world[ub, 0]
                    dy = world[ua, 1] - world[ub, 1]
                    dz = world[ua, 2] - world[ub, 2]
                    gap = np.sqrt(dx * dx + dy * dy + dz * dz) - s_radius[ua] - s_radius[ub]
                    if gap < best:
                        best = gap
            out[m, pair] = best
