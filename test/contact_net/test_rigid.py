"""contact_net.core.synthesis.rigid: hierarchical rigid sampling (palm pose, per-finger IK, combination, friction-cone
forces, wrench, motion, region mask), determinism of records and derived examples, compact records, the
kinematic and penetration consistency of the stored hand pose, and the refusals (evaluation objects and the
Allegro hand)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from contact_description import hands
from contact_net.core.example import MAX_CONTACTS, Example, fit_rigid_transform
from contact_net.core.record import Record
from contact_net.core.synthesis import objects, rigid

RECIPE = {"family": "capsule", "params": {"radius": 0.25, "length": 1.0}, "seed": 0}
HANDS = ("leap_hand", "kg3_gripper", "parallel_gripper")


def task(hand: str, seed: int = 11, count: int = 6, recipe: dict = RECIPE, scale: float = 0.1) -> dict:
    return {"kind": "rigid", "recipe": recipe, "scale": scale, "hand": hand, "seed": seed, "count": count}


@pytest.fixture(scope="module")
def results():
    return {hand: rigid.generate(task(hand)) for hand in HANDS}


@pytest.mark.parametrize("hand", HANDS)
def test_generates_the_requested_count_with_consistent_stats(results, hand):
    result = results[hand]
    assert len(result.records) == 6 and result.stats["kept"] == 6
    rejected = sum(v for k, v in result.stats.items() if k not in ("attempted", "kept", "gave_up"))
    assert result.stats["attempted"] == result.stats["kept"] + rejected


@pytest.mark.parametrize("hand", HANDS)
def test_records_are_small_and_json_able(results, hand):
    for record in results[hand].records:
        assert record.kind == "rigid"
        assert record.nbytes() <= 300
        assert len(record.meta_json()) < 1500 and json.loads(record.meta_json()) == record.meta
        k = len(record.arrays["contact_indices"])
        assert k in hands.HAND_SPECS[hand].contact_counts
        assert record.arrays["contact_indices"].dtype == np.int16
        assert record.arrays["contact_points"].shape == (k, 3) and record.arrays["forces"].shape == (k, 3)
        assert record.arrays["wrench"].shape == (6,)
        assert set(record.meta["joints"]) == set(hands.load_hand(hand).joint_names)


def test_same_task_gives_identical_records_and_examples(results):
    rigid._object_model.cache_clear()  # rebuild the object from the recipe, too
    again = rigid.generate(task("leap_hand"))
    first = results["leap_hand"]
    assert again.stats == first.stats
    assert all(a.equals(b) for a, b in zip(first.records, again.records))
    rigid._object_model.cache_clear()
    ex_a = rigid.derive(first.records[0])
    ex_b = rigid.derive(again.records[0])
    for name, value in ex_a.arrays().items():
        assert np.array_equal(value, ex_b.arrays()[name], equal_nan=True), name
    other = rigid.generate(task("leap_hand", seed=12, count=2))
    assert not other.records[0].equals(first.records[0])


@pytest.mark.parametrize("hand", HANDS)
def test_derived_examples_are_valid_and_labelled_at_the_contacts(results, hand):
    for record in results[hand].records:
        example = rigid.derive(record)
        assert isinstance(example, Example)
        example.validate()
        idx = record.arrays["contact_indices"].astype(np.int64)
        assert np.array_equal(example.contacts, idx)
        assert np.array_equal(example.points[idx], record.arrays["contact_points"])
        assert np.allclose(example.heatmap[idx], 1.0) and example.heatmap.max() == pytest.approx(1.0)
        assert np.max(np.linalg.norm(example.forcemap, axis=1)) == pytest.approx(1.0, abs=1e-6)
        assert np.all(example.region_mask[idx] == 1)
        assert example.region_mask.all() == record.meta["region_mask_all"] or example.region_mask.all()
        assert example.physics[0] == pytest.approx(record.meta["mu"])
        assert example.hand == hand and example.object_type == "rigid"
        peak = float(np.max(np.linalg.norm(example.motion, axis=1)))
        assert peak == pytest.approx(record.meta["max_displacement_m"], rel=2e-3)
        assert 0.1 * 0.1 - 1e-6 <= record.meta["max_displacement_m"] <= 0.3 * 0.1 + 1e-6
        assert np.array_equal(example.contact_indices[len(idx):], [-1] * (MAX_CONTACTS - len(idx)))


@pytest.mark.parametrize("hand", HANDS)
def test_forces_lie_in_the_friction_cones_and_sum_to_the_wrench(results, hand):
    for record in results[hand].records:
        example = rigid.derive(record)
        idx = example.contacts
        forces = record.arrays["forces"].astype(np.float64)
        normals = example.normals[idx].astype(np.float64)
        fn = -np.einsum("ij,ij->i", forces, normals)
        ft = np.linalg.norm(forces + fn[:, None] * normals, axis=1)
        mu = record.meta["mu"]
        assert 0.2 <= mu <= 1.0
        assert np.all((fn >= 0.1 - 1e-5) & (fn <= 1.0 + 1e-5)) and np.all(ft <= mu * fn + 1e-5)
        wrench = rigid.contact_wrench(example.points[idx], forces)
        assert np.allclose(wrench, record.arrays["wrench"], atol=1e-6)
        # The motion is the wrench's rigid motion: translation along F, rotation along I^-1 τ.
        rotvec, t, residual = fit_rigid_transform(example.points, example.motion)
        obj = rigid.object_model(record.meta["recipe"], record.meta["scale"], record.meta["cloud_seed"])
        omega = np.linalg.solve(obj.inertia, wrench[3:])
        scale = np.linalg.norm(t) / np.linalg.norm(wrench[:3])
        assert residual < 1e-5
        assert np.allclose(t, scale * wrench[:3], atol=1e-5) and np.allclose(rotvec, scale * omega, atol=1e-3)


@pytest.mark.parametrize("hand", HANDS)
def test_stored_hand_pose_touches_the_contacts_without_penetrating(results, hand):
    model = hands.load_hand(hand)
    for record in results[hand].records:
        meta = record.meta
        obj = rigid.object_model(meta["recipe"], meta["scale"], meta["cloud_seed"])
        pose = np.asarray(meta["palm_pose"])
        rot, t = Rotation.from_quat(pose[3:]).as_matrix(), pose[:3]
        tips = model.tip_positions(meta["joints"])
        for finger, index in zip(meta["contact_fingers"], record.arrays["contact_indices"]):
            tip = rot @ tips[finger] + t
            target = obj.points[index] + model.spec.tip_radius_m * obj.normals[index]
            assert np.linalg.norm(tip - target) <= meta["ik_error_m"] + 1e-4
        for name, value in meta["joints"].items():
            lo, hi = model.limits[name]
            assert lo - 1e-9 <= value <= hi + 1e-9
        placements = model.frame_placements(meta["joints"])
        static = model.static_points @ rot.T + t
        assert np.min(obj.scene.signed_distance(static)) >= -rigid.RigidConfig().penetration_tol_m - 1e-6
        for finger in model.fingers.values():
            q = np.array([meta["joints"][j] for j in finger.joints])
            pts = finger.surface_points(q) @ rot.T + t
            assert np.min(obj.scene.signed_distance(pts)) >= -rigid.RigidConfig().pad_tol_m - 1e-6
        assert len(placements) == len(model.model.frames)


def test_region_masks_are_drawn_both_ways():
    result = rigid.generate(task("leap_hand", seed=5, count=16))
    flags = [r.meta["region_mask_all"] for r in result.records]
    assert any(flags) and not all(flags)
    for record in result.records:
        example = rigid.derive(record)
        assert example.region_mask.all() == record.meta["region_mask_all"]


def test_validation_failures_are_counted_and_dropped(monkeypatch):
    real = rigid.rigid_motion
    monkeypatch.setattr(rigid, "rigid_motion", lambda *a, **k: -real(*a, **k))  # a deliberately wrong label
    result = rigid.generate(task("leap_hand", seed=3, count=2) | {"config": {"max_attempts_per_record": 5}})
    assert result.records == [] and result.stats["validation_failed"] > 0


def test_evaluation_objects_and_the_allegro_hand_are_refused():
    with pytest.raises(objects.ReservedObjectError):
        rigid.generate(task("leap_hand", recipe={"family": "pybullet_data", "params": {"name": "000"}, "seed": 0}))
    with pytest.raises(hands.HandNotTrainable, match="reserved for evaluation"):
        rigid.generate(task("allegro_hand"))
    with pytest.raises(ValueError, match="not 'rigid'"):
        rigid.generate(task("leap_hand") | {"kind": "cloth"})
    with pytest.raises(ValueError, match="rigid generation settings: unknown key 'mu'"):
        rigid.generate(task("leap_hand") | {"config": {"mu": 3}})


def test_a_task_gives_up_on_an_object_the_hand_cannot_grasp():
    ball = {"family": "sphere", "params": {"radii": [1.0, 1.0, 1.0]}, "seed": 0}  # 40 cm: wider than the jaws open
    result = rigid.generate(task("parallel_gripper", recipe=ball, scale=0.4, count=3)
                            | {"config": {"give_up_after": 50}})
    assert result.records == [] and result.stats["gave_up"] == 1 and result.stats["attempted"] == 50


def test_tasks_can_share_a_cloud_across_seeds():
    a = rigid.generate(task("leap_hand", seed=21, count=1) | {"cloud_seed": 99})
    b = rigid.generate(task("leap_hand", seed=22, count=1) | {"cloud_seed": 99})
    assert a.records[0].meta["cloud_seed"] == b.records[0].meta["cloud_seed"] == 99
    assert np.array_equal(rigid.derive(a.records[0]).points, rigid.derive(b.records[0]).points)


def test_an_unusable_object_is_reported_not_raised():
    needle = {"family": "box", "params": {"x": 1.0, "y": 0.01, "z": 0.01}, "seed": 0}
    result = rigid.generate(task("leap_hand", recipe=needle))
    assert result.records == [] and result.stats["object_rejected"] == 1


def test_derive_refuses_a_record_whose_cloud_changed(results):
    record = results["leap_hand"].records[0]
    moved = Record(record.kind, record.meta, dict(record.arrays))
    moved.arrays["contact_points"] = record.arrays["contact_points"] + np.float32(0.01)
    with pytest.raises(ValueError, match="do not match the derived cloud"):
        rigid.derive(moved)


def test_derive_reindexes_contacts_to_a_slightly_different_cloud(results):
    """A re-sampled cloud that differs by a few points shifts the indices: the stored points are the truth."""
    record = results["leap_hand"].records[0]
    shifted = Record(record.kind, record.meta, dict(record.arrays))
    idx = np.asarray(record.arrays["contact_indices"])
    shifted.arrays["contact_indices"] = ((idx.astype(np.int64) + 1) % 2048).astype(idx.dtype)
    ex = rigid.derive(shifted)
    assert np.array_equal(ex.contacts, idx)
    assert np.array_equal(ex.heatmap, rigid.derive(record).heatmap)
