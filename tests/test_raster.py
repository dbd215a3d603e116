"""Rasters from a part's mesh, against geometry that can be written down: a plane, a cylinder, a
sphere cap, a plate with a hole (redundant_mbd.raster, ``redundant-mbd raster``)."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from scipy.spatial import Delaunay

from conftest import ROOT
from redundant_mbd import CartesianPath
from redundant_mbd.exceptions import InputError
from redundant_mbd.raster import RasterSettings, from_arrays, raster, write_raster
from redundant_mbd.raster.mesh import rpy_matrix

#: Rounding on coordinates of O(0.1 m): many ulps (1e-17 m) of room, far below any feature.
EXACT = 1e-12


def _irregular_plate(size=(0.2, 0.1), z=0.01, n=300, seed=0):
    """A flat plate (normal +z at height z) split into irregular triangles: every slice crosses
    many faces at odd angles."""
    rng = np.random.default_rng(seed)
    w, h = size
    corners = [[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]]
    xy = np.vstack([corners, rng.uniform([-w / 2, -h / 2], [w / 2, h / 2], (n, 2))])
    tri = Delaunay(xy).simplices
    vertices = np.column_stack([xy, np.full(len(xy), z)])
    return vertices, _outward_up(vertices, tri)


def _outward_up(vertices, faces):
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    flip = np.cross(b - a, c - a)[:, 2] < 0
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return faces


def _plate_with_hole(hole):
    """A 0.2 x 0.1 m plate on a 2 mm grid with the grid cells inside ``hole`` (x0, x1, y0, y1)
    removed."""
    xs, ys = np.arange(-0.1, 0.1001, 0.002), np.arange(-0.05, 0.0501, 0.002)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    vertices = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    faces = []
    ny = len(ys)
    x0, x1, y0, y1 = hole
    for i in range(len(xs) - 1):
        for j in range(ny - 1):
            cx, cy = 0.5 * (xs[i] + xs[i + 1]), 0.5 * (ys[j] + ys[j + 1])
            if x0 < cx < x1 and y0 < cy < y1:
                continue
            v = i * ny + j
            faces += [[v, v + ny, v + ny + 1], [v, v + ny + 1, v + 1]]
    return vertices, np.array(faces)


def test_a_plane_gives_straight_strokes_at_the_exact_spacing_and_standoff():
    vertices, faces = _irregular_plate()
    settings = RasterSettings(spacing=0.02, point_spacing=0.002, standoff=0.05, min_length=0.0)
    made = raster(from_arrays(vertices, faces), settings)
    assert len(made.strokes) == 5  # ceil(0.1 / 0.02) planes, centred
    ys = [s.points[0, 1] for s in made.strokes]
    np.testing.assert_allclose(np.diff(ys), 0.02, atol=1e-9)
    np.testing.assert_allclose(np.mean(ys), 0.0, atol=1e-9)  # centred on the plate
    for k, stroke in enumerate(made.strokes):
        p = stroke.points
        np.testing.assert_allclose(p[:, 1], p[0, 1], atol=EXACT)  # straight, in its plane
        np.testing.assert_allclose(p[:, 2], 0.01 + 0.05, atol=EXACT)  # the standoff
        np.testing.assert_allclose(
            stroke.normals, np.tile([0.0, 0.0, 1.0], (len(p), 1)), atol=EXACT
        )
        np.testing.assert_allclose(np.linalg.norm(p - stroke.surface, axis=1), 0.05, atol=EXACT)
        steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
        np.testing.assert_allclose(steps, 0.002, atol=1e-9)  # 0.2 m is 100 whole intervals
        np.testing.assert_allclose(
            [p[0, 0], p[-1, 0]], [-0.1, 0.1][:: -1 if k % 2 else 1], atol=1e-9
        )
        assert stroke.reversed == (k % 2 == 1)  # snake


def test_one_way_order_and_the_cross_hatch():
    vertices, faces = _irregular_plate()
    mesh = from_arrays(vertices, faces)
    one_way = raster(mesh, RasterSettings(spacing=0.02, order="one-way"))
    assert all(s.points[-1, 0] > s.points[0, 0] for s in one_way.strokes)
    hatched = raster(mesh, RasterSettings(spacing=0.02, order="one-way", cross_hatch=True))
    second = [s for s in hatched.strokes if s.pass_index == 1]
    assert len(second) == 10  # ceil(0.2 / 0.02) planes across x
    for stroke in second:  # they run along the first pass's step (z x x = y)
        np.testing.assert_allclose(stroke.points[:, 0], stroke.points[0, 0], atol=EXACT)
        assert stroke.points[-1, 1] - stroke.points[0, 1] == pytest.approx(0.1, abs=1e-9)


def _facet_bounds(vertices, faces, centre):
    """The nearest and farthest distance from ``centre`` of any point on the faces (a point
    on a face is no nearer than the face's plane)."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return np.abs(np.einsum("nd,nd->n", tri[:, 0] - centre, n)), np.linalg.norm(
        tri - centre, axis=2
    )


