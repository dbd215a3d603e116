"""Packages whose public names are imported on first use (PEP 562), so that importing the
package, or one small module of it, stays cheap (the command line's start-up)."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package``: each name of ``exports`` is imported
    from its module (relative to the package, e.g. ``.scene``) when it is first read.

    Raises (from ``__getattr__``):
        AttributeError: The name is not one of the package's (the message lists them).
    """

    def __getattr__(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(
                f"module {package!r} has no attribute {name!r}; its names: {sorted(exports)}"
            ) from None
        value = getattr(importlib.import_module(module, package), name)
        return value

    def __dir__() -> list[str]:
        return sorted(exports)

    return __getattr__, __dir__
