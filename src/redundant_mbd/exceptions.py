"""Exceptions raised by redundant_mbd.

Every error the library raises on bad input derives from :class:`RedundantMBDError`, so that callers
(and the CLI) can catch one class. Messages are one line and name the file, key or value at fault.
"""

from __future__ import annotations


class RedundantMBDError(Exception):
    """Base class of all errors raised by redundant_mbd."""

    def prefixed(self, prefix: str) -> RedundantMBDError:
        """A copy of this error (same class and attributes) whose message starts with ``prefix``."""
        new = Exception.__new__(type(self))
        new.__dict__.update(self.__dict__)
        new.args = (f"{prefix}{self}",)
        return new


class InputError(RedundantMBDError, ValueError):
    """Invalid user input: a file, a key, a value or an argument."""


class URDFError(InputError):
    """A URDF file is missing, unreadable or not a usable serial arm."""


class FrameNotFound(InputError):
    """A frame name is not in the model; the message lists the frames that are."""

    def __init__(self, frame: str, frames: list[str], source: str) -> None:
        self.frame = frame
        self.frames = frames
        self.source = source
        super().__init__(f'{source}: frame "{frame}" not in model; frames: {frames}')


class LimitsError(InputError):
    """Joint limits are missing, of the wrong length, non-positive or not finite."""


class SceneError(InputError):
    """A scene file is missing, malformed or has an unknown key or a wrong type."""


class PathError(InputError):
    """A Cartesian path file is missing, malformed or unusable."""


class ResultError(InputError):
    """A result file is missing, malformed or does not match its scene."""


class SweepError(InputError):
    """A sweep file is missing, malformed, names an unknown scene key or a wrong type."""


class IKError(RedundantMBDError):
    """Inverse kinematics failed; ``index`` is the path index (or ``None`` for a single pose)."""

    def __init__(self, message: str, index: int | None = None) -> None:
        self.index = index
        super().__init__(message)


class UnsupportedModelError(InputError):
    """The model has a feature this part of the library does not handle (named in the message)."""


class WorkerDied(RedundantMBDError):
    """A worker process ended without returning its result (killed by a signal, out of memory):
    not a fault of the input; the command line exits with its own code (3)."""