def test_loops_around_a_cylinder_keep_radius_normals_spacing_and_one_seam():
    radius, sections, standoff = 0.05, 64, 0.01
    cyl = trimesh.creation.cylinder(radius=radius, height=0.2, sections=sections)
    settings = RasterSettings(
        spacing=0.02, point_spacing=0.002, standoff=standoff, side=None, step=(0, 0, 1)
    )
    made = raster(from_arrays(cyl.vertices, cyl.faces), settings)
    assert len(made.strokes) == 10
    facet = math.pi / sections
    for k, stroke in enumerate(made.strokes):
        assert stroke.closed
        surface_r = np.linalg.norm(stroke.surface[:, :2], axis=1)
        nozzle_r = np.linalg.norm(stroke.points[:, :2], axis=1)
        # On the facets: between the flat side's distance and the radius.
        assert (
            surface_r.min() >= radius * math.cos(facet) - 1e-9 and surface_r.max() <= radius + 1e-9
        )
        np.testing.assert_allclose(nozzle_r - surface_r, standoff, atol=1e-6)
        radial = stroke.surface[:, :2] / surface_r[:, None]
        bend = np.arccos(np.clip(np.einsum("nd,nd->n", stroke.normals[:, :2], radial), -1, 1))
        assert bend.max() <= facet and np.abs(stroke.normals[:, 2]).max() <= EXACT
        steps = np.linalg.norm(np.diff(stroke.points, axis=0), axis=1)
        assert np.abs(steps / 0.002 - 1).max() <= 0.01  # and no jump across the seam
        np.testing.assert_allclose(stroke.points[0], stroke.points[-1], atol=EXACT)  # closed
        # Every loop starts on the same seam: towards +x (direction), on the x axis.
        assert stroke.points[0, 1] == pytest.approx(0.0, abs=1e-9) and stroke.points[0, 0] > 0
        angle = np.unwrap(np.arctan2(stroke.points[:, 1], stroke.points[:, 0]))
        turn = angle[-1] - angle[0]
        assert turn == pytest.approx(-2 * math.pi if k % 2 else 2 * math.pi, abs=1e-6)
        assert np.all(np.diff(angle) * np.sign(turn) > 0)  # in order, never back


def test_arcs_on_the_side_of_a_cylinder_facing_minus_x():
    radius = 0.06
    cyl = trimesh.creation.cylinder(radius=radius, height=0.1, sections=90)
    settings = RasterSettings(
        spacing=0.01, point_spacing=0.001, side=(-1, 0, 0), side_angle=45, direction=(0, 1, 0)
    )
    made = raster(from_arrays(cyl.vertices, cyl.faces), settings)
    assert len(made.strokes) == 10
    for stroke in made.strokes:
        assert not stroke.closed
        r = np.linalg.norm(stroke.points[:, :2], axis=1)
        assert r.min() >= radius * math.cos(math.pi / 90) - 1e-9 and r.max() <= radius + 1e-9
        angle = np.arctan2(stroke.points[:, 1], -stroke.points[:, 0])  # 0 facing -x
        assert np.abs(angle).max() <= math.radians(45) + 2 * math.pi / 90
        np.testing.assert_allclose(stroke.points[:, 2], stroke.points[0, 2], atol=EXACT)


