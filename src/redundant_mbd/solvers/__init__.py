"""The methods users run to solve the upper-level problem (:mod:`.mbd`, :mod:`.scp`, the
pipelines), the result type they all return (:class:`.Solution`), every method as data
(:mod:`.methods`) and the call that runs one by name (:mod:`.registry`; the comparisons
themselves live in :mod:`redundant_mbd.baselines`). The names are imported on first use."""

from typing import TYPE_CHECKING

from .._lazy import lazy_exports

_EXPORTS = {
    "CONIC_SOLVERS": ".scp",
    "DEFAULT_METHOD": ".methods",
    "METHODS": ".methods",
    "METHOD_TABLE": ".methods",
    "MBDSettings": ".mbd",
    "MethodSpec": ".methods",
    "PipelineSettings": ".pipeline",
    "SCPSettings": ".scp",
    "Solution": ".solution",
    "penalty_cost": ".mbd",
    "solve": ".registry",
    "solve_mbd": ".mbd",
    "solve_mbd_batch": ".mbd",
    "solve_mbd_scp": ".pipeline",
    "solve_scp": ".scp",
    "solve_scp_batch": ".scp",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

if TYPE_CHECKING:
    from .mbd import MBDSettings, penalty_cost, solve_mbd, solve_mbd_batch
    from .methods import DEFAULT_METHOD, METHOD_TABLE, METHODS, MethodSpec
    from .pipeline import PipelineSettings, solve_mbd_scp
    from .registry import solve
    from .scp import CONIC_SOLVERS, SCPSettings, solve_scp, solve_scp_batch
    from .solution import Solution

__all__ = [
    "CONIC_SOLVERS",
    "DEFAULT_METHOD",
    "METHODS",
    "METHOD_TABLE",
    "MBDSettings",
    "MethodSpec",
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
