"""Concave parts as convex pieces (``decomposition = "coacd"``, redundant_mbd.decompose): the
pieces cover the mesh, a point on the concave side is clear of them (the hull would swallow it),
the pieces are cached by the file's content, and bad keys are one line."""

from __future__ import annotations

import logging

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from conftest import require
from redundant_mbd import decompose
from redundant_mbd.collision.spheres import convex
from redundant_mbd.exceptions import InputError
from redundant_mbd.shapes import Shape

#: The U's unit (m): its arms and base are one unit thick, its slot one unit wide, two deep.
UNIT = 0.05


def u_channel(length: float = 0.2) -> trimesh.Trimesh:
    """A U in the x-z plane (outline 3 x 3 units, a slot x in [1, 2], z in [1, 3] units),
    extruded along y: closed, outward normals, concave."""
    xz = UNIT * np.array([(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)], float)
    cap = np.array([(0, 1, 4), (0, 4, 5), (1, 2, 3), (1, 3, 4), (0, 5, 6), (0, 6, 7)])
    n = len(xz)
    front = np.column_stack([xz[:, 0], np.zeros(n), xz[:, 1]])
    faces = [cap, cap[:, ::-1] + n]
    faces += [[[i, (i + 1) % n, (i + 1) % n + n], [i, (i + 1) % n + n, i + n]] for i in range(n)]
    mesh = trimesh.Trimesh(
        np.vstack([front, front + np.array([0.0, length, 0.0])]), np.vstack(faces)
    )
    trimesh.repair.fix_normals(mesh)
    assert mesh.is_watertight and mesh.volume == pytest.approx(7 * UNIT**2 * length)
    return mesh


@pytest.fixture
def u_file(tmp_path, monkeypatch):
    monkeypatch.setenv("REDUNDANT_MBD_DECOMPOSITION_DIR", str(tmp_path / "cache"))
    file = tmp_path / "u.stl"
    u_channel().export(file)
    return file


def _distance(geometry, centre, radius):
    import coal

    ball = coal.Sphere(radius)
    placed = coal.Transform3s(np.eye(3), np.asarray(centre, float))
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(geometry, coal.Transform3s(), ball, placed, request, result)


def test_the_pieces_cover_the_mesh_and_leave_the_slot_free(u_file):
    require("coacd", "parts")
    shape = Shape("mesh", file=u_file, decomposition="coacd")
    pieces = decompose.pieces(shape.file, shape.scale)
    assert 3 <= len(pieces) <= 12
    mesh = trimesh.load(u_file, force="mesh")
    points = np.vstack([mesh.vertices, trimesh.sample.sample_surface(mesh, 4000, seed=0)[0]])
    outside = np.full(len(points), np.inf)
    for vertices in pieces:
        planes = ConvexHull(vertices).equations  # unit normals: A x + b is the signed distance
        outside = np.minimum(outside, (points @ planes[:, :3].T + planes[:, 3]).max(axis=1))
    assert outside.max() <= 1e-6  # the STL's float32 vertices: 1e-8 m of rounding at 0.15 m
    # A ball in the slot, a quarter unit from its floor's middle: inside the hull, clear of
    # every piece by the slot's half width less its radius (the walls are nearest).
    centre, radius = (1.5 * UNIT, 0.1, 2.5 * UNIT), 0.2 * UNIT
    (hull,) = [convex(g) for g in Shape("mesh", file=u_file).convex_pieces()]
    assert _distance(hull, centre, radius) < 0
    nearest = min(_distance(g, centre, radius) for g in shape.convex_pieces())
    assert nearest == pytest.approx(0.5 * UNIT - radius, abs=2e-4)  # pieces stand out < 0.2 mm


