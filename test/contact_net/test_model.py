"""The network: shapes for both presets, seeded determinism, the physical encoder Γ registered, trained and
saved (the original's porting bug), the absent-property path, input encoding, loss and checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from contact_net.core.example import physics_vector
from contact_net.core.network.checkpoint import load_checkpoint, load_model, read_metadata, save_checkpoint
from contact_net.core.network.config import NetConfig, TrainConfig
from contact_net.core.network.model import ContactNet, contact_loss, encode_inputs, parameter_count, physics_features


def batch(example, hand, cfg, b=2):
    obj = torch.from_numpy(np.stack([encode_inputs(example, cfg).channels] * b))
    return obj, torch.from_numpy(np.stack([hand] * b))


@pytest.mark.parametrize("name", ["paper", "compact"])
def test_forward_shapes(name, boxes, hand_cloud):
    cfg = NetConfig.preset(name)
    torch.manual_seed(0)
    model = ContactNet(cfg)
    obj, hand = batch(boxes[0], hand_cloud, cfg)
    heat = torch.from_numpy(np.stack([boxes[0].heatmap] * 2))
    out = model(obj, hand, heatmap=heat)
    assert out.heatmap.shape == (2, 1, 2048) and out.force.shape == (2, 1, 2048, 3)
    assert out.mu.shape == (2, cfg.latent_dim) and out.log_sigma.shape == (2, cfg.latent_dim)
    model.eval()
    with torch.no_grad():
        prior = model(obj[:1], hand[:1], num_samples=3, generator=torch.Generator().manual_seed(0))
    assert prior.heatmap.shape == (1, 3, 2048) and prior.force.shape == (1, 3, 2048, 3)
    if name == "paper":  # docs/REFERENCE.md §1.2: 5,046,484 registered + Γ (1,212) + our absent embedding (10)
        assert abs(parameter_count(model) - (5_046_484 + 1_212 + 10)) < 500


def test_sampling_is_deterministic_under_a_seed(boxes, hand_cloud):
    cfg = NetConfig.preset("compact")
    torch.manual_seed(0)
    model = ContactNet(cfg).eval()
    obj, hand = batch(boxes[0], hand_cloud, cfg, b=1)
    with torch.no_grad():
        a = model(obj, hand, num_samples=4, generator=torch.Generator().manual_seed(7))
        b = model(obj, hand, num_samples=4, generator=torch.Generator().manual_seed(7))
        c = model(obj, hand, num_samples=4, generator=torch.Generator().manual_seed(8))
    assert torch.equal(a.heatmap, b.heatmap) and torch.equal(a.force, b.force)
    assert not torch.equal(a.heatmap, c.heatmap)
    assert not torch.allclose(a.heatmap[0, 0], a.heatmap[0, 1])  # the samples differ


def test_physical_encoder_is_registered_trained_and_saved(boxes, hand_cloud, tmp_path):
    cfg = NetConfig.preset("compact")
    torch.manual_seed(0)
    model = ContactNet(cfg)
    names = [n for n, _ in model.named_parameters()]
    assert sum(n.startswith("physics.mlps.") for n in names) == 6 * 4 and "physics.absent" in names
    optimised = {id(p) for g in torch.optim.Adam(model.parameters()).param_groups for p in g["params"]}
    assert all(id(p) in optimised for p in model.physics.parameters())
    # Γ gets gradients from the loss.
    obj, hand = batch(boxes[0], hand_cloud, cfg)
    heat = torch.from_numpy(np.stack([boxes[0].heatmap] * 2))
    force = torch.from_numpy(np.stack([boxes[0].forcemap] * 2))
    out = model(obj, hand, heatmap=heat)
    contact_loss(out, heat, force, 0.01, TrainConfig())["loss"].backward()
    assert model.physics.mlps[0][0].weight.grad.abs().sum() > 0
    # ... and survives a safetensors round trip, exactly.
    path = save_checkpoint(tmp_path / "m.safetensors", model, cfg)
    loaded, loaded_cfg = load_model(path)
    assert loaded_cfg == cfg
    for key, value in model.state_dict().items():
        assert torch.equal(loaded.state_dict()[key], value), key
    assert any(k.startswith("physics.mlps.5.") for k in loaded.state_dict())


def test_absent_properties_use_the_learned_embedding():
    cfg = NetConfig.preset("compact")
    model = ContactNet(cfg)
    with torch.no_grad():
        model.physics.absent.fill_(0.25)
        values, present = torch.zeros(2, 6), torch.zeros(2, 6)
        present[1, 0] = 1.0
        out = model.physics(values, present)
    assert torch.isfinite(out).all()
    assert torch.allclose(out[0], torch.full((cfg.physics_dim,), 0.25))
    assert torch.allclose(out[1], model.physics.mlps[0](values[1:2, :1])[0])


def test_encode_inputs_normalisation(boxes):
    ex = boxes[0]
    cfg = NetConfig.preset("compact")
    shifted = dataclasses.replace(ex, points=ex.points + np.float32([1.0, -2.0, 0.5]))
    enc = encode_inputs(shifted, cfg)
    ch = enc.channels
    assert ch.shape == (2048, 25) and ch.dtype == np.float32
    xyz = ch[:, :3]
    assert np.allclose(xyz.mean(0), 0.0, atol=1e-5) and np.isclose(np.abs(xyz).max(), 1.0)
    assert np.allclose(enc.center, ex.points.mean(0) + np.array([1.0, -2.0, 0.5]), atol=1e-5)
    assert np.allclose(xyz * enc.scale + enc.center, shifted.points, atol=1e-5)
    assert np.allclose(ch[:, 12], enc.scale)
    assert np.allclose(np.linalg.norm(ch[:, 3:6], axis=1), 1.0, atol=1e-5)
    assert np.isclose(np.linalg.norm(ch[:, 7:10], axis=1).max(), 1.0)  # max_norm motion
    # the motion's direction is the metric motion's
    k = int(np.argmax(np.linalg.norm(ex.motion, axis=1)))
    assert np.allclose(ch[k, 7:10], ex.motion[k] / np.linalg.norm(ex.motion[k]), atol=1e-5)
    assert (ch[:, 10:12] == 0).all()  # no hint
    hinted = encode_inputs(ex, cfg, hint=ex.heatmap).channels
    assert np.allclose(hinted[:, 10], ex.heatmap) and (hinted[:, 11] == 1).all()
    raw = encode_inputs(ex, dataclasses.replace(cfg, motion_normalisation="divisor"))
    assert np.allclose(raw.channels[:, 7:10], ex.motion / raw.scale, atol=1e-6)
    assert np.allclose(ch[:, 13:19][0], physics_features(ex.physics)[0]) and ch[0, 19] == 1 and ch[0, 20] == 0


def test_physics_features_are_order_one():
    values, present = physics_features(physics_vector(friction=0.5, youngs_modulus=1e5, poisson_ratio=0.3,
                                                      stretch_stiffness=500.0, bend_stiffness=0.01))
    assert present.tolist() == [1, 1, 1, 1, 1, 0]
    assert np.all(np.abs(values) <= 1.5), values
    values, present = physics_features(np.full(6, np.nan))
    assert (present == 0).all() and (values == 0).all()


def test_checkpoint_metadata_and_half_precision(tmp_path):
    cfg = NetConfig.preset("compact")
    model = ContactNet(cfg)
    full = save_checkpoint(tmp_path / "f.safetensors", model, cfg, metrics={"val": {"heat_mse": 0.1}})
    half = save_checkpoint(tmp_path / "h.safetensors", model, cfg, weights_dtype="float16")
    assert half.stat().st_size < 0.6 * full.stat().st_size
    meta = read_metadata(full)
    assert NetConfig.from_json(meta["net_config"]) == cfg and meta["kind"] == "inference"
    ckpt = load_checkpoint(half)
    assert all(v.dtype != torch.float16 for v in ckpt.model_state.values())
    assert load_checkpoint(full).metrics == {"val": {"heat_mse": 0.1}}
    (tmp_path / "bad.safetensors").write_bytes(b"not a checkpoint")
    with pytest.raises(Exception):  # noqa: B017 - safetensors' own error type
        load_checkpoint(tmp_path / "bad.safetensors")
