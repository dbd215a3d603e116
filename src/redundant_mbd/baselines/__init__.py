"""Baseline solvers of the upper-level problem, for comparison with the library's methods (same
problem object, same starts, same re-verification); each is registered by name in
:data:`redundant_mbd.solvers.methods.METHOD_TABLE` (run one with :func:`redundant_mbd.solve`).

``ipopt`` and ``cmaes`` need the ``baselines`` extra (CasADi, cma); they are imported on use.
"""

from .bilevel import BilevelSettings, solve_bilevel
from .cmaes import CMAESSettings, solve_cmaes
from .ipopt import IpoptNLP, IpoptSettings, solve_ipopt
from .polish import POLISH, POLISH_BILEVEL, solve_mbd_polish

__all__ = [
    "POLISH",
    "POLISH_BILEVEL",
    "BilevelSettings",
    "CMAESSettings",
    "IpoptNLP",
    "IpoptSettings",
    "solve_bilevel",
    "solve_cmaes",
    "solve_ipopt",
    "solve_mbd_polish",
]
