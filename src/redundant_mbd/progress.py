"""Where each start of a batch stands while it runs: a board in shared memory that the starts
write after every iteration (in this process, a thread or a forked worker) and that the caller
reads (:func:`redundant_mbd.workers.map_parallel`'s ``poll``), for a progress line on a terminal;
and :func:`in_turn` for the methods that solve their starts one after the other."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from multiprocessing.sharedctypes import RawArray
from typing import Any

import numpy as np

#: The board's columns, one row per start.
FIELDS = ("iteration", "duration", "max_error", "violation", "feasible", "done")
#: How often the caller is shown the board while the starts run in this process, s.
EVERY = 0.5


@dataclass(frozen=True)
class StartProgress:
    """One start's state: its iterations so far, the iterate's t_f (s), error (m) and violation
    (its excess over the stage's levels, in units of the tolerances), whether it is past the
    feasibility phase (its iterate meets the tolerances), whether it is done."""

    start: int
    iteration: int
    duration: float
    max_error: float
    violation: float
    feasible: bool
    done: bool


Show = Callable[[list[StartProgress], float], None]


class Board:
    """The states of ``n`` starts. Created before the workers fork (they share its memory); a row
    is written by its start only, so no lock is needed beyond the float stores."""

    def __init__(self, n: int, show: Show) -> None:
        self._memory: Any = RawArray("d", n * len(FIELDS))
        self.rows = np.frombuffer(self._memory, dtype=float).reshape(n, len(FIELDS))
        self.rows[:] = 0.0
        self.show = show
        self.began = time.perf_counter()
        self._owner = (os.getpid(), threading.main_thread().ident)
        self._shown = 0.0

    def update(self, start: int, iteration: int, entry: dict[str, float]) -> None:
        """Start ``start`` finished iteration ``iteration`` with history entry ``entry``."""
        self.rows[start, :5] = (
            iteration + 1,
            entry["duration"],
            entry["max_error"],
            entry.get("violation", 0.0),
            float(not entry.get("feasibility", 0.0)),  # past the feasibility phase
        )
        self._show_here()

    def finish(self, start: int) -> None:
        self.rows[start, 5] = 1.0
        self._show_here()

    def poll(self) -> None:
        """Show the board (the caller's loop while workers run)."""
        self.show(self.states(), time.perf_counter() - self.began)

    def states(self) -> list[StartProgress]:
        return [
            StartProgress(k, int(r[0]), r[1], r[2], r[3], bool(r[4]), bool(r[5]))
            for k, r in enumerate(self.rows.copy())
        ]

    def _show_here(self) -> None:
        """Starts run in this process's main thread (one worker): show from here, at most every
        :data:`EVERY` seconds; a worker thread or process leaves it to :meth:`poll`."""
        if (os.getpid(), threading.get_ident()) != self._owner:
            return
        now = time.perf_counter()
        if now - self._shown >= EVERY:
            self._shown = now
            self.poll()


def in_turn(
    items: Sequence[Any], solve_one: Callable[[int, Any], Any], show: Show | None
) -> list[Any]:
    """``[solve_one(k, item) for each item]``, one after the other; ``show``, where given, sees
    how many are done (before the first and after each), each done one with its answer's t_f,
    error, feasibility and iteration count (its ``history``'s length)."""
    nan = float("nan")
    states = [StartProgress(k, 0, nan, nan, nan, False, False) for k in range(len(items))]
    began = time.perf_counter()
    if show is not None:
        show(list(states), 0.0)
    results = []
    for k, item in enumerate(items):
        result = solve_one(k, item)
        results.append(result)
        iterations = len((result.history or {}).get("duration", ()))
        states[k] = StartProgress(
            k, iterations, result.duration, result.max_error, 0.0, result.feasible, True
        )
        if show is not None:
            show(list(states), time.perf_counter() - began)
    return results
