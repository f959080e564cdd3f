"""Fixtures of the contact_net tests: synthetic box examples with analytic contacts, a stand-in hand cloud,
and a checkpoint of an untrained compact network (the shipped one is not needed by any test)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

HAND = "test_hand"


@pytest.fixture(scope="session")
def hand_cloud() -> np.ndarray:
    from contact_net.core.synthesis.synthetic import palm_hand_cloud

    return palm_hand_cloud()


@pytest.fixture(scope="session")
def hand_lookup(hand_cloud):
    def lookup(name: str) -> np.ndarray:
        if name != HAND:
            raise KeyError(name)
        return hand_cloud

    return lookup


@pytest.fixture(scope="session")
def boxes():
    from contact_net.core.synthesis.synthetic import box_examples

    return box_examples(24, seed=1, hand=HAND)


@pytest.fixture(scope="session")
def compact_checkpoint(tmp_path_factory) -> Path:
    import torch

    from contact_net.core.network.checkpoint import save_checkpoint
    from contact_net.core.network.config import NetConfig
    from contact_net.core.network.model import ContactNet

    torch.manual_seed(0)
    cfg = NetConfig.preset("compact")
    path = tmp_path_factory.mktemp("ckpt") / "compact_untrained.safetensors"
    return save_checkpoint(path, ContactNet(cfg), cfg)


@pytest.fixture(scope="session")
def predictor(compact_checkpoint, hand_lookup):
    from contact_net.core.network.predictor import ContactPredictor

    return ContactPredictor(compact_checkpoint, hand_cloud=hand_lookup)
