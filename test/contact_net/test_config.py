"""Network/training configs: presets, validation, YAML and JSON round trips, and the shipped YAML files."""

from __future__ import annotations

from pathlib import Path

import pytest

from contact_net.core.network.config import ExperimentConfig, NetConfig, TrainConfig, load_config, save_config

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["paper", "compact"])
def test_yaml_files_match_the_presets(name):
    assert load_config(ROOT / "config" / "contact_net" / f"{name}.yaml") == ExperimentConfig.preset(name)
    assert load_config(name) == ExperimentConfig.preset(name)


@pytest.mark.parametrize("name", ["paper", "compact"])
def test_round_trips(name, tmp_path):
    exp = ExperimentConfig.preset(name)
    assert NetConfig.from_json(exp.net.to_json()) == exp.net
    assert TrainConfig.from_json(exp.train.to_json()) == exp.train
    save_config(exp, tmp_path / "c.yaml")
    assert load_config(tmp_path / "c.yaml") == exp


def test_paper_preset_has_the_original_sizes():
    cfg = NetConfig.preset("paper")
    assert [(lv.npoint, lv.radius, lv.nsample, lv.mlp) for lv in cfg.object_sa] == [
        (512, 0.2, 32, (128, 256)), (128, 0.4, 64, (256, 512)), (0, 0.0, 0, (512, 1024))]
    assert cfg.condition_dim == 147 and cfg.latent_dim == 64 and cfg.decoder_hidden == 128


def test_bad_values_are_rejected(tmp_path):
    with pytest.raises(ValueError, match="NetConfig: unknown key 'nope'"):
        NetConfig.from_dict({"nope": 1})
    with pytest.raises(ValueError, match="motion_normalisation"):
        NetConfig(motion_normalisation="x")
    with pytest.raises(ValueError):
        TrainConfig(batch_size=0)
    with pytest.raises(FileNotFoundError, match="neither a preset"):
        load_config(tmp_path / "missing.yaml")
    with pytest.raises(KeyError):
        NetConfig.preset("huge")


def test_schedules():
    cfg = TrainConfig(steps=1000, lr=1e-3, warmup_steps=100, lr_final_fraction=0.1, kl_start=0.0, kl_coef=0.05,
                      kl_warmup_steps=500)
    assert cfg.learning_rate(0) == pytest.approx(1e-5)
    assert cfg.learning_rate(100) == pytest.approx(1e-3)
    assert cfg.learning_rate(1000) == pytest.approx(1e-4)
    assert cfg.kl_weight(0) == 0.0 and cfg.kl_weight(250) == pytest.approx(0.025) and cfg.kl_weight(10**6) == 0.05
