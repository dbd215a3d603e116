"""The folder this package caches in: generated kernels with numba's machine code, and the
markers of URDF files already checked."""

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
        try:
            env = os.environ.get("REDUNDANT_MBD_KERNEL_DIR")
            if env:
                folder = Path(env)
            else:
                base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
                folder = Path(base) / "redundant_mbd" / "kernels"
            folder.mkdir(parents=True, exist_ok=True)
            probe = folder / f".probe-{os.getpid()}"
            probe.write_text("")
            probe.unlink()
        except (OSError, RuntimeError):  # RuntimeError: no home directory
            folder = Path(tempfile.mkdtemp(prefix="redundant_mbd_kernels_"))
        _KERNEL_DIR = folder
    return _KERNEL_DIR


_KERNEL_DIR: Path | None = None
