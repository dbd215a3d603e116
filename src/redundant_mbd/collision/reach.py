"""How far a step in the joints can move two bodies relative to each other (:func:`pair_reach`):
a Lipschitz bound of every checked pair's distance in the joints, so that a distance known at one
configuration bounds it at a nearby one without computing it (the ``prior`` of
:meth:`~redundant_mbd.collision.CollisionModel.profile`).

A revolute joint turned by ``dq`` moves a point at distance ``r`` from its axis by at most
``r |dq|`` (the arc). ``r`` is at most the point's distance from the joint's origin, which on a
serial arm is at most the lengths of the links between them plus the body's own extent from the
joint it moves with: a bound that holds at every configuration. Moving the joints one at a time,
the displacements add. A pair's distance changes by at most the largest displacement of either
body (a distance is 1-Lipschitz under rigid motions), so ``|d(q') - d(q)| <= reach @ |q' - q|``.
Bodies on different arms, or one in the world, add their own bounds. Two bodies on one arm move
apart only by the joints between them: the joints before both move them together and leave
their distance as it is. A prismatic joint changes the length of the links after it, so a body
that one moves gets no bound (inf).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .settings import Body


def body_reach(body: Body, model: Any, prismatic: np.ndarray) -> np.ndarray:
    """Per joint of the body's arm (n_arm,): an upper bound of the distance of any point of the
    body from that joint's axis, m (0 for the joints after it, inf where a prismatic joint
    moves it). ``model`` is the arm's Pinocchio model, ``prismatic`` its joints' flags."""
    n = len(prismatic)
    out = np.zeros(n)
    joint = body.joint  # Pinocchio's index: chain joint k is joint k + 1; 0 is the base
    if joint == 0:
        return out
    if np.asarray(prismatic[:joint], dtype=bool).any():
        out[:joint] = np.inf
        return out
    local = body.local
    centres = body.spheres[:, :3] @ local.rotation.T + local.translation
    extent = float((np.linalg.norm(centres, axis=1) + body.spheres[:, 3]).max())
    links = [float(np.linalg.norm(model.jointPlacements[m].translation)) for m in range(n + 1)]
    for k in range(joint):  # chain joint k: Pinocchio joint k + 1; its links up to the body's
        out[k] = sum(links[k + 2 : joint + 1]) + extent
    return out


def pair_reach(
    bodies: Sequence[Body],
    pairs: np.ndarray,
    arms: Mapping[str, tuple[slice, Any, np.ndarray]],
    n_joints: int,
) -> np.ndarray:
    """The Lipschitz bounds of every checked pair's distance in the dual arm's joints, (P,
    n_joints), m/rad (m/m for a prismatic joint; inf: no bound). ``arms`` maps ``"tool"`` and
    ``"workpiece"`` to the arm's slice of the joints, its Pinocchio model and its joints'
    prismatic flags."""

    reach: dict[int, np.ndarray] = {}
    for index, body in enumerate(bodies):
        owner = body.arm
        if owner is not None:
            _, model, prismatic = arms[owner]
            reach[index] = body_reach(body, model, prismatic)
    out = np.zeros((len(pairs), n_joints))
    for p, (i, j) in enumerate(pairs):
        arm_i, arm_j = bodies[i].arm, bodies[j].arm
        if arm_i is not None and arm_i == arm_j:
            near, far = sorted((int(i), int(j)), key=lambda x: bodies[x].joint)
            # Chain joints near.joint .. far.joint - 1: Pinocchio's joints after the near
            # body's, up to the far body's.
            first, last = bodies[near].joint, bodies[far].joint
            sl = arms[arm_i][0]
            out[p, sl.start + first : sl.start + last] = reach[far][first:last]
            continue
        for body_index, arm in ((int(i), arm_i), (int(j), arm_j)):
            if arm is not None:
                out[p, arms[arm][0]] += reach[body_index]
    return out
