"""The order of the strokes, and which variant of each (start of the scene, direction), that
minimise the cycle: run-up + every stroke + every transition + run-out (:func:`best_tour`).

The nodes are the variants; each belongs to one stroke, and a tour visits every stroke once
through one of its nodes. Costs are times: ``up[n]`` (from home into node ``n``), ``dur[n]`` (the
stroke sprayed), ``cost[n, m]`` (the transition), ``out[n]`` (from node ``n`` home).

- ``order = "fixed"``: the strokes in the given order, the best node of each by dynamic
  programming along the chain (exact).
- ``order = "free"`` with up to :data:`EXACT_LIMIT` strokes: Held-Karp dynamic programming over
  the subsets of strokes, ``O(2^G G V^2)`` for ``G`` strokes of ``V`` nodes each (exact).
- beyond: nearest-neighbour tour, then local search over stroke orders (move one stroke
  elsewhere, reverse a run of strokes), each order's nodes chosen by the exact chain DP, until no
  move improves (a heuristic; benchmarks/job.py measures its gap to the exact tour).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

#: Strokes up to which a free order is solved exactly.
EXACT_LIMIT = 12


@dataclass(frozen=True)
class Tour:
    """The nodes in the order sprayed, the cycle time (s) and how it was found."""

    nodes: tuple[int, ...]
    cycle: float
    exact: bool


def best_tour(
    group: np.ndarray,
    up: np.ndarray,
    dur: np.ndarray,
    out: np.ndarray,
    cost: np.ndarray,
    order: str = "free",
) -> Tour:
    """The best tour (see the module); ``group[n]`` is node ``n``'s stroke (0 .. G-1, each
    with at least one node). A tour of infinite cycle has some stroke that cannot be joined."""
    group = np.asarray(group, dtype=int)
    strokes = int(group.max()) + 1
    if order == "fixed":
        nodes, cycle = chain(list(range(strokes)), group, up, dur, out, cost)
        return Tour(nodes, cycle, True)
    if strokes <= EXACT_LIMIT:
        return exact_tour(group, up, dur, out, cost)
    return heuristic_tour(group, up, dur, out, cost)


def chain(
    sequence: list[int],
    group: np.ndarray,
    up: np.ndarray,
    dur: np.ndarray,
    out: np.ndarray,
    cost: np.ndarray,
) -> tuple[tuple[int, ...], float]:
    """The best node of each stroke for strokes sprayed in ``sequence``: ``(nodes, cycle)``."""
    members = [np.flatnonzero(group == g) for g in sequence]
    best = up[members[0]] + dur[members[0]]
    back = []
    for prev, cur in itertools.pairwise(members):
        total = best[:, None] + cost[np.ix_(prev, cur)]
        arg = np.argmin(total, axis=0)
        back.append(arg)
        best = total[arg, np.arange(len(cur))] + dur[cur]
    best = best + out[members[-1]]
    k = int(np.argmin(best))
    cycle = float(best[k])
    nodes = [int(members[-1][k])]
    for arg, prev in zip(reversed(back), reversed(members[:-1]), strict=True):
        k = int(arg[k])
        nodes.append(int(prev[k]))
    return tuple(reversed(nodes)), cycle


def exact_tour(
    group: np.ndarray, up: np.ndarray, dur: np.ndarray, out: np.ndarray, cost: np.ndarray
) -> Tour:
    """The best tour over every order (Held-Karp; :func:`best_tour`'s free order up to
    :data:`EXACT_LIMIT` strokes)."""
    strokes = int(group.max()) + 1
    n = len(group)
    bit = 1 << group
    full = (1 << strokes) - 1
    dp = np.full((full + 1, n), math.inf)
    parent = np.full((full + 1, n), -1, dtype=np.int64)
    dp[bit, np.arange(n)] = up + dur
    step = cost + dur[None, :]
    for mask in range(1, full + 1):
        row = dp[mask]
        live = np.flatnonzero(np.isfinite(row))
        if not len(live):
            continue
        outside = np.flatnonzero((bit & mask) == 0)
        if not len(outside):
            continue
        total = row[live, None] + step[np.ix_(live, outside)]
        arg = np.argmin(total, axis=0)
        value = total[arg, np.arange(len(outside))]
        target = mask | bit[outside]  # (target, node) pairs are distinct: no write collides
        better = value < dp[target, outside]
        dp[target[better], outside[better]] = value[better]
        parent[target[better], outside[better]] = live[arg][better]
    final = dp[full] + out
    k = int(np.argmin(final))
    if not math.isfinite(final[k]):
        return Tour(tuple(_any_order(group)), math.inf, True)
    nodes, mask = [k], full
    while parent[mask, k] >= 0:
        prev = int(parent[mask, k])
        mask ^= int(bit[k])
        nodes.append(prev)
        k = prev
    return Tour(tuple(reversed(nodes)), float(final[nodes[0]]), True)


def _any_order(group: np.ndarray) -> list[int]:
    return [int(np.flatnonzero(group == g)[0]) for g in range(int(group.max()) + 1)]


def heuristic_tour(
    group: np.ndarray, up: np.ndarray, dur: np.ndarray, out: np.ndarray, cost: np.ndarray
) -> Tour:
    """A good tour (nearest neighbour, then local search; :func:`best_tour`'s free order
    beyond :data:`EXACT_LIMIT` strokes)."""
    strokes = int(group.max()) + 1
    # Stroke-to-stroke distance: the cheapest transition between any of their nodes.
    between = np.full((strokes, strokes), math.inf)
    for a in range(strokes):
        for b in range(strokes):
            if a != b:
                between[a, b] = cost[np.ix_(group == a, group == b)].min()
    first = int(np.argmin([up[group == g].min() for g in range(strokes)]))
    sequence, left = [first], set(range(strokes)) - {first}
    while left:
        nxt = min(left, key=lambda g: between[sequence[-1], g])
        sequence.append(nxt)
        left.remove(nxt)
    nodes, cycle = chain(sequence, group, up, dur, out, cost)
    improved = True
    while improved:
        improved = False
        for i in range(strokes):
            for j in range(strokes):
                if i == j:
                    continue
                moved = sequence[:i] + sequence[i + 1 :]
                moved.insert(j, sequence[i])
                flipped = (
                    sequence[: min(i, j)]
                    + sequence[min(i, j) : max(i, j) + 1][::-1]
                    + (sequence[max(i, j) + 1 :])
                )
                for candidate in (moved, flipped):
                    c_nodes, c_cycle = chain(candidate, group, up, dur, out, cost)
                    if c_cycle < cycle - 1e-12:
                        sequence, nodes, cycle, improved = candidate, c_nodes, c_cycle, True
    return Tour(nodes, cycle, False)
