"""The ROS-free predictor: any point count in (resampled to 2048, mapped back), K seeded samples, contacts
inside the region mask, rigid forces with their residual, the deformable branch, and every bad input
answered with a ContactError and its code."""

from __future__ import annotations

import numpy as np
import pytest

from contact_common.errors import ContactError, error_code
from contact_net.core.network.predictor import ContactPredictor, ContactQuery
from contact_net.core.synthesis.synthetic import box_cloud

from .conftest import HAND


def query_for(n=2048, seed=0, **kw) -> ContactQuery:
    rng = np.random.default_rng(seed)
    pts, nrm = box_cloud(np.array([0.06, 0.04, 0.03]), n, rng)
    motion = np.tile([0.02, 0.0, 0.0], (n, 1)) + np.cross([0.0, 0.0, 0.3], pts) * 0.1
    args = dict(points=pts + np.array([0.4, -0.1, 0.8]), normals=nrm, hand=HAND, motion=motion,
                physics=np.array([0.6] + [np.nan] * 5))
    args.update(kw)
    return ContactQuery(**args)


@pytest.mark.parametrize("n", [100, 2048, 5000])
def test_any_point_count_is_mapped_back(predictor, n):
    q = query_for(n)
    pred = predictor.predict(q, num_samples=3, max_contacts=4, seed=1)
    assert len(pred.proposals) == 3 and pred.sample_index.shape == (2048,)
    assert pred.sample_index.max() < n
    for p in pred.proposals:
        assert p.contact.shape == (n,) and p.force.shape == (n, 3)
        assert p.contact.min() >= 0 and p.contact.max() <= 1
        assert 1 <= len(p.contact_indices) <= 4 and p.contact_indices.max() < n
        assert np.allclose(p.contact_points, q.points[p.contact_indices])
        assert p.contact_forces.shape == (len(p.contact_indices), 3)
        assert 0.0 <= p.wrench_residual <= 1.0 and p.score == pytest.approx(1 - p.wrench_residual)
    scores = [p.score for p in pred.proposals]
    assert scores == sorted(scores, reverse=True)
    # every sampled input point carries its own network value
    best = pred.proposals[0]
    again = predictor.predict(q, num_samples=3, max_contacts=4, seed=1).proposals[0]
    assert np.array_equal(best.contact, again.contact)
    if n <= 2048:
        assert set(pred.sample_index.tolist()) == set(range(n))


def test_seeds_and_samples(predictor):
    q = query_for()
    a = predictor.predict(q, num_samples=4, seed=3)
    b = predictor.predict(q, num_samples=4, seed=3)
    c = predictor.predict(q, num_samples=4, seed=4)
    assert all(np.array_equal(x.contact, y.contact) for x, y in zip(a.proposals, b.proposals))
    assert not np.array_equal(a.proposals[0].contact, c.proposals[0].contact)
    heats = {tuple(np.round(p.contact[:50], 5)) for p in a.proposals}
    assert len(heats) == 4  # four different latent samples
    assert set(a.timings) == {"prepare_s", "network_s", "contacts_s"} and a.inference_time_s > 0


def test_pose_delta_gives_the_motion(predictor):
    q = query_for()
    t = np.eye(4)
    t[:3, 3] = [0.03, 0.0, 0.01]
    by_pose = predictor.predict(ContactQuery(q.points, q.normals, HAND, target_pose_delta=t), num_samples=1)
    by_motion = predictor.predict(ContactQuery(q.points, q.normals, HAND, motion=np.tile(t[:3, 3], (2048, 1))),
                                  num_samples=1)
    assert np.allclose(by_pose.target_wrench, by_motion.target_wrench, atol=1e-9)
    force = by_pose.target_wrench[:3]
    assert np.allclose(force / np.linalg.norm(force), t[:3, 3] / np.linalg.norm(t[:3, 3]), atol=1e-6)


def test_region_mask_restricts_the_contacts(predictor):
    q = query_for()
    mask = (q.points[:, 0] < 0.4).astype(np.uint8)
    pred = predictor.predict(query_for(region_mask=mask), num_samples=3)
    for p in pred.proposals:
        assert mask[p.contact_indices].all()


def test_deformable_branch(predictor):
    q = query_for(object_type="cloth", physics=np.array([0.5, np.nan, np.nan, 500.0, 0.01, np.nan]))
    pred = predictor.predict(q, num_samples=2, max_contacts=2)
    assert pred.target_wrench is None
    for p in pred.proposals:
        assert np.isnan(p.wrench_residual) and 1 <= len(p.contact_indices) <= 2
        assert np.all(np.linalg.norm(p.contact_forces, axis=1) <= 0.03 + 1e-6)  # local displacement, metres


def code_of(predictor, query, **kw) -> int:
    with pytest.raises(ContactError) as info:
        predictor.predict(query, **kw)
    assert info.value.message
    return info.value.code


def test_bad_inputs_raise_contact_errors(predictor):
    invalid = error_code("INVALID_INPUT")
    q = query_for()
    nan_normals = q.normals.copy()
    nan_normals[5] = np.nan
    cases = {
        "fewer than 16 points": (query_for(n=15), invalid),
        "NaN normals": (query_for(normals=nan_normals), invalid),
        "zero normals": (query_for(normals=np.zeros_like(q.normals)), invalid),
        "NaN points": (query_for(points=np.full_like(q.points, np.nan)), invalid),
        "unknown hand": (query_for(hand="no_such_hand"), error_code("UNKNOWN_HAND")),
        "mask length": (query_for(region_mask=np.ones(100, np.uint8)), invalid),
        "empty mask selection": (query_for(region_mask=np.zeros(2048, np.uint8)), invalid),
        "all-zero motion": (query_for(motion=np.zeros((2048, 3))), invalid),
        "motion length": (query_for(motion=np.zeros((10, 3))), invalid),
        "no motion at all": (query_for(motion=None), invalid),
        "object type": (query_for(object_type="jelly"), invalid),
        "negative friction": (query_for(physics=np.array([-1.0] + [np.nan] * 5)), invalid),
    }
    for name, (query, code) in cases.items():
        assert code_of(predictor, query) == code, name
    assert code_of(predictor, q, num_samples=0) == invalid
    assert code_of(predictor, q, max_contacts=5) == invalid
    predictor.predict(q, num_samples=1)  # still answers


def test_missing_checkpoint_is_reported(tmp_path, hand_lookup):
    with pytest.raises(ContactError) as info:
        ContactPredictor(tmp_path / "none.safetensors", hand_cloud=hand_lookup)
    assert info.value.code == error_code("CHECKPOINT_UNAVAILABLE")
    (tmp_path / "bad.safetensors").write_bytes(b"\0" * 64)
    with pytest.raises(ContactError) as info:
        ContactPredictor(tmp_path / "bad.safetensors", hand_cloud=hand_lookup)
    assert info.value.code == error_code("CHECKPOINT_UNAVAILABLE")
