"""The methods users run to solve the upper-level problem, and the registry of every method by
name (the comparisons themselves live in :mod:`redundant_mbd.baselines`)."""

from .pipeline import PipelineSettings, solve_mbd_scp
from .registry import DEFAULT_METHOD, METHODS, solve
from .scp import CONIC_SOLVERS, SCPSettings, solve_scp, solve_scp_batch

__all__ = [
    "CONIC_SOLVERS",
    "DEFAULT_METHOD",
    "METHODS",
    "PipelineSettings",
    "SCPSettings",
    "solve",
    "solve_mbd_scp",
    "solve_scp",
    "solve_scp_batch",
]
