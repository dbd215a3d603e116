"""Packages whose public names are imported on first use (PEP 562), so that importing the
package, or one small module of it, stays cheap (the command line's start-up)."""

from __future__ import annotations

import importlib
import sys
import types
from collections.abc import Callable, Mapping
from typing import Any


class _ExportsFirst(types.ModuleType):
    """A package whose exported names stay what they name when a submodule of the same name is
    imported (``redundant_mbd.initial_guess`` is the function, as ``from .initial_guess import
    initial_guess`` made it before the names were lazy; ``from redundant_mbd.initial_guess import
    ...`` still reads the module)."""

    _lazy_names: frozenset[str] = frozenset()

    def __setattr__(self, name: str, value: Any) -> None:
        if (
            name in self._lazy_names
            and isinstance(value, types.ModuleType)
            and value.__name__ == f"{self.__name__}.{name}"
        ):
            return  # the import system binding the submodule: __getattr__ gives the export
        super().__setattr__(name, value)


def lazy_exports(
    package: str, exports: Mapping[str, str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package``: each name of ``exports`` is imported
    from its module (relative to the package, e.g. ``.scene``) when it is first read.

    Raises (from ``__getattr__``):
        AttributeError: The name is not one of the package's (the message lists them).
    """

    module_object = sys.modules[package]
    module_object.__class__ = _ExportsFirst
    module_object._lazy_names = frozenset(exports)  # type: ignore[attr-defined]

    def __getattr__(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(
                f"module {package!r} has no attribute {name!r}; its names: {sorted(exports)}"
            ) from None
        value = getattr(importlib.import_module(module, package), name)
        setattr(module_object, name, value)  # read once: later reads skip __getattr__
        return value

    def __dir__() -> list[str]:
        return sorted(exports)

    return __getattr__, __dir__
