"""Contact selection: NMS finds known peaks (with radius halving, inside the region mask), and the geometric
baseline gives valid antipodal contacts (the wrench math itself: test/contact_geometry/test_wrench.py)."""

from __future__ import annotations

import numpy as np

from contact_net.core.network.baseline import antipodal_partner, baseline_residual, geometric_contacts
from contact_net.core.network.predictor import ContactQuery, NMSConfig, select_contacts
from contact_net.core.synthesis.synthetic import box_cloud


def sphere(n=2048, r=0.05, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return v * r, v


def bumps(points, centres, heights, sigma):
    d = np.linalg.norm(points[:, None] - centres[None], axis=-1)
    return (np.asarray(heights)[None] * np.exp(-0.5 * (d / sigma) ** 2)).max(axis=1)


def test_nms_picks_the_known_peaks_hottest_first():
    pts, _ = sphere()
    centres = pts[[10, 500, 1500]]
    heat = bumps(pts, centres, [0.6, 1.0, 0.8], 0.01)
    idx = select_contacts(pts, heat, 0.02, 4)
    assert len(idx) == 3
    assert np.allclose(pts[idx], centres[[1, 2, 0]], atol=0.004)


def test_nms_halves_the_radius_to_separate_close_peaks():
    pts, _ = sphere()
    a = pts[0]
    b = pts[np.argsort(np.linalg.norm(pts - a, axis=1))[40]]  # a close neighbour peak
    heat = bumps(pts, np.stack([a, b]), [1.0, 0.95], 0.004)
    gap = float(np.linalg.norm(a - b))
    wide = select_contacts(pts, heat, 3 * gap, 4, NMSConfig(max_halvings=0, target_contacts=2, min_group=1))
    halved = select_contacts(pts, heat, 3 * gap, 4, NMSConfig(max_halvings=3, target_contacts=2, min_group=1))
    assert len(wide) == 1 and len(halved) == 2


def test_nms_respects_the_region_mask_and_degenerate_heat():
    pts, _ = sphere()
    heat = bumps(pts, pts[[10, 500]], [1.0, 0.7], 0.01)
    allowed = np.linalg.norm(pts - pts[500], axis=1) < 0.03
    idx = select_contacts(pts, heat, 0.02, 4, allowed=allowed)
    assert len(idx) >= 1 and allowed[idx].all()
    assert np.linalg.norm(pts[idx[0]] - pts[500]) < 0.004
    assert len(select_contacts(pts, np.zeros(len(pts)), 0.02, 4)) == 1
    assert len(select_contacts(pts, heat, 0.02, 4, allowed=np.zeros(len(pts), bool))) == 0


def test_geometric_baseline_pushes_and_holds_antipodally():
    pts, nrm = box_cloud(np.array([0.05, 0.03, 0.02]), 2048, np.random.default_rng(0))
    motion = np.tile([0.02, 0.0, 0.0], (len(pts), 1))  # translate along +x
    idx = geometric_contacts(pts, nrm, motion, max_contacts=2)
    assert len(idx) == 2
    assert np.allclose(nrm[idx[0]], [-1, 0, 0]) and np.allclose(nrm[idx[1]], [1, 0, 0])  # back face, then front
    partner = antipodal_partner(pts, nrm, int(idx[0]), np.ones(len(pts), bool))
    assert np.allclose(nrm[partner], [1, 0, 0])
    query = ContactQuery(pts, nrm, "any", motion=motion, physics=np.array([0.5] + [np.nan] * 5))
    residual, contacts = baseline_residual(query, max_contacts=4)
    assert residual < 1e-4 and len(contacts) == 4
