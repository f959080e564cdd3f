"""Wrench-aware contact selection: the greedy choice among points spread over the hot region realises a wrench
that the hottest peaks cannot, ``selection="nms"`` is the original selection, and every selection is
deterministic under a seed (the pyramids and the greedy choice themselves: test/contact_geometry/test_wrench.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contact_net.core.example import physics_vector, wrench_from_motion
from contact_net.core.network.predictor import (
    ContactPredictor,
    ContactQuery,
    NMSConfig,
    rigid_reference,
    select_contacts,
)
from contact_net.core.synthesis.synthetic import box_cloud

from .conftest import HAND
from .test_predictor import query_for

HALF = np.array([0.05, 0.03, 0.02])  # the box's half-extents [m]


def box(n=2048, seed=0):
    pts, nrm = box_cloud(HALF, n, np.random.default_rng(seed))
    return pts.astype(np.float64), nrm.astype(np.float64)


def bumps(points, centres, heights, sigma=0.006):
    d = np.linalg.norm(points[:, None] - np.asarray(centres)[None], axis=-1)
    return (np.asarray(heights)[None] * np.exp(-0.5 * (d / sigma) ** 2)).max(axis=1)


def one_sided_heat(points):
    """Four hot bumps on the -x face, two weaker ones on the +x face."""
    hot = [[-0.05, y, z] for y in (0.015, -0.015) for z in (0.01, -0.01)]
    weak = [[0.05, -0.015, 0.0], [0.05, 0.015, 0.0]]
    return bumps(points, hot + weak, [1.0, 0.95, 0.9, 0.85, 0.5, 0.45])


class FixedHeat:
    """The real network with its decoders replaced by a fixed heatmap on the (un-resampled) 2048 points."""

    def __init__(self, model, heat: np.ndarray):
        self.model, self.heat = model, torch.from_numpy(heat.astype(np.float32))

    def __getattr__(self, name):
        return getattr(self.model, name)

    def decode(self, cond, z):
        k = z.shape[1]
        return self.heat.expand(1, k, -1).clone(), torch.zeros(1, k, len(self.heat), 3)


def twist_query(pts, nrm) -> ContactQuery:
    """A rotation about z through the centre: a pure torque, which no single face of the box can exert."""
    motion = np.cross([0.0, 0.0, 0.3], pts) * 0.05
    return ContactQuery(pts, nrm, HAND, motion=motion, physics=physics_vector(friction=0.5))


@pytest.fixture(scope="module")
def selectors(compact_checkpoint, hand_lookup):
    return {sel: ContactPredictor(compact_checkpoint, hand_cloud=hand_lookup, selection=sel)
            for sel in ("wrench", "nms", "random")}


def test_greedy_selection_realises_what_the_hottest_peaks_cannot(compact_checkpoint, hand_lookup):
    pts, nrm = box()
    heat = one_sided_heat(pts)
    query = twist_query(pts, nrm)
    results = {}
    for sel in ("wrench", "nms"):
        predictor = ContactPredictor(compact_checkpoint, hand_cloud=hand_lookup, selection=sel)
        predictor.model = FixedHeat(predictor.model, heat)
        results[sel] = predictor.predict(query, num_samples=2, max_contacts=4, seed=0).best
    nms, wrench = results["nms"], results["wrench"]
    assert (nrm[nms.contact_indices, 0] < -0.99).all()  # the hottest peaks: all on the -x face
    assert nms.wrench_residual > 0.5
    assert wrench.wrench_residual < 0.01
    assert set(np.sign(nrm[wrench.contact_indices, 0])) == {-1.0, 1.0}  # a couple across the box
    order = heat[wrench.contact_indices]
    assert np.all(order[:-1] >= order[1:])  # hottest first


def test_nms_selection_is_the_original(selectors):
    predictor = selectors["nms"]
    q = query_for(seed=2)  # 2048 points: the network sees them all, in order
    pred = predictor.predict(q, num_samples=4, max_contacts=4, seed=5)
    assert np.array_equal(pred.sample_index, np.arange(2048))
    pts = np.asarray(q.points, np.float64)
    nrm = np.asarray(q.normals, np.float64)
    centre, inertia, _ = rigid_reference(pts, q.motion, "rigid")
    wrench, _ = wrench_from_motion(pts - centre, q.motion, inertia)
    for p in pred.proposals:
        expected = select_contacts(pts, p.contact, NMSConfig().radius * pred.object_scale, 4)
        assert np.array_equal(p.contact_indices, expected)
        sol = predictor.forces.solve(pts[expected] - centre, -nrm[expected], wrench, 0.6, pred.object_scale)
        assert p.wrench_residual == pytest.approx(sol.residual, abs=1e-9)


@pytest.mark.parametrize("selection", ["wrench", "random"])
def test_selection_is_deterministic_under_a_seed(selectors, selection):
    q = query_for(n=3000, seed=1)
    a, b = (selectors[selection].predict(q, num_samples=4, seed=7) for _ in range(2))
    for x, y in zip(a.proposals, b.proposals):
        assert np.array_equal(x.contact_indices, y.contact_indices)
        assert x.wrench_residual == pytest.approx(y.wrench_residual, abs=1e-9)  # the conic solver's rounding
        assert 1 <= len(x.contact_indices) <= 4
        heat = x.contact[x.contact_indices]
        assert np.all(heat[:-1] >= heat[1:])  # hottest first
    other = selectors[selection].predict(q, num_samples=4, seed=8)
    assert [p.contact_indices.tolist() for p in other.proposals] != [p.contact_indices.tolist() for p in a.proposals]


def test_deformables_and_region_masks(selectors):
    cloth = query_for(object_type="cloth", physics=np.array([0.5, np.nan, np.nan, 500.0, 0.01, np.nan]))
    by = {sel: selectors[sel].predict(cloth, num_samples=2, max_contacts=2, seed=3) for sel in ("wrench", "nms")}
    for x, y in zip(by["wrench"].proposals, by["nms"].proposals):  # deformables: NMS whatever the selection
        assert np.array_equal(x.contact_indices, y.contact_indices)
    q = query_for()
    mask = (q.points[:, 0] < 0.4).astype(np.uint8)
    for sel in ("wrench", "random"):
        for p in selectors[sel].predict(query_for(region_mask=mask), num_samples=3).proposals:
            assert mask[p.contact_indices].all()


def test_unknown_selection_is_refused(compact_checkpoint, hand_lookup):
    with pytest.raises(ValueError):
        ContactPredictor(compact_checkpoint, hand_cloud=hand_lookup, selection="best")
