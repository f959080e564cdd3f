"""PointNet++ blocks against brute-force references: FPS, ball query, 3-NN interpolation, the exact
first-layer rewrites (per-point projection, split inputs) and batch-norm folding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from contact_net.core.network.config import SetAbstractionConfig
from contact_net.core.network.pointnet import (
    Dense,
    PointNet,
    SetAbstraction,
    ball_query,
    compute_geometry,
    farthest_point_sample,
    fold_batchnorm,
    gather,
    three_nn_interpolate,
)


def cloud(b=2, n=512, seed=0):
    return torch.from_numpy(np.random.default_rng(seed).uniform(-1, 1, (b, n, 3)).astype(np.float32))


def fps_reference(x: np.ndarray, m: int) -> list[int]:
    chosen, dist = [0], np.full(len(x), np.inf)
    for _ in range(m - 1):
        dist = np.minimum(dist, ((x - x[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(dist.argmax()))
    return chosen


def test_fps_is_deterministic_and_matches_the_definition():
    xyz = cloud()
    idx = farthest_point_sample(xyz, 64)
    assert idx.shape == (2, 64) and (idx[:, 0] == 0).all()
    for b in range(2):
        assert idx[b].tolist() == fps_reference(xyz[b].double().numpy(), 64)
    assert torch.equal(idx, farthest_point_sample(xyz, 64))
    with pytest.raises(ValueError):
        farthest_point_sample(xyz, 10_000)


def test_compiled_three_nearest_matches_the_distance_matrix():
    """The CPU's running top three finds the neighbours that sorting the full distance matrix finds."""
    from contact_net.core.network.kernels import three_nearest
    from contact_net.core.network.pointnet import square_distance

    rng = np.random.default_rng(4)
    xyz = rng.normal(size=(2, 700, 3)).astype(np.float32)
    known = rng.normal(size=(2, 90, 3)).astype(np.float32)
    idx, d2 = three_nearest(xyz, known)
    ref_d2, ref_idx = square_distance(torch.from_numpy(xyz), torch.from_numpy(known)).topk(3, dim=-1, largest=False)
    assert np.array_equal(idx, ref_idx.numpy())
    assert np.allclose(d2, ref_d2.numpy(), atol=1e-5)
    assert np.all(np.diff(d2, axis=-1) >= 0)  # nearest first


def test_compiled_fps_gives_the_torch_loops_samples():
    """The CPU kernel and the device loop must agree exactly (a checkpoint trained on one runs on the other)."""
    from contact_net.core.network.pointnet import _fps_torch

    rng = np.random.default_rng(3)
    for shape, m in (((3, 2048, 3), 512), ((2, 512, 3), 128)):
        xyz = torch.from_numpy(rng.normal(size=shape).astype(np.float32))
        assert torch.equal(farthest_point_sample(xyz, m), _fps_torch(xyz, m))


def test_ball_query_keeps_the_first_neighbours_in_index_order():
    xyz = cloud(n=400)
    centres = gather(xyz, farthest_point_sample(xyz, 32))
    idx = ball_query(xyz, centres, 0.3, 16)
    for b in range(2):
        d = torch.cdist(centres[b].double(), xyz[b].double())
        for m in range(32):
            inside = torch.nonzero(d[m] <= 0.3).flatten().tolist()[:16]
            expected = inside + [inside[0]] * (16 - len(inside))
            assert idx[b, m].tolist() == expected


def test_three_nn_interpolation_reproduces_known_points_and_linear_fields():
    xyz = cloud(n=300)
    known_idx = farthest_point_sample(xyz, 50)
    known_xyz = gather(xyz, known_idx)
    feats = torch.randn(2, 50, 4)
    out = three_nn_interpolate(known_xyz, known_xyz, feats)
    assert torch.allclose(out, feats, atol=1e-4)  # weight 1/d² → the point itself dominates
    const = torch.ones(2, 50, 1)
    assert torch.allclose(three_nn_interpolate(xyz, known_xyz, const), torch.ones(2, 300, 1), atol=1e-5)


