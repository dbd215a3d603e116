"""Baseline solvers of the upper-level problem, for comparison with MBD (same problem object,
same starts, same re-verification), and :func:`solve` to run any method by name.

``ipopt`` and ``cmaes`` need the ``baselines`` extra (CasADi, cma); they are imported on use.
"""

from .bilevel import BilevelSettings, solve_bilevel
from .cmaes import CMAESSettings, solve_cmaes
from .ipopt import IpoptNLP, IpoptSettings, solve_ipopt
from .methods import METHODS, solve
from .polish import POLISH, POLISH_BILEVEL, solve_mbd_polish

__all__ = [
    "METHODS",
    "POLISH",
    "POLISH_BILEVEL",
    "BilevelSettings",
    "CMAESSettings",
    "IpoptNLP",
    "IpoptSettings",
    "solve",
    "solve_bilevel",
    "solve_cmaes",
    "solve_ipopt",
    "solve_mbd_polish",
]
