"""The training loop: :class:`Trainer` (model, optimiser, seeded steps, evaluation, checkpoints) and
:func:`train`, which drives it over a data stream and writes a run folder (see :mod:`contact_net.train`)."""

from __future__ import annotations

import signal
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from contact_net.core.example import Example
from contact_net.core.network.checkpoint import load_checkpoint, save_checkpoint
from contact_net.core.network.config import ExperimentConfig, NetConfig, TrainConfig, save_config
from contact_net.core.network.model import ContactNet, contact_loss
from contact_net.training.data import BatchStream, HandCache, HandCloudFn, default_hand_cloud, prepare_batch
from contact_net.training.metrics_log import append_log, truncate_log
from contact_net.training.model_card import plot_losses

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@dataclass
class TrainResult:
    step: int
    out_dir: Path
    last_metrics: dict[str, float] = field(default_factory=dict)
    val_metrics: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0  # this run
    interrupted: bool = False
    signal: int | None = None  # the signal that stopped the run (SIGINT, SIGTERM), None when it ran to its end
    total_train_time_s: float = 0.0  # every run of this training (resumes included)


def resolve_device(name: str) -> str:
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return name


class Trainer:
    """Model, optimiser and bookkeeping of one training run; :func:`train` drives it."""

    def __init__(self, net: NetConfig, train_cfg: TrainConfig, hands: HandCloudFn, device: str = "cpu"):
        self.net, self.cfg, self.hands, self.device = net, train_cfg, HandCache(hands), device
        torch.manual_seed(train_cfg.seed)  # the initial weights
        self.model = ContactNet(net).to(device)
        self.optimizer = torch.optim.Adam(self.model.parameters(), lr=train_cfg.lr,
                                          weight_decay=train_cfg.weight_decay)
        self.step = 0
        self.train_time_s = 0.0  # training wall time over every run of this training (resumes included)
        self.commands: list[str] = []  # the command line of every run of this training
        self._run_started = time.perf_counter()
        self._val_cache: list[Example] | None = None

    def _step_rng(self, step: int):
        seed = (self.cfg.seed * 1_000_003 + step) % (2**63)
        torch.manual_seed(seed)  # dropout
        return np.random.default_rng([self.cfg.seed, step]), torch.Generator().manual_seed(seed)

    def train_step(self, examples: Sequence[Example]) -> dict[str, float]:
        rng, gen = self._step_rng(self.step)
        batch = prepare_batch(examples, self.hands, self.net, self.cfg, rng, self.device)
        lr = self.cfg.learning_rate(self.step)
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        self.model.train()
        out = self.model(batch["obj"], batch["hand"], heatmap=batch["heat"], generator=gen,
                         hand_index=batch["hand_index"])
        kl_w = self.cfg.kl_weight(self.step)
        losses = contact_loss(out, batch["heat"], batch["force"], kl_w, self.cfg)
        self.optimizer.zero_grad(set_to_none=True)
        losses["loss"].backward()
        grad_norm = (torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
                     if self.cfg.grad_clip > 0 else torch.tensor(0.0))
        if not torch.isfinite(losses["loss"]):
            raise FloatingPointError(f"non-finite loss at step {self.step}: {losses}")
        self.optimizer.step()
        self.step += 1
        metrics = {k: float(v.detach()) for k, v in losses.items()}
        metrics.update(lr=lr, kl_weight=kl_w, grad_norm=float(grad_norm))
        return metrics

    def evaluate(self, val: Iterable[Example] | None) -> dict[str, float]:
        """Held-out metrics: the losses through the posterior, the prior sample's heatmap MSE, and the share of
        examples whose prior heatmap peak (within the region mask) lies within 0.1 (normalised units) of a
        ground-truth contact."""
        if val is None:
            return {}
        if self._val_cache is None:
            self._val_cache = []
            for ex in val:
                self._val_cache.append(ex)
                if len(self._val_cache) >= self.cfg.eval_examples:
                    break
        if not self._val_cache:
            return {}
        self.model.eval()
        rng = np.random.default_rng([self.cfg.seed, 0xE7A1])
        gen = torch.Generator().manual_seed(self.cfg.seed)
        sums: dict[str, float] = {}
        hits = counted = 0
        for i in range(0, len(self._val_cache), self.cfg.batch_size):
            chunk = self._val_cache[i:i + self.cfg.batch_size]
            batch = prepare_batch(chunk, self.hands, self.net, self.cfg, rng, self.device, augment=False)
            with torch.no_grad():
                post = self.model(batch["obj"], batch["hand"], heatmap=batch["heat"], generator=gen,
                                  hand_index=batch["hand_index"])
                losses = contact_loss(post, batch["heat"], batch["force"], self.cfg.kl_weight(self.step), self.cfg)
                prior = self.model(batch["obj"], batch["hand"], num_samples=1, generator=gen,
                                   hand_index=batch["hand_index"])
            losses["prior_heat_mse"] = torch.nn.functional.mse_loss(prior.heatmap[:, 0], batch["heat"])
            for k, v in losses.items():
                sums[k] = sums.get(k, 0.0) + float(v) * len(chunk)
            heat = (prior.heatmap[:, 0] * batch["obj"][..., 6]).cpu().numpy()
            xyz = batch["obj"][..., :3].cpu().numpy()
            for b, ex in enumerate(chunk):
                if ex.num_points != self.net.num_points or len(ex.contacts) == 0:
                    continue
                peak = xyz[b, int(heat[b].argmax())]
                d = np.linalg.norm(xyz[b, ex.contacts] - peak, axis=1).min()
                hits += int(d < 0.1)
                counted += 1
        n = len(self._val_cache)
        metrics = {k: v / n for k, v in sums.items()}
        if counted:
            metrics["top1_contact_hit"] = hits / counted
        metrics["examples"] = n
        return metrics

    # ---- checkpoints ----------------------------------------------------------------------------------------
    def save(self, out_dir: Path, stream: BatchStream, metrics: dict[str, Any]) -> None:
        state = {"stream": stream.state(), "train_time_s": self.elapsed_s(), "commands": self.commands}
        save_checkpoint(out_dir / "last.safetensors", self.model, self.net, kind="resumable", step=self.step,
                        train_config=self.cfg, optimizer=self.optimizer, optimizer_dtype=self.cfg.optimizer_dtype,
                        trainer_state=state, metrics=metrics)
        save_checkpoint(out_dir / "model.safetensors", self.model, self.net, kind="inference", step=self.step,
                        train_config=self.cfg, trainer_state=state, metrics=metrics)

    def restore(self, path: str | Path) -> dict[str, Any]:
        ckpt = load_checkpoint(path)
        if ckpt.kind != "resumable":
            raise ValueError(f"{path} is an inference checkpoint; resume needs a resumable one (last.safetensors)")
        if ckpt.net_config != self.net:
            raise ValueError(f"{path} holds a {ckpt.net_config.name!r} network, not the configured {self.net.name!r}")
        self.model.load_state_dict(ckpt.model_state)
        self.optimizer.load_state_dict(ckpt.optimizer_state)
        self.step = ckpt.step
        self.train_time_s = float(ckpt.trainer_state.get("train_time_s", 0.0))
        self.commands = list(ckpt.trainer_state.get("commands", []))
        self._run_started = time.perf_counter()
        return ckpt.trainer_state

    def elapsed_s(self) -> float:
        """Training wall time so far, earlier runs of a resumed training included."""
        return self.train_time_s + time.perf_counter() - self._run_started


