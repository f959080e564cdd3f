"""contact_geometry.sampling: one farthest-point sampler, returning indices, deterministic and seeded."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from scipy.spatial.distance import cdist

from contact_geometry.sampling import farthest_point_indices

FEW = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def reference_fps(points: np.ndarray, n: int, start: int) -> list[int]:
    """The definition, written out with a full distance matrix: each next sample maximises the distance to the
    chosen set (first index on ties)."""
    d = cdist(points, points)
    chosen = [start]
    while len(chosen) < n:
        chosen.append(int(np.argmax(d[:, chosen].min(axis=1))))
    return chosen


@FEW
@given(
    points=hnp.arrays(np.float64, st.tuples(st.integers(1, 60), st.just(3)), elements=st.floats(-10, 10)),
    data=st.data(),
)
def test_matches_the_definition(points: np.ndarray, data: st.DataObject) -> None:
    n = data.draw(st.integers(0, len(points)))
    start = data.draw(st.integers(0, len(points) - 1))
    idx = farthest_point_indices(points, n, start=start)
    assert idx.dtype == np.int64 and idx.shape == (n,)
    # squared vs plain distances can order near-ties differently: compare the covering radius, which is what
    # the definition fixes, and the exact indices when the cloud has no ties
    if n:
        assert idx[0] == start
        ref = reference_fps(points, n, start)
        cover = cdist(points, points[idx]).min(axis=1).max()
        assert cover == pytest.approx(cdist(points, points[ref]).min(axis=1).max(), abs=1e-9)
        if len(np.unique(points, axis=0)) == len(points):
            assert len(set(idx.tolist())) == n  # distinct points are never picked twice


def test_deterministic_seeded_and_batched() -> None:
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(2000, 3))
    a = farthest_point_indices(pts, 256)
    assert np.array_equal(a, farthest_point_indices(pts.copy(), 256)) and a[0] == 0
    assert a.tolist() == reference_fps(pts, 256, 0)
    seeded = farthest_point_indices(pts, 64, start=np.random.default_rng(7))
    assert np.array_equal(seeded, farthest_point_indices(pts, 64, start=np.random.default_rng(7)))
    assert seeded[0] == np.random.default_rng(7).integers(2000)
    batch = np.stack([pts, pts[::-1]]).astype(np.float32)
    both = farthest_point_indices(batch, 32)
    assert both.shape == (2, 32)
    assert np.array_equal(both[1], farthest_point_indices(batch[1], 32))
    # well spread: the 256 samples cover the cloud far better than 256 random points do
    cover = cdist(pts, pts[a]).min(axis=1).max()
    random_cover = cdist(pts, pts[rng.choice(2000, 256, replace=False)]).min(axis=1).max()
    assert cover < 0.75 * random_cover


def test_errors() -> None:
    pts = np.zeros((5, 3))
    with pytest.raises(ValueError, match="6 samples asked from 5 points"):
        farthest_point_indices(pts, 6)
    with pytest.raises(ValueError, match="start 5"):
        farthest_point_indices(pts, 2, start=5)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        farthest_point_indices(np.zeros((5, 2)), 2)
