"""Command-line interface of redundant-mbd: solve, verify, collisions, replay, plot, export, program,
sweep, inspect (one module per command; :mod:`.parser` has every option, :mod:`.main` runs one).

The only package that prints. Exit codes (:mod:`.common`): 0 success (every solve met the
tolerance; a sweep: every job has a record of a run), 1 a solve ran but missed the tolerance
(results are still written; a sweep: some jobs failed, their reasons recorded), 2 invalid input
(one-line error, no traceback), 3 a worker process died (killed by the system: memory, a signal;
not the input's fault), 130 interrupted.
"""

from .main import main
from .parser import FAST_PRESET

__all__ = ["FAST_PRESET", "main"]
