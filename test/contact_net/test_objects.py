"""contact_net.core.synthesis.objects: procedural rigid objects (every family watertight, normalised, COM at the origin,
deterministic), low-volume rejection, repair, CoACD collision parts, and the reserved evaluation objects."""

from __future__ import annotations

import json
import zlib

import numpy as np
import pybullet_data
import pytest
import trimesh

from contact_net.core.synthesis import objects

SCALE = 0.1


@pytest.mark.parametrize("family", objects.FAMILIES)
def test_every_family_is_watertight_normalised_and_centred(family):
    rng = np.random.default_rng(zlib.crc32(family.encode()))
    for _ in range(2):
        recipe = objects.sample_recipe(rng, family)
        assert json.loads(json.dumps(recipe)) == recipe  # JSON-able, round-trips exactly
        mesh = objects.build_mesh(recipe, SCALE)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.body_count == 1
        assert mesh.volume > objects.MIN_VOLUME_FRACTION * SCALE**3
        assert abs(float(np.max(mesh.extents)) - SCALE) < 1e-9  # longest bounding-box edge = scale
        assert np.linalg.norm(mesh.center_mass) < 1e-9  # origin at the centre of mass
        # Outward winding: a point just outside along each face normal is outside.
        probe = mesh.triangles_center[:50] + 1e-4 * mesh.face_normals[:50]
        assert not np.any(mesh.contains(probe))


def test_recipes_and_meshes_are_deterministic_under_the_seed():
    a = objects.sample_recipes(np.random.default_rng(7), 2 * len(objects.FAMILIES))
    b = objects.sample_recipes(np.random.default_rng(7), 2 * len(objects.FAMILIES))
    assert a == b
    assert {r["family"] for r in a} == set(objects.FAMILIES)  # every family appears
    objects._build_mesh_cached.cache_clear()
    first = objects.build_mesh(a[0], 0.2)
    objects._build_mesh_cached.cache_clear()
    second = objects.build_mesh(a[0], 0.2)
    assert np.array_equal(first.vertices, second.vertices) and np.array_equal(first.faces, second.faces)
    assert objects.recipe_key(a[0], 0.2) == objects.recipe_key(json.loads(json.dumps(a[0])), 0.2)
    assert objects.recipe_key(a[0], 0.2) != objects.recipe_key(a[0], 0.1)


def test_scales_are_four_sizes_between_5_and_40_cm():
    scales = objects.sample_scales(np.random.default_rng(0))
    assert len(scales) == 4 and scales == sorted(scales)
    assert all(0.05 <= s <= 0.4 for s in scales)
    assert scales == objects.sample_scales(np.random.default_rng(0))


def test_low_volume_and_bad_input_are_rejected_with_clear_errors():
    needle = {"family": "box", "params": {"x": 1.0, "y": 0.01, "z": 0.01}, "seed": 0}
    with pytest.raises(objects.ObjectRejected, match="volume"):
        objects.build_mesh(needle, SCALE)
    with pytest.raises(KeyError, match="unknown object family"):
        objects.build_mesh({"family": "teapot", "params": {}, "seed": 0}, SCALE)
    with pytest.raises(ValueError, match="scale"):
        objects.build_mesh(objects.sample_recipe(np.random.default_rng(0), "box"), 2.0)


def test_repair_closes_holes_and_rejects_what_cannot_be_closed():
    box = trimesh.creation.box(extents=[1.0, 2.0, 3.0])
    holed = trimesh.Trimesh(box.vertices, box.faces[1:], process=False)
    assert not holed.is_watertight
    repaired = objects.repair_mesh(holed)
    assert repaired.is_watertight and repaired.volume == pytest.approx(6.0)
    sheet = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2], [1, 3, 2]], process=False)
    with pytest.raises(objects.ObjectRejected):
        objects.repair_mesh(sheet)


def test_collision_parts_are_convex_and_cached(tmp_path):
    recipe = {"family": "l_shape", "params": {"long": 1.0, "short": 0.6, "thickness": 0.2, "width": 0.3}, "seed": 0}
    mesh = objects.build_mesh(recipe, SCALE)
    key = objects.recipe_key(recipe, SCALE)
    parts = objects.collision_parts(mesh, key=key, folder=tmp_path)
    assert len(parts) >= 2  # an L is not convex
    for part in parts:
        assert part.is_watertight and part.volume == pytest.approx(part.convex_hull.volume, rel=1e-3)
    assert sum(p.volume for p in parts) == pytest.approx(mesh.volume, rel=0.1)
    assert len(list(tmp_path.glob(f"{key}*.npz"))) == 1
    again = objects.collision_parts(mesh, key=key, folder=tmp_path)  # from the cache
    assert [np.array_equal(a.vertices, b.vertices) for a, b in zip(parts, again)] == [True] * len(parts)


def test_collision_parts_by_recipe_are_keyed_by_recipe_and_scale(tmp_path, monkeypatch):
    monkeypatch.setenv(objects.CACHE_ENV, str(tmp_path))
    recipe = {"family": "t_shape", "params": {"bar": 1.0, "stem": 0.6, "thickness": 0.2, "width": 0.3}, "seed": 0}
    parts = objects.object_collision_parts(recipe, SCALE)
    assert parts and (tmp_path / "collision").is_dir()
    assert next((tmp_path / "collision").iterdir()).name.startswith(objects.recipe_key(recipe, SCALE))


def test_evaluation_objects_are_reserved():
    evaluation = objects.evaluation_objects()
    assert len(evaluation) == 1000
    assert all(e.mesh.is_file() and e.urdf.is_file() and e.mesh_scale > 0 for e in evaluation[:20])
    for e in (evaluation[0], evaluation[-1]):
        with pytest.raises(objects.ReservedObjectError, match="reserved for evaluation"):
            objects.assert_not_reserved(e.mesh)
    named = f"{pybullet_data.getDataPath()}/duck_vhacd.urdf"
    with pytest.raises(objects.ReservedObjectError):
        objects.assert_not_reserved(named)
    with pytest.raises(objects.ReservedObjectError, match="family 'pybullet_data'"):
        objects.build_mesh({"family": "pybullet_data", "params": {"name": "000"}, "seed": 0}, SCALE)
    with pytest.raises(objects.ReservedObjectError):
        objects.assert_not_reserved({"family": "box", "params": {"mesh": str(evaluation[3].mesh)}, "seed": 0})
    objects.assert_not_reserved(objects.sample_recipe(np.random.default_rng(0), "mug"))  # training recipes pass
    objects.assert_not_reserved("/tmp/some_mesh.obj")
