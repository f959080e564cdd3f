"""``contact_net train`` stopped by SIGINT or SIGTERM: it finishes the step in progress, saves the resumable state,
exits 130 or 143, and ``--resume`` continues from the saved step (a subprocess per run, a tiny generated set)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from contact_net.core.network.checkpoint import load_checkpoint
from contact_net.core.network.config import ExperimentConfig, NetConfig, TrainConfig, save_config
from contact_net.datagen import GenerateConfig, SerialExecutor, generate_dataset
from contact_net.training.metrics_log import read_log


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    root = tmp_path_factory.mktemp("train_signals")
    data = root / "data"
    generate_dataset(GenerateConfig(rigid=8, hands=("leap_hand",), seed=5, examples_per_object=4), data,
                     executor=SerialExecutor(), progress=False)
    config = root / "tiny.yaml"
    train = TrainConfig(steps=100_000, batch_size=2, log_every=1, eval_every=100_000, save_every=100_000,
                        val_fraction=0.0, device="cpu", num_threads=1)
    save_config(ExperimentConfig(NetConfig.preset("compact"), train), config)
    return data, config


def _command(*args: str) -> list[str]:
    return [sys.executable, "-m", "contact_net.train", "--no-progress", *args]


def _wait_for_steps(log, proc, steps: int, timeout_s: float = 240.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"train exited early ({proc.returncode}): {proc.stderr.read()[-2000:]}")
        if log.exists() and sum(1 for r in read_log(log) if r["split"] == "train") >= steps:
            return
        time.sleep(0.2)
    proc.kill()
    raise AssertionError("train logged no steps in time")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_after_the_step_saves_and_resumes(tiny, tmp_path, sig):
    data, config = tiny
    out = tmp_path / "run"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(_command("--data", str(data), "--config", str(config), "--out", str(out)),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    _wait_for_steps(out / "metrics.jsonl", proc, 2)
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=240)
    assert proc.returncode == 128 + int(sig), stderr[-2000:]
    summary = json.loads(stdout.strip().splitlines()[-1])
    assert summary["interrupted"] is True
    logged = [r["step"] for r in read_log(out / "metrics.jsonl") if r["split"] == "train"]
    ckpt = load_checkpoint(out / "last.safetensors")
    # every logged step was completed and saved: the checkpoint holds the last step taken, none half done
    assert ckpt.kind == "resumable" and ckpt.step == summary["step"] == logged[-1] >= 2
    assert logged == list(range(1, ckpt.step + 1))
    if sig != signal.SIGTERM:
        return
    end = ckpt.step + 2
    done = subprocess.run(_command("--data", str(data), "--out", str(out), "--resume", str(out / "last.safetensors"),
                                   "--steps", str(end)), capture_output=True, text=True, env=env, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert load_checkpoint(out / "last.safetensors").step == end
    assert [r["step"] for r in read_log(out / "metrics.jsonl") if r["split"] == "train"] == list(range(1, end + 1))
