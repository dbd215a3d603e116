"""Optional dependencies of the baselines (the ``baselines`` extra), imported on first use."""

from __future__ import annotations

import importlib
from typing import Any

from ..exceptions import InputError


def require(module: str, method: str) -> Any:
    """Import ``module`` or fail with a one-line error naming the method and the extra."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise InputError(
            f"the {method} baseline needs {module}: pip install 'redundant-mbd[baselines]'"
        ) from exc