def test_pieces_are_cached_by_content_and_a_damaged_cache_is_redone(u_file, monkeypatch, caplog):
    coacd = require("coacd", "parts")
    first = decompose.pieces(u_file, (1.0, 1.0, 1.0))
    (cached,) = (u_file.parent / "cache").glob("*.npz")
    calls = []
    real = coacd.run_coacd
    monkeypatch.setattr(coacd, "run_coacd", lambda *a, **k: calls.append(1) or real(*a, **k))
    again = decompose.pieces(u_file, (1.0, 1.0, 1.0))
    assert calls == [] and all(np.array_equal(a, b) for a, b in zip(first, again, strict=True))
    decompose.pieces(u_file, (2.0, 1.0, 1.0))  # another scale is another decomposition
    assert calls == [1] and len(list((u_file.parent / "cache").glob("*.npz"))) == 2
    cached.write_bytes(cached.read_bytes()[:50])  # what a crash leaves
    with caplog.at_level(logging.WARNING):
        healed = decompose.pieces(u_file, (1.0, 1.0, 1.0))
    assert calls == [1, 1] and "damaged" in caplog.text
    assert all(np.array_equal(a, b) for a, b in zip(first, healed, strict=True))  # seeded


def test_a_decomposed_part_is_one_body_of_many_pieces(scene, u_file):
    require("coacd", "parts")
    from redundant_mbd.collision import CollisionModel, CollisionSettings

    shape = Shape("mesh", file=u_file, decomposition="coacd")
    settings = CollisionSettings(geometry="visual", part=(shape,))
    model = CollisionModel(scene.dual_arm, settings, "test")
    parts = [b for b in model.bodies if b.owner == "part"]
    assert len(parts) == len(decompose.pieces(u_file, (1.0, 1.0, 1.0))) >= 2
    assert model.body_names().count("part") == 1  # allowed pairs name it once
    checked = {model.pair_names(k) for k in range(len(model.pairs))}
    hull = CollisionModel(
        scene.dual_arm,
        CollisionSettings(geometry="visual", part=(Shape("mesh", file=u_file),)),
        "test",
    )
    assert checked == {hull.pair_names(k) for k in range(len(hull.pairs))}  # the same pairs


def test_bad_decomposition_keys_are_one_line(u_file):
    with pytest.raises(InputError, match="decomposition must be one of hull, coacd"):
        Shape("mesh", file=u_file, decomposition="vhacd")
    with pytest.raises(InputError, match="is for meshes, not a box"):
        Shape("box", size=(1, 1, 1), decomposition="coacd")
    with pytest.raises(InputError, match=r"concavity must be in \(0, 1\]"):
        Shape("mesh", file=u_file, decomposition="coacd", concavity=0)


def test_without_coacd_the_error_names_the_install_command(u_file, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_coacd(name, *args, **kwargs):
        if name == "coacd":
            raise ImportError("no coacd")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_coacd)
    with pytest.raises(InputError, match=r"needs CoACD: pip install 'redundant-mbd\[parts\]'"):
        decompose.pieces(u_file, (1.0, 1.0, 1.0))


def test_the_scene_keys(tmp_path, u_file):
    from conftest import fanblade_copy
    from redundant_mbd import Scene
    from redundant_mbd.exceptions import SceneError

    part = f'[collision]\ngeometry = "visual"\n\n[[collision.part]]\nshape = "mesh"\nfile = "{u_file}"\n'
    good = fanblade_copy(
        tmp_path, "good.toml", append=part + 'decomposition = "coacd"\nconcavity = 0.1\n'
    )
    (shape,) = Scene.load(good).collision.part
    assert (shape.decomposition, shape.concavity) == ("coacd", 0.1)
    bad = fanblade_copy(tmp_path, "bad.toml", append=part + 'decomposition = "vhacd"\n')
    with pytest.raises(SceneError) as err:
        Scene.load(bad)
    message = str(err.value)
    assert "bad.toml" in message and "collision.part[0]" in message and "hull, coacd" in message
    assert "\n" not in message


def test_an_unwritable_cache_falls_back_to_one_temporary_folder(tmp_path, monkeypatch):
    """A cache folder that cannot be made: one temporary folder for the process (not one per
    call), so a second decomposition in the process is still a cache hit."""
    from redundant_mbd.cache import decomposition_directory

    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv("REDUNDANT_MBD_DECOMPOSITION_DIR", str(blocker / "cache"))
    first = decomposition_directory()
    assert first.is_dir() and first != blocker / "cache"
    assert decomposition_directory() == first
