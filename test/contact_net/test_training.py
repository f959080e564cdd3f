"""Training: a short run on synthetic boxes reduces the loss and writes its outputs; a run stopped and resumed
from its checkpoint ends bit-identical to an uninterrupted one; the data stream and the object split."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from contact_net.core.network.checkpoint import load_checkpoint
from contact_net.core.network.config import NetConfig, TrainConfig
from contact_net.core.network.model import kl_to_standard_normal
from contact_net.training.data import (
    BatchStream,
    ObjectSplit,
    is_held_out,
    object_key,
    partial_view,
    prepare_batch,
    subset,
    visible_indices,
)
from contact_net.training.metrics_log import read_log
from contact_net.training.model_card import QUALITY_BEGIN, export_checkpoint, write_model_card
from contact_net.training.trainer import train

CFG = TrainConfig(steps=6, batch_size=3, lr=1e-3, warmup_steps=2, log_every=2, eval_every=3, save_every=3,
                  eval_examples=4, kl_warmup_steps=4, device="cpu")


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def test_short_training_reduces_the_loss(boxes, hand_lookup, tmp_path):
    cfg = CFG.replace(steps=20, batch_size=4, log_every=1, eval_every=20, save_every=100)
    result = train(boxes[:16], NetConfig.preset("compact"), cfg, tmp_path, hand_cloud=hand_lookup,
                   val_data=boxes[16:], progress=False)
    losses = [r["loss"] for r in read_log(tmp_path / "metrics.jsonl") if r["split"] == "train"]
    assert len(losses) == 20 and result.step == 20
    assert np.mean(losses[-5:]) < 0.6 * np.mean(losses[:5]), losses
    for name in ("last.safetensors", "model.safetensors", "metrics.jsonl", "loss.png", "config.yaml"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert {"heat_mse", "force_mse", "prior_heat_mse", "top1_contact_hit"} <= set(result.val_metrics)
    ckpt = load_checkpoint(tmp_path / "model.safetensors")
    assert ckpt.kind == "inference" and ckpt.step == 20 and "val" in ckpt.metrics
    assert ckpt.trainer_state["train_time_s"] > 0


def test_model_card(boxes, hand_lookup, tmp_path):
    (tmp_path / "data").mkdir()
    manifest = {"config": {"rigid": 100, "seed": 3, "hands": ["leap_hand"], "shard_size": 50},
                "stats": {"rigid": {"kept": 90}}}
    (tmp_path / "data" / "manifest.json").write_text(json.dumps(manifest))
    train(boxes[:6], NetConfig.preset("compact"), CFG.replace(steps=2, eval_every=2), tmp_path / "run",
          hand_cloud=hand_lookup, val_data=boxes[20:], progress=False, command="contact_net train --steps 2")
    card = write_model_card(tmp_path / "run", tmp_path / "data").read_text()
    assert "contact_net generate DATA_DIR --rigid 100 --shard-size 50 --seed 3 --hands leap_hand" in card
    assert "contact_net train --steps 2" in card and "heat_mse" in card and QUALITY_BEGIN in card
    marked = card.replace("(not measured yet)", "network 93 %")
    (tmp_path / "run" / "MODEL_CARD.md").write_text(marked)
    assert "network 93 %" in write_model_card(tmp_path / "run").read_text()  # the quality block is kept
    shipped = export_checkpoint(tmp_path / "run", tmp_path / "ship" / "compact.safetensors", half=True)
    assert load_checkpoint(shipped).metadata["weights_dtype"] == "float16"
    assert (tmp_path / "ship" / "MODEL_CARD.md").read_text().startswith("# contact_net `compact`")


def test_resume_continues_identically(boxes, hand_lookup, tmp_path):
    net = NetConfig.preset("compact")
    data = boxes[:10]  # not a multiple of the batch: the resumed epoch starts mid-way
    straight = train(data, net, CFG, tmp_path / "a", hand_cloud=hand_lookup, val_data=boxes[20:], progress=False)
    first = train(data, net, CFG, tmp_path / "b", hand_cloud=hand_lookup, val_data=boxes[20:], stop_after=4,
                  progress=False)
    assert first.step == 4
    resumable = load_checkpoint(tmp_path / "b" / "last.safetensors")
    assert resumable.kind == "resumable" and resumable.trainer_state["stream"] == {"epoch": 1, "offset": 2}
    resumed = train(data, net, CFG, tmp_path / "b", hand_cloud=hand_lookup, val_data=boxes[20:],
                    resume=tmp_path / "b" / "last.safetensors", progress=False)
    assert resumed.step == straight.step == 6
    a = load_checkpoint(tmp_path / "a" / "last.safetensors")
    b = load_checkpoint(tmp_path / "b" / "last.safetensors")
    for key, value in a.model_state.items():
        assert torch.equal(value, b.model_state[key]), key
    for idx, state in a.optimizer_state["state"].items():
        for name, value in state.items():
            assert torch.equal(value, b.optimizer_state["state"][idx][name]), (idx, name)
    log_a = [r for r in read_log(tmp_path / "a" / "metrics.jsonl") if r["split"] == "train"]
    log_b = [r for r in read_log(tmp_path / "b" / "metrics.jsonl") if r["split"] == "train"]
    assert [r["step"] for r in log_a] == [r["step"] for r in log_b]
    assert [r["loss"] for r in log_a] == [r["loss"] for r in log_b]
    # an inference checkpoint cannot be resumed
    with pytest.raises(ValueError, match="resumable"):
        train(data, net, CFG, tmp_path / "c", hand_cloud=hand_lookup, resume=tmp_path / "a" / "model.safetensors",
              progress=False)


def test_stream_positions_and_epochs(boxes):
    stream = BatchStream(boxes[:5], 2)
    seen = [ex.source for _ in range(4) for ex in stream.next_batch()]
    assert seen == [ex.source for ex in boxes[:5]] + [ex.source for ex in boxes[:3]]
    assert stream.state() == {"epoch": 1, "offset": 3}
    again = BatchStream(boxes[:5], 2)
    again.restore(stream.state())
    assert [ex.source for ex in again.next_batch()] == [boxes[3].source, boxes[4].source]
    with pytest.raises(ValueError, match="no examples"):
        BatchStream([], 2).next_batch()


def test_held_out_split_is_by_object(boxes):
    keys = [object_key(ex) for ex in boxes]
    assert keys[0] == "synthetic_box:100003" and len(set(keys)) == len(keys)
    held = [ex for ex in ObjectSplit(boxes, True, 0.5)]
    kept = [ex for ex in ObjectSplit(boxes, False, 0.5)]
    assert len(held) + len(kept) == len(boxes) and held and kept
    assert {object_key(e) for e in held}.isdisjoint(object_key(e) for e in kept)
    assert is_held_out("x", 0.3) == is_held_out("x", 0.3)


def test_prepare_batch_resamples_and_hints(boxes, hand_lookup):
    small = subset(boxes[0], np.arange(1000))
    rng = np.random.default_rng(0)
    batch = prepare_batch([small, boxes[1]], hand_lookup, NetConfig.preset("compact"),
                          CFG.replace(hint_prob=1.0, physics_dropout=1.0), rng)
    assert batch["obj"].shape == (2, 2048, 25) and batch["hand"].shape == (1, 2048, 6)  # one distinct hand
    assert batch["hand_index"].tolist() == [0, 0]
    assert (batch["obj"][..., 11] == 1).all() and (batch["obj"][..., 19:25] == 0).all()
    assert torch.allclose(batch["obj"][1, :, 10], batch["heat"][1])
    json.dumps(CFG.to_dict())


def test_free_bits_leave_a_small_kl_unpenalised():
    mu = torch.zeros(4, 8, requires_grad=True)
    log_sigma = torch.zeros(4, 8)
    assert float(kl_to_standard_normal(mu, log_sigma).detach()) == 0.0
    floored = kl_to_standard_normal(mu + 0.1, log_sigma, free_bits=0.05)  # 0.005 nats per dimension < 0.05
    assert float(floored.detach()) == pytest.approx(8 * 0.05)
    floored.backward()
    assert float(mu.grad.abs().max()) == 0.0  # below the floor: no pull towards the prior
    big = torch.full((4, 8), 2.0)
    plain = float(kl_to_standard_normal(big, log_sigma))
    assert float(kl_to_standard_normal(big, log_sigma, 0.05)) == pytest.approx(plain)
    with pytest.raises(ValueError):
        TrainConfig(kl_free_bits=-1.0)


def test_partial_view_keeps_what_one_camera_sees(boxes):
    ex = boxes[0]
    pts = ex.points.astype(np.float64)
    centre = pts.mean(0)
    far = centre + np.array([10.0, 0.0, 0.0]) * np.abs(pts - centre).max()
    idx = visible_indices(pts, ex.normals, far)
    assert len(idx) > 0 and (ex.normals[idx, 0] > 0).all()  # only the faces turned towards +x
    plus_x = np.flatnonzero(np.isclose(pts[:, 0], pts[:, 0].max(), atol=1e-6))
    assert np.isin(plus_x, idx).mean() > 0.9  # ... and nearly all of the facing face
    views = [partial_view(ex, np.random.default_rng(s)) for s in range(6)]
    cut = [v for v in views if v.num_points < ex.num_points]
    assert cut, "some views must hide part of the box"
    for v in cut:
        assert len(v.contacts) >= 1 and set(map(tuple, v.points[v.contacts])) <= set(map(tuple, ex.points[ex.contacts]))
    again = partial_view(ex, np.random.default_rng(0))
    assert np.array_equal(again.points, views[0].points)  # seeded
    with pytest.raises(ValueError):
        TrainConfig(partial_view_prob=1.5)


def test_prepare_batch_cuts_views_and_resamples(boxes, hand_lookup):
    rigid = [b for b in boxes if b.object_type == "rigid"][:2]
    batch = prepare_batch(rigid, hand_lookup, NetConfig.preset("compact"), CFG.replace(partial_view_prob=1.0),
                          np.random.default_rng(1))
    assert batch["obj"].shape == (2, 2048, 25)
    whole = prepare_batch(rigid, hand_lookup, NetConfig.preset("compact"), CFG.replace(partial_view_prob=1.0),
                          np.random.default_rng(1), augment=False)
    assert not torch.equal(batch["obj"][..., :3], whole["obj"][..., :3])


def test_init_starts_from_a_checkpoints_weights(boxes, hand_lookup, tmp_path):
    net = NetConfig.preset("compact")
    first = train(boxes[:6], net, CFG.replace(steps=2, seed=1), tmp_path / "a", hand_cloud=hand_lookup, progress=False)
    start = load_checkpoint(first.out_dir / "last.safetensors").model_state
    train(boxes[:6], net, CFG.replace(steps=0, seed=2), tmp_path / "b", hand_cloud=hand_lookup, progress=False,
          init=first.out_dir / "last.safetensors")
    copied = load_checkpoint(tmp_path / "b" / "last.safetensors")
    assert copied.step == 0
    for key, value in start.items():
        assert torch.equal(value, copied.model_state[key]), key
    other = NetConfig.preset("compact").__class__(**{**net.__dict__, "decoder_hidden": 16, "name": "other"})
    with pytest.raises(ValueError, match="differs"):
        train(boxes[:6], other, CFG.replace(steps=0), tmp_path / "c", hand_cloud=hand_lookup, progress=False,
              init=first.out_dir / "last.safetensors")