def test_a_sphere_cap_at_the_standoff():
    radius, standoff = 0.1, 0.02
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    settings = RasterSettings(spacing=0.01, point_spacing=0.002, standoff=standoff, side_angle=40)
    mesh = from_arrays(sphere.vertices, sphere.faces)
    made = raster(mesh, settings)
    near, far = _facet_bounds(mesh.vertices, mesh.faces, np.zeros(3))
    # The largest angle between two neighbouring vertices bounds a normal's bend.
    edges = mesh.vertices[mesh.faces]
    cosines = np.einsum("nkd,nkd->nk", edges, np.roll(edges, 1, axis=1)) / radius**2
    facet = float(np.arccos(cosines.min()))
    assert len(made.strokes) >= 10
    for stroke in made.strokes:
        r = np.linalg.norm(stroke.surface, axis=1)
        assert r.min() >= near.min() - 1e-9 and r.max() <= far.max() + 1e-9
        np.testing.assert_allclose(
            np.linalg.norm(stroke.points - stroke.surface, axis=1), standoff, atol=EXACT
        )
        bend = np.arccos(
            np.clip(np.einsum("nd,nd->n", stroke.normals, stroke.surface / r[:, None]), -1, 1)
        )
        assert bend.max() <= facet
        assert stroke.normals[:, 2].min() >= math.cos(math.radians(40) + facet)  # the cap only
        steps = np.linalg.norm(np.diff(stroke.points, axis=0), axis=1)
        assert np.abs(steps / steps.mean() - 1).max() <= 0.01
        assert abs(stroke.point_spacing / 0.002 - 1) <= 0.5 / (len(stroke.points) - 1) + 1e-9


def test_a_hole_splits_the_strokes_and_a_small_gap_is_bridged():
    hole = (-0.02, 0.03, -0.012, 0.018)  # grid lines, not on a slicing plane
    vertices, faces = _plate_with_hole(hole)
    mesh = from_arrays(vertices, faces)
    split = raster(mesh, RasterSettings(spacing=0.01, gap=0.01, min_length=0.0, order="one-way"))
    x0, x1, y0, y1 = hole
    through = [s for s in split.strokes if y0 < s.points[0, 1] < y1]
    assert len(through) == 2 * 3  # three slices cross the hole, each in two strokes
    for stroke in split.strokes:
        inside = (
            (stroke.points[:, 0] > x0 + 1e-9)
            & (stroke.points[:, 0] < x1 - 1e-9)
            & (stroke.points[:, 1] > y0)
            & (stroke.points[:, 1] < y1)
        )
        assert not inside.any()
    bridged = raster(mesh, RasterSettings(spacing=0.01, gap=0.06, min_length=0.0))
    assert len(bridged.strokes) == 10  # one per slice: the 5 cm hole is narrower than the gap


def test_extend_adds_exactly_the_length_asked_with_the_normals_held():
    vertices, faces = _irregular_plate()
    mesh = from_arrays(vertices, faces)
    plain = raster(mesh, RasterSettings(spacing=0.02, point_spacing=0.002))
    extended = raster(mesh, RasterSettings(spacing=0.02, point_spacing=0.002, extend=0.015))
    for a, b in zip(plain.strokes, extended.strokes, strict=True):
        assert b.length - a.length == pytest.approx(2 * 0.015, abs=1e-9)
        assert b.surface_length == pytest.approx(a.surface_length, abs=1e-12)
        ends = np.abs(b.points[:, 0]) > 0.1 + 1e-9  # the lead-in and lead-out
        assert ends.sum() >= 2 * 7
        np.testing.assert_allclose(b.normals[ends], [[0.0, 0.0, 1.0]] * int(ends.sum()), atol=EXACT)
        np.testing.assert_allclose(np.abs([b.points[0, 0], b.points[-1, 0]]), 0.115, atol=1e-9)


