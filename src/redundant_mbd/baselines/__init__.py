"""Baseline solvers of the upper-level problem, for comparison with MBD (same problem object,
same starts, same re-verification)."""

from .bilevel import BilevelSettings, solve_bilevel

__all__ = ["BilevelSettings", "solve_bilevel"]
