"""Baseline solvers of the upper-level problem, for comparison with MBD (same problem object,
same starts, same re-verification)."""

from .bilevel import BilevelSettings, solve_bilevel
from .polish import POLISH, solve_mbd_polish

__all__ = ["POLISH", "BilevelSettings", "solve_bilevel", "solve_mbd_polish"]
