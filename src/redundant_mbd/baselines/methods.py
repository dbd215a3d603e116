"""The registry of every method by name lives in :mod:`redundant_mbd.solvers.registry`; this
module keeps the old import path (``from redundant_mbd.baselines.methods import solve``)."""

from ..solvers.registry import DEFAULT_METHOD, METHODS, solve

__all__ = ["DEFAULT_METHOD", "METHODS", "solve"]
