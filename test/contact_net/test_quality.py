"""The held-out quality metrics on constructed cases: a perfect heatmap scores 1, a uniform one scores at chance
(the contact region's share of the points), a heatmap hot away from the contacts scores 0, and identical
proposals score diversity 1."""

from __future__ import annotations

import numpy as np
import pytest

from contact_net.core.network.quality import (
    average_precision,
    contact_region,
    covers,
    distinct_sets,
    force_cosine,
    heat_correlation,
    mode_coverage,
    nms_peaks,
    same_set,
    top_hits,
)
from contact_net.core.synthesis.synthetic import box_cloud

RADIUS = 0.1


@pytest.fixture(scope="module")
def cloud():
    pts, nrm = box_cloud(np.array([1.0, 0.8, 0.6]), 2048, np.random.default_rng(3))
    contacts = np.array([5, 700, 1500, -1])  # padded like Example.contact_indices
    region = contact_region(pts, contacts, RADIUS)
    return pts, nrm, contacts, region


def kernel_heat(pts, idx):
    d = np.linalg.norm(pts[:, None] - pts[idx][None], axis=-1).min(1)
    return np.exp(-(d / 0.05) ** 2)


def test_the_region_is_the_points_near_the_contacts(cloud):
    pts, _, contacts, region = cloud
    assert region[contacts[:3]].all()
    assert 0.0 < region.mean() < 0.2  # a few percent of the surface: the chance level is low
    far = np.linalg.norm(pts - pts[5], axis=1) > 0.5
    assert not region[far & ~contact_region(pts, contacts[1:3], RADIUS)].any()


def test_a_perfect_heatmap_scores_one(cloud):
    pts, _, contacts, region = cloud
    heat = kernel_heat(pts, contacts[:3])
    top1, top3 = top_hits(pts, heat, region, 3, RADIUS)
    assert top1 == 1.0 and top3 == 1.0
    assert average_precision(heat, region) == pytest.approx(1.0)
    assert average_precision(region.astype(float), region) == pytest.approx(1.0)


def test_a_uniform_heatmap_scores_at_chance(cloud):
    pts, _, _, region = cloud
    heat = np.full(len(pts), 0.17)
    top1, _ = top_hits(pts, heat, region, 3, RADIUS)
    assert top1 == pytest.approx(region.mean())
    assert average_precision(heat, region) == pytest.approx(region.mean())


def test_random_heatmaps_score_near_chance_on_average(cloud):
    pts, _, _, region = cloud
    rng = np.random.default_rng(0)
    aps = [average_precision(rng.random(len(pts)), region) for _ in range(20)]
    assert np.mean(aps) == pytest.approx(region.mean(), abs=0.03)


def test_a_heatmap_hot_away_from_the_contacts_scores_zero(cloud):
    pts, _, contacts, region = cloud
    away = int(np.argmax(np.linalg.norm(pts - pts[contacts[:3]].mean(0), axis=1)))
    heat = np.exp(-np.linalg.norm(pts - pts[away], axis=1))  # hottest at `away`, coldest at the contacts
    assert not region[away]
    top1, topk = top_hits(pts, heat, region, 1, RADIUS)
    assert top1 == 0.0 and topk == 0.0
    assert average_precision(heat, region) < region.mean()


def test_the_allowed_mask_restricts_the_peaks(cloud):
    pts, _, contacts, region = cloud
    heat = kernel_heat(pts, contacts[:3])
    allowed = ~region
    top1, _ = top_hits(pts, heat, region, 3, RADIUS, allowed)
    assert top1 == 0.0
    peaks = nms_peaks(pts, heat, 5, RADIUS, allowed)
    assert allowed[peaks].all()
    d = np.linalg.norm(pts[peaks][:, None] - pts[peaks][None], axis=-1) + np.eye(len(peaks))
    assert d.min() >= RADIUS


def test_force_cosine(cloud):
    pts, nrm, contacts, _ = cloud
    truth = np.zeros((len(pts), 3))
    truth[contacts[:3]] = -nrm[contacts[:3]]
    assert force_cosine(truth * 3.0, truth, contacts) == pytest.approx(1.0)
    assert force_cosine(-truth, truth, contacts) == pytest.approx(-1.0)
    assert force_cosine(np.zeros_like(truth), truth, contacts) == 0.0
    assert np.isnan(force_cosine(truth, truth, np.array([-1, -1])))


def test_diversity_counts_distinct_contact_sets(cloud):
    pts = cloud[0]
    a, b = pts[[5, 700, 1500]], pts[[100, 900]]
    jitter = a + 0.01
    assert same_set(a, jitter[::-1], RADIUS) and not same_set(a, b, RADIUS)
    assert not same_set(a, a[:2], 0.01)  # a set with a contact the other lacks
    assert distinct_sets([a] * 10, RADIUS) == 1
    assert distinct_sets([a, jitter, b, a, b], RADIUS) == 2
    assert distinct_sets([pts[[i]] for i in range(0, 2000, 200)], RADIUS) == 10


def test_heat_correlation(cloud):
    pts, _, contacts, _ = cloud
    h = kernel_heat(pts, contacts[:1])
    assert heat_correlation(np.stack([h] * 5)) == pytest.approx(1.0)
    other = kernel_heat(pts, contacts[1:2])
    assert heat_correlation(np.stack([h, other])) < 0.2
    assert heat_correlation(np.stack([np.full(len(pts), 0.2)] * 3)) == pytest.approx(1.0)


def test_mode_coverage_counts_the_modes_some_proposal_hits(cloud):
    pts = cloud[0]
    modes = [pts[[5, 700]], pts[[1500, 1900]], pts[[300, 1200, 1800]]]
    assert mode_coverage(modes, modes, RADIUS) == 1.0  # one proposal per mode
    assert mode_coverage(modes, [modes[1]] * 10, RADIUS) == pytest.approx(1 / 3)  # collapsed onto one mode
    assert mode_coverage(modes, [modes[2], modes[0]], RADIUS) == pytest.approx(2 / 3)
    far = [pts[[i]] for i in range(0, 2048, 97) if not any(covers(pts[[i]], m, RADIUS) for m in modes)]
    assert mode_coverage(modes, far, RADIUS) == 0.0
    # "cover": a proposal holding a mode and more hits it; "same" needs the same set
    extra = next(i for i in range(2048) if not any(covers(pts[[i]], m, RADIUS) for m in modes))
    bigger = np.concatenate([modes[0], pts[[extra]]])
    assert mode_coverage(modes, [bigger], RADIUS, match="cover") == pytest.approx(1 / 3)
    assert mode_coverage(modes, [bigger], RADIUS, match="same") == 0.0
    assert np.isnan(mode_coverage([], modes, RADIUS))
    with pytest.raises(ValueError):
        mode_coverage(modes, modes, RADIUS, match="near")
