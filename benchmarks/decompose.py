"""Convex decompositions of the shipped panel (``robots/parts/panel.stl``): pieces, time cold
(an empty cache) and cached, and how far the pieces' hulls stand out of the mesh (the largest
distance outside it of 2 000 points sampled on each hull's surface), for CoACD at two
concavity thresholds (what ``decomposition = "coacd"`` runs) and, for the choice, V-HACD
through trimesh where ``vhacdx`` is installed, and the single convex hull.

    python benchmarks/decompose.py            # writes benchmarks/results/decompose.txt
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

from _common import ROOT, machine
from redundant_mbd import decompose

PART = ROOT / "robots" / "parts" / "panel.stl"
OUT = ROOT / "benchmarks" / "results" / "decompose.txt"


def stand_out(mesh: trimesh.Trimesh, hulls: list[np.ndarray]) -> float:
    """The largest distance (m) outside ``mesh`` of points sampled on the hulls of ``hulls``."""
    worst = 0.0
    for vertices in hulls:
        hull = trimesh.convex.convex_hull(vertices)
        points, _ = trimesh.sample.sample_surface(hull, 2000, seed=0)
        worst = max(worst, float(-trimesh.proximity.signed_distance(mesh, points).min()))
    return worst


def row(name: str, hulls: list[np.ndarray], cold: float | None, cached: float | None, mesh) -> str:
    first = "–" if cold is None else f"{cold:.2f}"
    again = "–" if cached is None else f"{cached:.3f}"
    return (
        f"{name:<26} {len(hulls):>6} {first:>10} {again:>10} {1e3 * stand_out(mesh, hulls):>16.2f}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    mesh = trimesh.load(PART, force="mesh")
    lines = [
        f"machine: {machine()}",
        "",
        f"{PART.relative_to(ROOT)}: {len(mesh.faces)} triangles, closed",
        f"{'method':<26} {'pieces':>6} {'cold (s)':>10} {'cached (s)':>10} {'stands out (mm)':>16}",
    ]
    lines.append(row("convex hull (the default)", [mesh.vertices], None, None, mesh))
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["REDUNDANT_MBD_DECOMPOSITION_DIR"] = tmp
        for concavity in (decompose.DEFAULT_CONCAVITY, 0.1):
            t0 = time.perf_counter()
            hulls = decompose.pieces(PART, (1.0, 1.0, 1.0), concavity)
            cold = time.perf_counter() - t0
            t0 = time.perf_counter()
            decompose.pieces(PART, (1.0, 1.0, 1.0), concavity)
            cached = time.perf_counter() - t0
            lines.append(row(f"coacd, concavity {concavity}", hulls, cold, cached, mesh))
            print(lines[-1], flush=True)
    try:
        import vhacdx  # noqa: F401  (trimesh's convex_decomposition runs it)
    except ImportError:
        lines.append("v-hacd: not measured (pip install vhacdx)")
    else:
        for hulls_max in (64, 16):
            t0 = time.perf_counter()
            found = mesh.convex_decomposition(maxConvexHulls=hulls_max)
            cold = time.perf_counter() - t0
            found = found if isinstance(found, list) else [found]
            hulls = [
                np.asarray(p["vertices"] if isinstance(p, dict) else p.vertices) for p in found
            ]
            lines.append(row(f"v-hacd, at most {hulls_max}", hulls, cold, None, mesh))
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
