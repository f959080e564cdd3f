"""The contact_net subcommands of this package: hand-cloud (a built-in hand and any URDF), render (a PNG of a
prediction) and train's argument handling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from contact_net.cli import main as cli

from .conftest import HAND

ROOT = Path(__file__).resolve().parents[2]
LEAP_URDF = ROOT / "src/contact_description/contact_description/robots/leap_hand_right/leap_hand_right.urdf"


def test_hand_cloud_from_a_urdf_matches_the_builtin_hand(tmp_path):
    assert cli(["hand-cloud", "my_leap", "--urdf", str(LEAP_URDF), "--out", str(tmp_path),
                "--png", str(tmp_path / "p.png")]) == 0
    cloud = np.load(tmp_path / "my_leap.npy")
    assert cloud.shape == (2048, 6) and cloud.dtype == np.float32
    assert np.allclose(np.linalg.norm(cloud[:, 3:], axis=1), 1.0, atol=1e-4)
    assert np.allclose(np.ptp(cloud[:, :3], axis=0), [0.24, 0.23, 0.06], atol=0.02)  # docs/REFERENCE.md §2.8 extents
    assert (tmp_path / "p.png").stat().st_size > 0
    assert cli(["hand-cloud", "leap_hand", "--out", str(tmp_path / "leap.npy")]) == 0
    from scipy.spatial import cKDTree

    builtin = np.load(tmp_path / "leap.npy")
    assert cKDTree(builtin[:, :3]).query(cloud[:, :3])[0].mean() < 0.01
    assert cli(["hand-cloud", "no_such_hand", "--out", str(tmp_path)]) == 2
    assert cli(["hand-cloud", "x", "--urdf", str(LEAP_URDF), "--joint", "nope=1"]) == 2


def test_render_writes_a_png(compact_checkpoint, hand_cloud, tmp_path):
    np.save(tmp_path / f"{HAND}.npy", hand_cloud)
    out = tmp_path / "r.png"
    assert cli(["render", "--checkpoint", str(compact_checkpoint), "--hand", HAND, "--hand-cloud-dir",
                str(tmp_path), "--samples", "2", "--rotation", "0", "0", "0.3", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert cli(["render", "--checkpoint", str(compact_checkpoint), "--hand", "nobody", "--out", str(out)]) == 2


def test_train_needs_data_and_out(capsys, tmp_path):
    for args in ([], ["--data", str(tmp_path)], ["--out", str(tmp_path / "run")]):
        with pytest.raises(SystemExit) as exit_:
            cli(["train", "--config", "compact", *args])
        assert exit_.value.code == 2, args  # argparse's usage error
        assert "--data and --out are required to train" in capsys.readouterr().err, args
    assert not (tmp_path / "run").exists()