def train(train_data: Iterable[Example], net: NetConfig, cfg: TrainConfig, out_dir: str | Path, *,
          hand_cloud: HandCloudFn | None = None, val_data: Iterable[Example] | None = None,
          resume: str | Path | None = None, stop_after: int | None = None, progress: bool = True,
          command: str | None = None, init: str | Path | None = None) -> TrainResult:
    """Train until ``cfg.steps`` (or ``stop_after`` steps of this call), writing under ``out_dir`` (module doc).

    ``init``: a checkpoint of the same network whose weights start this training (fine-tuning: a fresh
    optimiser and schedule from step 0, unlike ``resume``). ``command`` (the CLI's command line) is recorded in
    the checkpoints for the model card.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    device = resolve_device(cfg.device)
    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    trainer = Trainer(net, cfg, hand_cloud or default_hand_cloud, device)
    stream = BatchStream(train_data, cfg.batch_size)
    log_path = out / "metrics.jsonl"
    if resume is not None and init is not None:
        raise ValueError("give either resume (continue a training) or init (start one from weights), not both")
    if init is not None:
        start = load_checkpoint(init)
        if start.net_config != net:
            raise ValueError(f"{init} holds a {start.net_config.name!r} network that differs from the configured one")
        trainer.model.load_state_dict(start.model_state)
    if resume is not None:
        state = trainer.restore(resume)
        stream.restore(state.get("stream", {}))
        truncate_log(log_path, trainer.step)
    elif log_path.exists():
        log_path.unlink()
    if command:
        trainer.commands.append(command)
    save_config(ExperimentConfig(net, cfg), out / "config.yaml")

    end = cfg.steps if stop_after is None else min(cfg.steps, trainer.step + stop_after)
    # SIGINT (Ctrl-C) and SIGTERM (a scheduler's stop) end the run after the current step: the state is saved
    # below as on a normal end, so ``--resume last.safetensors`` continues where it stopped.
    received: list[int] = []

    def on_signal(signum, _frame):
        received.append(signum)

    previous = {sig: signal.signal(sig, on_signal) for sig in STOP_SIGNALS}
    bar = _progress(progress, trainer.step, cfg.steps)
    window: dict[str, list[float]] = {}
    last: dict[str, float] = {}
    val: dict[str, float] = {}
    t0 = time.perf_counter()
    run_started = trainer.step
    try:
        while trainer.step < end and not received:
            metrics = trainer.train_step(stream.next_batch())
            for k, v in metrics.items():
                window.setdefault(k, []).append(v)
            step = trainer.step
            if step % cfg.log_every == 0 or step == end:
                last = {k: float(np.mean(v)) for k, v in window.items()}
                window.clear()
                append_log(log_path, {"split": "train", "step": step, "time_s": time.perf_counter() - t0, **last})
            if val_data is not None and (step % cfg.eval_every == 0 or step == cfg.steps):
                val = trainer.evaluate(val_data)
                append_log(log_path, {"split": "val", "step": step, **val})
            if step % cfg.save_every == 0 and step != end:
                trainer.save(out, stream, {"train": last, "val": val})
                plot_losses(log_path, out / "loss.png")
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{metrics['loss']:.4f}", heat=f"{metrics['heat_mse']:.4f}",
                                force=f"{metrics['force_mse']:.4f}")
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if bar is not None:
            bar.close()
    if trainer.step > run_started or resume is None:
        trainer.save(out, stream, {"train": last, "val": val})
        plot_losses(log_path, out / "loss.png")
    return TrainResult(trainer.step, out, last, val, time.perf_counter() - t0, bool(received),
                       received[0] if received else None, trainer.elapsed_s())


def _progress(enabled: bool, start: int, total: int):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=start, unit="step", dynamic_ncols=True, desc="train")
