"""Convex decompositions of concave meshes (CoACD, Wei et al. 2022), cached by the mesh file's
content: a part or obstacle given as ``decomposition = "coacd"`` is checked as the union of
these convex pieces instead of its one convex hull."""

from __future__ import annotations

import hashlib
import logging
import os
import zipfile
from pathlib import Path

import numpy as np

from .cache import decomposition_directory
from .exceptions import InputError

logger = logging.getLogger(__name__)

#: How a mesh is turned into convex geometry: its hull, or CoACD's pieces.
DECOMPOSITIONS = ("hull", "coacd")
#: CoACD's concavity threshold (its ``threshold``, 0.01 to 1; smaller: more, tighter pieces).
DEFAULT_CONCAVITY = 0.05
#: The install command that brings CoACD.
INSTALL = "pip install 'redundant-mbd[parts]'"


def pieces(
    file: Path, scale: tuple[float, float, float], concavity: float = DEFAULT_CONCAVITY
) -> list[np.ndarray]:
    """The vertices (k, 3) of each convex piece of the mesh in ``file`` scaled by ``scale``:
    read from the cache when this file's bytes, scale, concavity and CoACD version were
    decomposed before, else computed (seconds to minutes) and cached."""
    try:
        import coacd
    except ImportError:
        raise InputError(f"{file}: decomposition = 'coacd' needs CoACD: {INSTALL}") from None
    version = _version()
    key = hashlib.sha256()
    key.update(Path(file).read_bytes())
    key.update(np.asarray(scale, float).tobytes())
    key.update(f"{float(concavity)!r} coacd {version}".encode())
    cached = decomposition_directory() / f"{key.hexdigest()}.npz"
    if cached.is_file():
        try:
            with np.load(cached) as data:
                return [data[f"piece_{k}"] for k in range(int(data["count"]))]
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            logger.warning("decomposition cache %s is damaged: decomposing again", cached.name)
    vertices, faces = _mesh(file, scale)
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(vertices, faces), threshold=float(concavity), seed=0)
    out = [np.asarray(v, float) for v, _ in parts]
    tmp = cached.with_name(f"{cached.stem}.{os.getpid()}.tmp.npz")
    arrays: dict[str, np.ndarray] = {f"piece_{k}": v for k, v in enumerate(out)}
    np.savez(tmp, count=np.array(len(out)), **arrays)  # type: ignore[arg-type]
    os.replace(tmp, cached)
    return out


def _mesh(file: Path, scale: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    try:
        mesh = trimesh.load(str(file), force="mesh")
    except Exception as exc:  # trimesh's loaders raise anything
        raise InputError(f"{file}: cannot read the mesh ({exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"{file}: no triangles in the file (not a mesh?)")
    return np.asarray(mesh.vertices, float) * np.asarray(scale, float), np.asarray(mesh.faces)


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("coacd")
    except PackageNotFoundError:
        return "unknown"