def test_dense_parts_equal_the_concatenation():
    torch.manual_seed(0)
    layer = Dense(7, 5).eval()
    a, b = torch.randn(2, 1, 30, 4), torch.randn(2, 3, 1, 3)
    cat = torch.cat([a.expand(2, 3, 30, 4), b.expand(2, 3, 30, 3)], -1)
    assert torch.allclose(layer.forward_parts([a, b]), layer(cat), atol=1e-5)


def test_set_abstraction_equals_the_naive_grouping():
    torch.manual_seed(0)
    xyz, feats = cloud(n=256), torch.randn(2, 256, 5)
    level = compute_geometry(xyz, [SetAbstractionConfig(32, 0.4, 8, (16, 24))])[0]
    sa = SetAbstraction(5, (16, 24)).eval()
    grouped_xyz = gather(xyz, level.group_idx) - level.xyz.unsqueeze(2)
    naive = torch.cat([grouped_xyz, gather(feats, level.group_idx)], -1)
    for layer in sa.layers:
        naive = layer(naive)
    assert torch.allclose(sa(xyz, feats, level), naive.amax(2), atol=1e-5)


def test_geometry_is_shared_between_equal_levels():
    xyz = cloud(b=1, n=256)
    cache: dict = {}
    a = compute_geometry(xyz, [SetAbstractionConfig(32, 0.4, 8, (8,)), SetAbstractionConfig(0, 0, 0, (8,))], cache)
    size = len(cache)
    b = compute_geometry(xyz, [SetAbstractionConfig(32, 0.4, 8, (4, 4))], cache)
    assert len(cache) == size and b[0].group_idx is a[0].group_idx
    compute_geometry(xyz, [SetAbstractionConfig(32, 0.2, 8, (4,))], cache)
    assert len(cache) == size + 1  # same FPS, one more ball query


def test_folding_batch_norm_keeps_eval_outputs():
    torch.manual_seed(0)
    net = PointNet(6, 8, 3)
    net.train()
    for _ in range(3):  # non-trivial running statistics
        net(torch.randn(4, 64, 6) * 3 + 1)
    net.eval()
    x = torch.randn(2, 64, 6)
    before = net(x)[0]
    fold_batchnorm(net)
    assert all(layer.bn is None for layer in net.layers)
    assert torch.allclose(net(x)[0], before, atol=1e-4)


def test_plain_torch_geometry_gives_the_compiled_paths_results(monkeypatch):
    # the bench's reference pass: same network output without the compiled kernels, which it must not call
    from contact_net.core.network import kernels, pointnet
    from contact_net.core.network.config import NetConfig
    from contact_net.core.network.model import ContactNet, encode_inputs
    from contact_net.core.synthesis.synthetic import box_example

    cfg = NetConfig.preset("compact")
    torch.manual_seed(0)
    model = ContactNet(cfg).eval()
    gen = torch.Generator().manual_seed(1)
    obj = torch.from_numpy(encode_inputs(box_example(0), cfg).channels).unsqueeze(0)
    hand = torch.rand(1, cfg.num_points, 6, generator=gen)
    z = torch.randn(1, 1, cfg.latent_dim, generator=gen)
    with torch.no_grad():
        compiled = model.decode(model.encode(obj, model.encode_hand(hand)), z)

    def refuse(*_args, **_kwargs):
        raise AssertionError("a compiled kernel ran inside plain_torch_geometry")

    monkeypatch.setattr(pointnet, "farthest_point_indices", refuse)
    monkeypatch.setattr(kernels, "three_nearest", refuse)
    with pointnet.plain_torch_geometry(), torch.no_grad():
        plain = model.decode(model.encode(obj, model.encode_hand(hand)), z)
    assert pointnet._COMPILED_CPU
    for a, b in zip(compiled, plain):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)
