"""contact_net.core.synthesis.rigid query groups: several distinct contact sets per query (object, hand, wrench,
motion, friction), each realising the query's wrench inside its friction cones and validated in pybullet; the
force-closure subset; determinism; records of before (no group keys) still derive."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contact_geometry.wrench import unit_wrench
from contact_net.core.example import fit_rigid_transform
from contact_net.core.network.quality import same_set
from contact_net.core.synthesis import rigid
from contact_net.core.synthesis.validate import validate

RECIPE = {"family": "capsule", "params": {"radius": 0.25, "length": 1.0}, "seed": 0}
GROUPS = {"group_sets": 4, "force_closure_fraction": 0.5}


def task(hand: str = "leap_hand", seed: int = 11, count: int = 12, config: dict | None = None) -> dict:
    return {"kind": "rigid", "recipe": RECIPE, "scale": 0.1, "hand": hand, "seed": seed, "count": count,
            "config": dict(GROUPS if config is None else config)}


@pytest.fixture(scope="module")
def leap():
    return rigid.generate(task(count=16, config={"group_sets": 4, "force_closure_fraction": 0.5}))


def groups_of(records) -> dict[int, list]:
    out: dict[int, list] = {}
    for r in records:
        out.setdefault(r.meta["group"], []).append(r)
    return out


def test_groups_hold_several_sets_and_say_so(leap):
    assert len(leap.records) == 16 and leap.stats["kept"] == 16
    groups = groups_of(leap.records)
    assert leap.stats["groups"] == len(groups)
    assert max(len(g) for g in groups.values()) >= 3  # several modes were found, not only anchors
    for g in groups.values():
        assert [r.meta["group_set"] for r in g] == list(range(len(g)))
        assert {r.meta["group_size"] for r in g} == {len(g)}
        assert len({r.meta["query"] for r in g}) == 1 and g[0].meta["query"] in ("random", "force_closure")


def test_every_set_of_a_group_realises_the_same_query(leap):
    obj = rigid.object_model(RECIPE, 0.1, 11)
    for g in groups_of(leap.records).values():
        first = g[0]
        for r in g:
            # the same query: wrench, motion size, friction, region mask (all ones)
            assert np.array_equal(r.arrays["wrench"], first.arrays["wrench"])
            assert r.meta["mu"] == first.meta["mu"] and r.meta["max_displacement_m"] == first.meta["max_displacement_m"]
            assert r.meta["region_mask_all"] is True
            idx = r.arrays["contact_indices"].astype(np.int64)
            forces = r.arrays["forces"].astype(np.float64)
            normals = obj.normals[idx].astype(np.float64)
            fn = -np.sum(forces * normals, axis=1)
            ft = np.linalg.norm(forces + fn[:, None] * normals, axis=1)
            assert np.all(fn > 0) and np.all(ft <= r.meta["mu"] * fn * (1 + 1e-4) + 1e-7)
            assert fn.min() >= 0.049 * fn.max()  # no contact idles
            realised = rigid.contact_wrench(obj.points[idx], forces)
            wrench = first.arrays["wrench"].astype(np.float64)
            # relative residual in [F, τ / L] (L = the object's scale), as the friction-cone program measures it
            assert unit_wrench(realised - wrench, 0.1)[1] <= 0.021 * unit_wrench(wrench, 0.1)[1]
            assert r.meta["agreement"] >= 0.95


def test_sets_of_a_group_are_distinct(leap):
    obj = rigid.object_model(RECIPE, 0.1, 11)
    radius = 0.1 * rigid.half_size(obj.points)
    for g in groups_of(leap.records).values():
        pts = [r.arrays["contact_points"] for r in g]
        for i in range(len(pts)):
            for j in range(i):
                assert not same_set(pts[i], pts[j], radius)


def test_group_examples_share_their_query_and_validate_in_pybullet(leap):
    group = max(groups_of(leap.records).values(), key=len)
    examples = [rigid.derive(r) for r in group]
    for ex in examples:
        np.testing.assert_array_equal(ex.motion, examples[0].motion)
        np.testing.assert_array_equal(ex.region_mask, np.ones_like(ex.region_mask))
        ok, agreement = validate(ex)
        assert ok and agreement >= 0.95
    # the motion really is the wrench's: not a zero field
    assert np.linalg.norm(fit_rigid_transform(examples[0].points, examples[0].motion)[1]) > 0
    assert len({tuple(ex.contacts.tolist()) for ex in examples}) == len(examples)


def test_force_closure_queries_use_force_closure_sets():
    result = rigid.generate(task(count=6, config={"group_sets": 2, "force_closure_fraction": 1.0}))
    assert result.stats.get("force_closure_groups", 0) >= 1
    obj = rigid.object_model(RECIPE, 0.1, 11)
    for r in result.records:
        assert r.meta["query"] == "force_closure"
        if r.meta["group_set"] == 0:
            idx = r.arrays["contact_indices"].astype(np.int64)
            assert len(idx) == 4
            assert rigid.is_force_closure(obj.points[idx], obj.normals[idx], r.meta["mu"], 0.1)


def test_force_closure_test_separates_a_pinch_from_a_grasp():
    # two antipodal frictional point contacts cannot resist a torque about their line; four around a box can
    pts = np.array([[0.05, 0, 0], [-0.05, 0, 0]])
    nrm = np.array([[1.0, 0, 0], [-1.0, 0, 0]])
    assert not rigid.is_force_closure(pts, nrm, 0.8, 0.1)
    pts4 = np.array([[0.05, 0.02, 0.02], [-0.05, -0.02, 0.02], [0.0, 0.05, -0.02], [0.0, -0.05, -0.02]])
    nrm4 = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])
    assert rigid.is_force_closure(pts4, nrm4, 0.8, 0.1)
    assert not rigid.is_force_closure(pts4, nrm4, 0.0, 0.1)  # frictionless: no force along z


def test_same_task_gives_identical_groups(leap):
    rigid._object_model.cache_clear()
    again = rigid.generate(task(count=16, config={"group_sets": 4, "force_closure_fraction": 0.5}))
    assert again.stats == leap.stats
    assert len(again.records) == len(leap.records)
    assert all(a.equals(b) for a, b in zip(leap.records, again.records))


def test_one_set_per_record_stays_the_default():
    plain = rigid.generate({**task(count=3), "config": {}})
    assert all("group" not in r.meta for r in plain.records)
    assert not rigid.RigidConfig().grouped


def test_groups_survive_a_shard_and_the_derive_cache(leap, tmp_path):
    from contact_net.core.synthesis import dataset_format, derive_cache

    dataset_format.write_shard(tmp_path, "rigid-00000", leap.records)
    shard = dataset_format.Shard(tmp_path, "rigid-00000")
    assert all(a.equals(b) for a, b in zip(leap.records, shard))
    examples = list(derive_cache.DeriveCache(tmp_path / "cache").load(shard))
    assert len(examples) == len(leap.records)
    for record, ex in zip(leap.records, examples):
        query, _, member = ex.source.rpartition(".")
        assert query.endswith(f"#{record.meta['attempt']}") and member == str(record.meta["group_set"])


def test_a_grouped_request_generates_and_cards_its_groups(tmp_path, monkeypatch):
    from contact_net import datagen
    from contact_net.core.synthesis import dataset_format
    from contact_net.dataset_cli import write_card

    monkeypatch.setenv("CONTACT_NET_CACHE", str(tmp_path / "cache"))
    cfg = datagen.GenerateConfig(rigid=8, hands=("leap_hand",), seed=3, examples_per_object=8, sets_per_query=3,
                                 force_closure=0.5)
    datagen.generate_dataset(cfg, tmp_path / "set", executor=datagen.SerialExecutor(), progress=False)
    records = list(dataset_format.Dataset(tmp_path / "set").records())
    assert len(records) == 8 and all("group" in r.meta for r in records)
    write_card(tmp_path / "set", render=0)
    card = json.loads((tmp_path / "set" / "card.json").read_text())["kinds"]["rigid"]
    assert card["query_groups"]["groups"] == len({r.meta["group"] for r in records})
    assert 0.0 <= card["rejection_rate"] < 1.0
    assert not any(k.startswith("group") for k in card["rejections"])
    assert "query groups" in (tmp_path / "set" / "card.md").read_text()