def test_placement_units_and_the_written_files(tmp_path):
    vertices, faces = _irregular_plate(n=60)
    mesh_file = tmp_path / "plate.stl"
    trimesh.Trimesh(vertices * 1000.0, faces).export(mesh_file)  # millimetres
    rpy, xyz = (0.0, 0.0, math.pi / 2), (0.1, 0.2, 0.3)
    settings = RasterSettings(
        spacing=0.02, units="mm", xyz=xyz, rpy=rpy, direction=(0, 1, 0), standoff=0.01
    )
    made = raster(mesh_file, settings)
    doc = write_raster(made, tmp_path / "out")
    assert doc["mesh_sha256"] == hashlib.sha256(mesh_file.read_bytes()).hexdigest()
    assert json.loads((tmp_path / "out" / "raster.json").read_text()) == doc
    placed = vertices @ rpy_matrix(rpy).T + np.asarray(xyz)
    for entry, stroke in zip(doc["strokes"], made.strokes, strict=True):
        path = CartesianPath.from_csv(tmp_path / "out" / entry["file"])
        np.testing.assert_allclose(path.points, stroke.points, atol=1e-9)  # 9 decimals
        np.testing.assert_allclose(path.normals, stroke.normals, atol=2e-9)
        assert entry["points"] == path.n_points and entry["length"] == pytest.approx(path.length)
        lo, hi = placed.min(axis=0), placed.max(axis=0)  # on the placed plate, 1 cm above
        assert np.all(path.points[:, :2] >= lo[:2] - 1e-6) and np.all(
            path.points[:, :2] <= hi[:2] + 1e-6
        )
        np.testing.assert_allclose(path.points[:, 2], 0.3 + 0.01 + 0.01, atol=1e-6)  # float32 STL
        steps = np.linalg.norm(np.diff(path.points, axis=0), axis=1)
        assert np.ptp(steps) <= 0.01 * steps.mean()  # even: a recipe speed accepts it
    again = raster(mesh_file, RasterSettings(spacing=0.05, units="mm"))
    doc = write_raster(again, tmp_path / "out", preview=False)
    assert sorted(p.name for p in (tmp_path / "out").glob("stroke_*.csv")) == [
        s["file"] for s in doc["strokes"]
    ]  # an earlier raster's strokes are gone


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "redundant_mbd.cli", "raster", *map(str, args)],
        capture_output=True,
        text=True,
        check=False,
        cwd=cwd,
    )


