"""The methods users run to solve the upper-level problem (:mod:`.mbd`, :mod:`.scp`, the
pipelines), the result type they all return (:class:`.Solution`) and the registry of every
method by name (the comparisons themselves live in :mod:`redundant_mbd.baselines`)."""

from .mbd import MBDSettings, penalty_cost, solve_mbd, solve_mbd_batch
from .pipeline import PipelineSettings, solve_mbd_scp
from .registry import DEFAULT_METHOD, METHODS, solve
from .scp import CONIC_SOLVERS, SCPSettings, solve_scp, solve_scp_batch
from .solution import Solution

__all__ = [
    "CONIC_SOLVERS",
    "DEFAULT_METHOD",
    "METHODS",
    "MBDSettings",
    "PipelineSettings",
    "SCPSettings",
    "Solution",
    "penalty_cost",
    "solve",
    "solve_mbd",
    "solve_mbd_batch",
    "solve_mbd_scp",
    "solve_scp",
    "solve_scp_batch",
]
