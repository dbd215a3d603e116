"""The ``redundant-mbd`` command: parse, run the command's module (imported only then), turn the
library's errors into one line and an exit code."""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Sequence

from ..exceptions import RedundantMBDError, WorkerDied
from .common import EXIT_INPUT, EXIT_INTERRUPTED, EXIT_WORKER
from .parser import build_parser

#: Each command's module (its ``run(args) -> int``).
COMMANDS = {
    "solve": ".solve",
    "verify": ".verify",
    "replay": ".replay",
    "export": ".export",
    "plot": ".plot",
    "collisions": ".collisions",
    "program": ".program",
    "sweep": ".sweep",
    "job": ".job",
    "inspect": ".urdf_info",
    "raster": ".raster",
}


class _OneLine(logging.Formatter):
    """``redundant-mbd: warning: MESSAGE``, as the command's errors are written."""

    def format(self, record: logging.LogRecord) -> str:
        return f"redundant-mbd: {record.levelname.lower()}: {record.getMessage()}"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``redundant-mbd`` command."""
    args = build_parser().parse_args(argv)
    if args.verbose:
        logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    else:  # the library's warnings (a damaged kernel cache, geometry drawn as a box), one line each
        handler = logging.StreamHandler()
        handler.setFormatter(_OneLine())
        logging.basicConfig(level=logging.WARNING, handlers=[handler])
    try:
        command = importlib.import_module(COMMANDS[args.command], __package__)
        return int(command.run(args))
    except WorkerDied as exc:  # before RedundantMBDError: not the input's fault
        print(f"redundant-mbd: error: {exc}", file=sys.stderr)
        return EXIT_WORKER
    except RedundantMBDError as exc:
        print(f"redundant-mbd: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("redundant-mbd: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