def test_the_command_writes_strokes_json_and_preview(tmp_path):
    pytest.importorskip("matplotlib", reason="pip install 'redundant-mbd[plots]'")
    box = tmp_path / "box.stl"
    trimesh.creation.box((0.2, 0.1, 0.02)).export(box)
    run = _cli(box, "--out", tmp_path / "r", "--spacing", "0.02", "--extend", "0.01")
    assert run.returncode == 0, run.stderr
    assert "5 strokes" in run.stdout
    doc = json.loads((tmp_path / "r" / "raster.json").read_text())
    assert len(doc["strokes"]) == 5 and doc["preview"] == "raster.png"
    png = (tmp_path / "r" / "raster.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000


@pytest.mark.parametrize(
    ("case", "args", "expected"),
    [
        ("missing", [], "mesh file not found"),
        ("empty", [], "the mesh file is empty"),
        ("text", [], "plate.stl"),
        ("flat", [], "has no area"),
        ("box", ["--spacing", "0"], "spacing must be a number > 0"),
        ("box", ["--point-spacing", "-1"], "point_spacing must be a number > 0"),
        ("box", ["--direction", "0", "0", "0"], "direction must not have zero length"),
        ("box", ["--side", "0", "0", "1", "--side-angle", "200"], "side_angle must be in (0, 180]"),
        ("plate", ["--side", "0", "0", "-1", "--side-angle", "30"], "selects no face"),
        ("box", ["--side", "all"], "step is needed"),
        ("box", ["--side", "up"], "--side: give X Y Z or all"),
        ("box", ["--xyz", "0", "1"], "--xyz: expected 3 arguments"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(tmp_path, case, args, expected):
    mesh = tmp_path / "plate.stl"
    if case == "empty":
        mesh.write_text("")
    elif case == "text":
        mesh.write_text("this is not a mesh\n" * 5)
    elif case == "flat":
        trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], process=False).export(mesh)
    elif case == "box":
        trimesh.creation.box((0.2, 0.1, 0.02)).export(mesh)
    elif case == "plate":
        vertices, faces = _irregular_plate(n=20)
        trimesh.Trimesh(vertices, faces).export(mesh)
    out = tmp_path / "out"
    run = _cli(mesh, "--out", out, *args)
    assert run.returncode == 2, (run.stdout, run.stderr)
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in run.stderr
    assert not out.exists()


def test_settings_name_the_option():
    with pytest.raises(InputError, match="direction is parallel to side"):
        RasterSettings(direction=(0, 0, 1))
    with pytest.raises(InputError, match="direction is parallel to step"):
        RasterSettings(step=(1, 0, 0))
    with pytest.raises(InputError, match="order must be one of snake, one-way"):
        RasterSettings(order="zigzag")


def test_the_shipped_panel_and_its_raster_are_what_the_script_makes():
    """paths/panel/ is robots/parts/make_panel.py's raster of robots/parts/panel.stl: the same
    strokes to the CSV's 9 decimals, and the STL is a closed mesh (float32 vertices)."""
    sys.path.insert(0, str(ROOT / "robots" / "parts"))
    try:
        import make_panel
    finally:
        sys.path.pop(0)
    shipped = trimesh.load(ROOT / "robots" / "parts" / "panel.stl", force="mesh")
    assert shipped.is_watertight and shipped.volume > 0
    np.testing.assert_allclose(shipped.bounds, make_panel.panel().bounds, atol=1e-7)
    made = raster(ROOT / "robots" / "parts" / "panel.stl", RasterSettings(**make_panel.RASTER))
    doc = json.loads((ROOT / "paths" / "panel" / "raster.json").read_text())
    assert doc["mesh_sha256"] == made.mesh.sha256 and len(doc["strokes"]) == len(made.strokes)
    for entry, stroke in zip(doc["strokes"], made.strokes, strict=True):
        path = CartesianPath.from_csv(ROOT / "paths" / "panel" / entry["file"])
        np.testing.assert_allclose(path.points, stroke.points, atol=1e-9)
        np.testing.assert_allclose(path.normals, stroke.normals, atol=2e-9)


def test_the_command_line_defaults_are_the_settings_defaults():
    from redundant_mbd.cli.parser import build_parser

    args = build_parser().parse_args(["raster", "part.stl", "--out", "r"])
    defaults = RasterSettings()
    for name in ("spacing", "point_spacing", "standoff", "extend", "gap", "min_length"):
        assert getattr(args, name) == getattr(defaults, name), name
    assert tuple(args.direction) == defaults.direction and args.side_angle == defaults.side_angle
    assert [float(v) for v in args.side] == list(defaults.side)
    assert args.order == defaults.order and args.units == defaults.units


def test_the_shipped_sweep_solves_every_stroke_of_the_raster():
    """sweeps/panel_strokes.toml has one job per stroke that paths/panel/raster.json lists."""
    from redundant_mbd.sweep.spec import load_sweep

    sweep = load_sweep(ROOT / "sweeps" / "panel_strokes.toml")
    doc = json.loads((ROOT / "paths" / "panel" / "raster.json").read_text())
    listed = sorted(str(ROOT / "paths" / "panel" / s["file"]) for s in doc["strokes"])
    assert sorted(job.path for job in sweep.jobs) == listed
