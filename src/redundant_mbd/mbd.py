"""The MBD solver's former home: it lives in :mod:`redundant_mbd.solvers.mbd` and its result
type is :class:`~redundant_mbd.solvers.solution.Solution` (``MBDResult`` is its old name)."""

from .solvers.mbd import (
    FLOAT32_ANGLE_MARGIN,
    FLOAT32_MARGIN,
    MBDSettings,
    RngLike,
    sampling_map,
    solve_mbd,
    solve_mbd_batch,
)
from .solvers.solution import Solution
from .solvers.solution import Solution as MBDResult

__all__ = [
    "FLOAT32_ANGLE_MARGIN",
    "FLOAT32_MARGIN",
    "MBDResult",
    "MBDSettings",
    "RngLike",
    "Solution",
    "sampling_map",
    "solve_mbd",
    "solve_mbd_batch",
]
