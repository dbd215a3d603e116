"""The folders this package caches in: generated kernels with numba's machine code, the
markers of URDF files already checked, and convex decompositions of meshes."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def kernel_directory() -> Path:
    """Where generated kernel modules are written (numba caches their machine code next to them,
    unless ``NUMBA_CACHE_DIR`` says otherwise): ``REDUNDANT_MBD_KERNEL_DIR``, else
    ``$XDG_CACHE_HOME/redundant_mbd/kernels`` (``~/.cache/...``); a temporary folder if that is
    not writable (the kernels are then compiled again in every process)."""
    global _KERNEL_DIR
    if _KERNEL_DIR is None:
        _KERNEL_DIR = _writable("REDUNDANT_MBD_KERNEL_DIR", "kernels")
    return _KERNEL_DIR


def decomposition_directory() -> Path:
    """Where convex decompositions of meshes are kept, by the mesh's content hash:
    ``REDUNDANT_MBD_DECOMPOSITION_DIR``, else ``$XDG_CACHE_HOME/redundant_mbd/decompositions``
    (a temporary folder if that is not writable, one per process and setting)."""
    setting = (
        os.environ.get("REDUNDANT_MBD_DECOMPOSITION_DIR"),
        os.environ.get("XDG_CACHE_HOME"),
    )
    folder = _DECOMPOSITION_DIRS.get(setting)
    if folder is None or not folder.is_dir():  # first use, or removed since
        folder = _writable("REDUNDANT_MBD_DECOMPOSITION_DIR", "decompositions")
        _DECOMPOSITION_DIRS[setting] = folder
    return folder


def _writable(variable: str, name: str) -> Path:
    try:
        env = os.environ.get(variable)
        if env:
            folder = Path(env)
        else:
            base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
            folder = Path(base) / "redundant_mbd" / name
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_text("")
        probe.unlink()
    except (OSError, RuntimeError):  # RuntimeError: no home directory
        folder = Path(tempfile.mkdtemp(prefix=f"redundant_mbd_{name}_"))
    return folder


_KERNEL_DIR: Path | None = None
_DECOMPOSITION_DIRS: dict[tuple[str | None, str | None], Path] = {}
