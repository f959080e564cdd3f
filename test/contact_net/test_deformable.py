"""Deformable generators: deterministic under a seed, meshes within the seed paper's limits, records small,
and derived examples valid (contacts at the grasps, heat in [0, 1], region all ones, normals outward)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contact_geometry.meshes import connected_components, tet_volumes
from contact_net.core.example import N_POINTS, PHYSICS_SLOTS
from contact_net.core.synthesis import deformable
from contact_net.core.synthesis.deformable import cloth, common, plasticine


@pytest.fixture(autouse=True)
def _cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("CONTACT_NET_CACHE", str(tmp_path_factory.getbasetemp() / "contact_net_cache"))


def _task(kind: str, seed: int, count: int) -> dict:
    recipe = deformable.sample_recipes(kind, np.random.default_rng(seed), 1)[0]
    return {"kind": kind, "recipe": recipe, "seed": seed, "count": count}


def _same(a, b) -> bool:
    return (a.kind == b.kind and json.dumps(a.meta, sort_keys=True) == json.dumps(b.meta, sort_keys=True)
            and sorted(a.arrays) == sorted(b.arrays)
            and all(a.arrays[k].dtype == b.arrays[k].dtype and a.arrays[k].tobytes() == b.arrays[k].tobytes()
                    for k in a.arrays))


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """Each kind generated twice from the same task (rope twice as many: it is cheap)."""
    import os

    os.environ["CONTACT_NET_CACHE"] = str(tmp_path_factory.getbasetemp() / "contact_net_cache")
    out = {}
    for kind, count in (("cloth", 1), ("plasticine", 1), ("rope", 2)):
        task = _task(kind, 11, count)
        out[kind] = (task, deformable.generate(task), deformable.generate(task))
    return out


@pytest.mark.parametrize("kind", deformable.KINDS)
def test_generation_is_deterministic(generated, kind):
    task, first, second = generated[kind]
    assert first.stats == second.stats and first.stats["attempted"] >= first.stats["kept"] == task["count"]
    assert len(first.records) == task["count"]
    for a, b in zip(first.records, second.records):
        assert _same(a, b)
    ex_a, ex_b = deformable.derive(first.records[0]), deformable.derive(second.records[0])
    for name, value in ex_a.arrays().items():
        assert np.array_equal(value, getattr(ex_b, name), equal_nan=True), name


@pytest.mark.parametrize("kind", deformable.KINDS)
def test_derived_examples_are_valid(generated, kind):
    _, result, _ = generated[kind]
    for record in result.records:
        ex = deformable.derive(record)  # Example.__post_init__ checks shapes and finiteness
        assert ex.object_type == kind and ex.hand == deformable.HANDS[kind]
        assert ex.num_points == N_POINTS
        assert np.all(ex.region_mask == 1)
        assert ex.heatmap.min() >= 0.0 and ex.heatmap.max() == pytest.approx(1.0)
        contacts = ex.contacts
        assert 1 <= len(contacts) <= 4 and np.all(ex.heatmap[contacts] == pytest.approx(1.0))
        assert np.max(np.linalg.norm(ex.forcemap, axis=1)) == pytest.approx(1.0, abs=1e-5)
        assert np.all(ex.wrench == 0)
        assert np.allclose(np.linalg.norm(ex.normals, axis=1), 1.0, atol=1e-4)
        # contact_forces are the grippers' displacements: the motion at the contacts follows them.
        disp = ex.contact_forces[: len(contacts)]
        assert np.all(np.linalg.norm(disp, axis=1) > 0.005)
        cos = np.sum(disp * ex.motion[contacts], axis=1) / (
            np.linalg.norm(disp, axis=1) * np.linalg.norm(ex.motion[contacts], axis=1))
        assert np.all(cos > 0.8)
        assert np.max(np.linalg.norm(ex.motion, axis=1)) >= common.MIN_MOTION_M
        # Physics in the slots of docs/REFERENCE.md §2.5, raw SI values.
        used = {name for name, v in zip(PHYSICS_SLOTS, ex.physics) if np.isfinite(v)}
        expected = {"cloth": {"friction", "stretch_stiffness", "bend_stiffness"},
                    "plasticine": {"friction", "inv_youngs_modulus", "poisson_ratio"}, "rope": {"friction"}}[kind]
        assert used == expected
        # The object frame: origin at the initial state's centre of mass, so the cloud is roughly centred.
        assert np.linalg.norm(ex.points.mean(axis=0)) < 0.1 * np.ptp(ex.points, axis=0).max()


def test_records_are_small(generated):
    limits = {"cloth": 12_000, "plasticine": 3_000, "rope": 2_000}  # bytes of arrays per record
    for kind, (_, result, _) in generated.items():
        for record in result.records:
            assert sum(a.nbytes for a in record.arrays.values()) < limits[kind]
            assert len(json.dumps(record.meta)) < 1500


def test_cloth_meshes_follow_the_seed_paper():
    rng = np.random.default_rng(3)
    shapes = set()
    for recipe in deformable.sample_recipes("cloth", rng, 12):
        geo = cloth.cloth_geometry(json.dumps(recipe, sort_keys=True))
        shapes.add(recipe["shape"])
        assert len(geo.vertices) <= cloth.MAX_CLOTH_VERTICES
        assert connected_components(geo.faces, len(geo.vertices)) == 1
        assert np.all(geo.vertices[:, 2] == 0.0)
    assert shapes == {"square", "tshirt"}


def test_plasticine_surface_is_closed_and_outward():
    recipe = deformable.sample_recipes("plasticine", np.random.default_rng(5), 1)[0]
    geo = plasticine.volume_geometry(json.dumps(recipe, sort_keys=True))
    tri = geo.points[geo.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    # Divergence theorem: a closed outward surface encloses the tets' volume.
    enclosed = np.einsum("ij,ij->i", tri[:, 0], normal).sum() / 6.0
    assert enclosed == pytest.approx(tet_volumes(geo.points, geo.tets).sum(), rel=1e-9)
    edges = np.sort(np.concatenate([geo.faces[:, [0, 1]], geo.faces[:, [1, 2]], geo.faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)  # watertight
    assert len(np.unique(geo.clusters)) == plasticine.PLASTICINE_CLUSTERS


def test_quantisation():
    x = np.array([[0.0, -1.99, 1.99], [1e-5, 0.123456, -0.5]])
    q = common.quantise_positions(x)
    assert q.dtype == np.int16
    assert np.max(np.abs(common.dequantise_positions(q) - x)) <= deformable.POSITION_STEP_M / 2
    with pytest.raises(ValueError, match="±2 m"):
        common.quantise_positions(np.array([[2.1, 0.0, 0.0]]))
    quat = np.array([[0.0, 0.0, np.sin(0.3), np.cos(0.3)]])
    assert np.allclose(common.dequantise_quaternions(common.quantise_quaternions(quat)), quat, atol=1e-4)


def test_unknown_kind_is_refused():
    with pytest.raises(KeyError, match="unknown"):
        deformable.generate({"kind": "jelly", "recipe": {}, "seed": 0, "count": 1})
    with pytest.raises(KeyError, match="unknown"):
        deformable.sample_recipes("jelly", np.random.default_rng(0), 1)
