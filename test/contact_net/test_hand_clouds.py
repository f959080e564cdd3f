"""contact_net.core.hand_clouds: hand clouds (deterministic, outward normals, cached) from the shared hand models."""

from __future__ import annotations

import numpy as np
import pytest

from contact_description import hands
from contact_net.core import hand_clouds


@pytest.mark.parametrize("name", hands.HAND_NAMES)
def test_hand_cloud_is_deterministic_with_outward_normals(name, tmp_path):
    cloud = hand_clouds.hand_cloud(name, folder=tmp_path)
    assert cloud.shape == (2048, 6) and cloud.dtype == np.float32 and np.isfinite(cloud).all()
    assert np.allclose(np.linalg.norm(cloud[:, 3:], axis=1), 1.0, atol=1e-4)
    assert len(list(tmp_path.glob(f"{name}-cloud-*.npy"))) == 1
    assert np.array_equal(cloud, hand_clouds.hand_cloud(name, folder=tmp_path))  # cached
    hand = hands.load_hand(name)
    assert np.array_equal(cloud, hand_clouds._sample_hand_cloud(hand, 2048))  # and derivable from the URDF alone
    # Outward: a ray leaving a point along its normal never starts inside the hand, so whatever it hits, it
    # hits from the front (a back-face hit means the normal pointed into the surface).
    import trimesh

    from contact_net.core.surface import MeshScene

    scene = MeshScene(trimesh.util.concatenate(hand.surface_meshes(hand.open_pose, skip=hand.spec.cloud_skip_links)))
    p, n = cloud[:, :3].astype(np.float64), cloud[:, 3:].astype(np.float64)
    tri, _ = scene.cast(p + 2e-4 * n, n)
    hit = tri >= 0
    assert np.mean(np.einsum("ij,ij->i", scene.face_normals[tri[hit]], n[hit]) > 0) < 0.05


def test_hand_cloud_extents_match_the_reference(tmp_path):
    leap = hand_clouds.hand_cloud("leap_hand", folder=tmp_path)[:, :3]
    assert np.allclose(np.ptp(leap, axis=0), [0.24, 0.23, 0.06], atol=0.01)  # docs/REFERENCE.md §2.8
    allegro = hand_clouds.hand_cloud("allegro_hand", folder=tmp_path)[:, :3]
    assert sorted(np.ptp(allegro, axis=0)) == pytest.approx([0.07, 0.24, 0.25], abs=0.01)
