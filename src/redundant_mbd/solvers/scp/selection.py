"""Which path points and rows a subproblem holds: masks along the path (n, N) or (N,)."""

from __future__ import annotations

import numpy as np


def local_min(values: np.ndarray) -> np.ndarray:
    """Where ``values`` (..., N) is a local minimum along its last axis (ends included)."""
    out = np.ones(values.shape, dtype=bool)
    out[..., 1:] &= values[..., 1:] <= values[..., :-1]
    out[..., :-1] &= values[..., :-1] <= values[..., 1:]
    return out


def peaks(values: np.ndarray, where: np.ndarray, candidates: np.ndarray) -> np.ndarray:
    """The rows of a kind that may join (n, N): its local minima along the path among the
    candidate points, or every point of a kind held at a few points only (the ends)."""
    if where is candidates:
        return local_min(values) & where
    return np.broadcast_to(where, values.shape)


def with_neighbours(mask: np.ndarray, index: np.ndarray, width: int) -> None:
    """Sets in ``mask`` (n, N), in place, the ``width`` neighbours on each side along ``index``
    (the subproblem points) of every point set there."""
    held = mask[:, index]
    out = held.copy()
    for k in range(1, width + 1):
        out[:, k:] |= held[:, :-k]
        out[:, :-k] |= held[:, k:]
    mask[:, index] = out
