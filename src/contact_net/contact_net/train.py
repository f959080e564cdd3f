"""``contact_net train``: train the heatmap network on generated shards, seeded and resumable.

    contact_net train --data DATA_DIR --config compact --out runs/compact --steps 20000
    contact_net train --data DATA_DIR --out runs/compact --resume runs/compact/last.safetensors
    contact_net train ... --stop-after 2000     # train in chunks: saves, exits, resume later (any machine)

The library entry point is :func:`train`, which takes any re-iterable of
:class:`~contact_net.core.example.Example` (a list, the shard loader's dataset) and a hand-cloud lookup, so the
CLI is one line of wiring. What it writes under ``--out``:

- ``config.yaml``: the experiment config (network + training);
- ``last.safetensors``: the resumable checkpoint (weights, Adam, step, data position), rewritten every
  ``save_every`` steps, on Ctrl-C and at the end;
- ``model.safetensors``: the inference checkpoint of the same step (weights + config + metrics);
- ``metrics.jsonl``: one JSON line per log interval (``split: train``) and per evaluation (``split: val``);
- ``loss.png``: the loss curves.

Determinism: step ``s`` draws all its random numbers (hint masks, augmentation, dropout, the reparameterisation)
from generators seeded by ``(seed, s)``, and the data position is saved, so ``--resume`` continues exactly as an
uninterrupted run would (same device and thread count). Evaluation holds out whole *objects*, never single
examples of an object that is also trained on.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import shlex
import signal
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contact_net.core.config import ExperimentConfig, NetConfig, TrainConfig, load_config, save_config
from contact_net.core.example import Example

HandCloudFn = Callable[[str], np.ndarray]
PER_POINT_FIELDS = ("points", "normals", "region_id", "region_mask", "motion", "heatmap", "forcemap")


# ---------------------------------------------------------------------------------------------------------------
# data
# ---------------------------------------------------------------------------------------------------------------


def default_hand_cloud(name: str) -> np.ndarray:
    """The (2048, 6) cloud of a named hand (``contact_net.core.hands``)."""
    from contact_net.core.hands import hand_cloud

    return np.asarray(hand_cloud(name), dtype=np.float32)


class HandCache:
    """Memoised hand-cloud lookups (each hand's cloud is read once)."""

    def __init__(self, fn: HandCloudFn | None = None):
        self.fn = fn or default_hand_cloud
        self._cache: dict[str, np.ndarray] = {}

    def __call__(self, name: str) -> np.ndarray:
        if name not in self._cache:
            cloud = np.asarray(self.fn(name), dtype=np.float32)
            if cloud.ndim != 2 or cloud.shape[1] != 6:
                raise ValueError(f"hand cloud {name!r} has shape {cloud.shape}, expected (N, 6)")
            self._cache[name] = cloud
        return self._cache[name]


class BatchStream:
    """Endless batches from a re-iterable of Examples, epoch after epoch, with a resumable position.

    The position is ``(epoch, offset)``: examples consumed in the current epoch. Restoring re-opens the epoch
    (calling ``data.set_epoch(epoch)`` when the data has it, e.g. to reshuffle) and skips ``offset`` examples.
    """

    def __init__(self, data: Iterable[Example], batch_size: int):
        self.data, self.batch_size = data, batch_size
        self.epoch, self.offset = 0, 0
        self._it: Iterator[Example] | None = None

    def state(self) -> dict[str, int]:
        return {"epoch": self.epoch, "offset": self.offset}

    def restore(self, state: dict[str, Any]) -> None:
        self.epoch, skip = int(state.get("epoch", 0)), int(state.get("offset", 0))
        self._open()
        for _ in range(skip):
            next(self._it)
        self.offset = skip

    def _open(self) -> None:
        if hasattr(self.data, "set_epoch"):
            self.data.set_epoch(self.epoch)
        self._it = iter(self.data)

    def next_batch(self) -> list[Example]:
        if self._it is None:
            self._open()
        batch: list[Example] = []
        empty_epochs = 0
        while len(batch) < self.batch_size:
            try:
                batch.append(next(self._it))
                self.offset += 1
                empty_epochs = 0
            except StopIteration:
                if self.offset == 0:
                    empty_epochs += 1
                    if empty_epochs > 1:
                        raise ValueError("the training data yields no examples") from None
                self.epoch, self.offset = self.epoch + 1, 0
                self._open()
        return batch


def resample_indices(n: int, target: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (target,) into n points: a random subset when n > target, all points plus random repeats else."""
    if n >= target:
        return np.sort(rng.choice(n, size=target, replace=False)) if n > target else np.arange(n)
    return np.concatenate([np.arange(n), rng.choice(n, size=target - n, replace=True)])


def prepare_batch(examples: Sequence[Example], hands: HandCloudFn, net: NetConfig, train: TrainConfig,
                  rng: np.random.Generator, device: Any = "cpu", augment: bool = True) -> dict[str, Any]:
    """Examples → network tensors: ``obj (B, N, 25)``, ``heat (B, N)``, ``force (B, N, 3)``, the distinct hand
    clouds ``hand (H, Nh, 6)`` and ``hand_index (B,)`` (which hand each example uses).

    With ``augment``: the ground-truth heatmap becomes the contact hint in ``hint_prob`` of the examples, a
    rigid example's region mask is replaced by all ones with ``region_all_ones_prob``, and every physical
    property is marked absent with ``physics_dropout``.
    """
    import torch

    from contact_net.core.model import encode_inputs

    objs, heats, forces = [], [], []
    hand_names: list[str] = []
    hand_index = []
    for ex in examples:
        if ex.num_points != net.num_points:
            ex = _subset(ex, resample_indices(ex.num_points, net.num_points, rng))
        hint = ex.heatmap if augment and rng.random() < train.hint_prob else None
        if augment and ex.object_type == "rigid" and rng.random() < train.region_all_ones_prob:
            ex = _with(ex, region_mask=np.ones(ex.num_points, np.uint8))
        if augment and rng.random() < train.physics_dropout:
            ex = _with(ex, physics=np.full_like(ex.physics, np.nan))
        objs.append(encode_inputs(ex, net, hint=hint).channels)
        if ex.hand not in hand_names:
            hand_names.append(ex.hand)
        hand_index.append(hand_names.index(ex.hand))
        heats.append(ex.heatmap)
        forces.append(ex.forcemap)

    def t(arrays: list[np.ndarray]) -> torch.Tensor:
        return torch.from_numpy(np.stack(arrays).astype(np.float32)).to(device)

    return {"obj": t(objs), "hand": t([hands(name) for name in hand_names]), "heat": t(heats), "force": t(forces),
            "hand_index": torch.tensor(hand_index, dtype=torch.long, device=device)}


def _subset(ex: Example, idx: np.ndarray) -> Example:
    """The example restricted to points ``idx`` (contacts re-indexed; contacts not kept are dropped)."""
    remap = np.full(ex.num_points, -1, np.int64)
    remap[idx[::-1]] = np.arange(len(idx))[::-1]  # first occurrence wins
    contacts = np.array([remap[c] if c >= 0 else -1 for c in ex.contact_indices], np.int32)
    values = {k: getattr(ex, k)[idx] for k in PER_POINT_FIELDS}
    return Example(object_type=ex.object_type, hand=ex.hand, physics=ex.physics, contact_indices=contacts,
                   contact_forces=ex.contact_forces, wrench=ex.wrench, source=ex.source, **values)


def _with(ex: Example, **arrays: np.ndarray) -> Example:
    values = {**ex.arrays(), **arrays}
    return Example(object_type=ex.object_type, hand=ex.hand, source=ex.source, **values)


def object_key(ex: Example) -> str:
    """The identity of an example's object, for held-out splits, from its ``source``.

    Rigid sources read ``family:recipe_seed@scale/hand/...`` (the object is ``family:recipe_seed``, whatever its
    scale or hand), deformable ones ``kind:object_id:seed`` (the object is ``kind:object_id``). Without a source,
    a hash of the rounded cloud.
    """
    if not ex.source:
        return hashlib.sha1(np.round(ex.points, 4).tobytes()).hexdigest()
    head = ex.source.split("@", 1)[0]
    if "@" not in ex.source and head.count(":") >= 2:
        head = head.rsplit(":", 1)[0]
    return head


def is_held_out(key: str, val_fraction: float, seed: int = 0) -> bool:
    """Deterministic object-level split: a key is held out with probability ``val_fraction``."""
    h = int.from_bytes(hashlib.sha1(f"{seed}:{key}".encode()).digest()[:8], "little")
    return (h / 2**64) < val_fraction


class ObjectSplit:
    """A re-iterable view of ``data`` with only the training (or only the held-out) objects."""

    def __init__(self, data: Iterable[Example], held_out: bool, val_fraction: float, seed: int = 0):
        self.data, self.held_out, self.val_fraction, self.seed = data, held_out, val_fraction, seed

    def set_epoch(self, epoch: int) -> None:
        if hasattr(self.data, "set_epoch"):
            self.data.set_epoch(epoch)

    def __iter__(self) -> Iterator[Example]:
        for ex in self.data:
            if is_held_out(object_key(ex), self.val_fraction, self.seed) == self.held_out:
                yield ex


# ---------------------------------------------------------------------------------------------------------------
# training
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class TrainResult:
    step: int
    out_dir: Path
    last_metrics: dict[str, float] = field(default_factory=dict)
    val_metrics: dict[str, float] = field(default_factory=dict)
    wall_time_s: float = 0.0  # this run
    interrupted: bool = False
    total_train_time_s: float = 0.0  # every run of this training (resumes included)


def resolve_device(name: str) -> str:
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return name


class Trainer:
    """Model, optimiser and bookkeeping of one training run; :func:`train` drives it."""

    def __init__(self, net: NetConfig, train_cfg: TrainConfig, hands: HandCloudFn, device: str = "cpu"):
        import torch

        from contact_net.core.model import ContactNet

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
        import torch

        seed = (self.cfg.seed * 1_000_003 + step) % (2**63)
        torch.manual_seed(seed)  # dropout
        return np.random.default_rng([self.cfg.seed, step]), torch.Generator().manual_seed(seed)

    def train_step(self, examples: Sequence[Example]) -> dict[str, float]:
        import torch

        from contact_net.core.model import contact_loss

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
        import torch

        from contact_net.core.model import contact_loss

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
        from contact_net.core.checkpoint import save_checkpoint

        state = {"stream": stream.state(), "train_time_s": self.elapsed_s(), "commands": self.commands}
        save_checkpoint(out_dir / "last.safetensors", self.model, self.net, kind="resumable", step=self.step,
                        train_config=self.cfg, optimizer=self.optimizer, optimizer_dtype=self.cfg.optimizer_dtype,
                        trainer_state=state, metrics=metrics)
        save_checkpoint(out_dir / "model.safetensors", self.model, self.net, kind="inference", step=self.step,
                        train_config=self.cfg, trainer_state=state, metrics=metrics)

    def restore(self, path: str | Path) -> dict[str, Any]:
        from contact_net.core.checkpoint import load_checkpoint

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
          command: str | None = None) -> TrainResult:
    """Train until ``cfg.steps`` (or ``stop_after`` steps of this call), writing under ``out_dir`` (module doc).

    ``command`` (the CLI's command line) is recorded in the checkpoints for the model card.
    """
    import torch

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    device = resolve_device(cfg.device)
    if cfg.num_threads > 0:
        torch.set_num_threads(cfg.num_threads)
    trainer = Trainer(net, cfg, hand_cloud or default_hand_cloud, device)
    stream = BatchStream(train_data, cfg.batch_size)
    log_path = out / "metrics.jsonl"
    if resume is not None:
        state = trainer.restore(resume)
        stream.restore(state.get("stream", {}))
        _truncate_log(log_path, trainer.step)
    elif log_path.exists():
        log_path.unlink()
    if command:
        trainer.commands.append(command)
    save_config(ExperimentConfig(net, cfg), out / "config.yaml")

    end = cfg.steps if stop_after is None else min(cfg.steps, trainer.step + stop_after)
    interrupted = False
    previous = signal.getsignal(signal.SIGINT)

    def on_sigint(_sig, _frame):
        nonlocal interrupted
        interrupted = True

    signal.signal(signal.SIGINT, on_sigint)
    bar = _progress(progress, trainer.step, cfg.steps)
    window: dict[str, list[float]] = {}
    last: dict[str, float] = {}
    val: dict[str, float] = {}
    t0 = time.perf_counter()
    run_started = trainer.step
    try:
        while trainer.step < end and not interrupted:
            metrics = trainer.train_step(stream.next_batch())
            for k, v in metrics.items():
                window.setdefault(k, []).append(v)
            step = trainer.step
            if step % cfg.log_every == 0 or step == end:
                last = {k: float(np.mean(v)) for k, v in window.items()}
                window.clear()
                _log(log_path, {"split": "train", "step": step, "time_s": time.perf_counter() - t0, **last})
            if val_data is not None and (step % cfg.eval_every == 0 or step == cfg.steps):
                val = trainer.evaluate(val_data)
                _log(log_path, {"split": "val", "step": step, **val})
            if step % cfg.save_every == 0 and step != end:
                trainer.save(out, stream, {"train": last, "val": val})
                plot_losses(log_path, out / "loss.png")
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{metrics['loss']:.4f}", heat=f"{metrics['heat_mse']:.4f}",
                                force=f"{metrics['force_mse']:.4f}")
    finally:
        signal.signal(signal.SIGINT, previous)
        if bar is not None:
            bar.close()
    if trainer.step > run_started or resume is None:
        trainer.save(out, stream, {"train": last, "val": val})
        plot_losses(log_path, out / "loss.png")
    return TrainResult(trainer.step, out, last, val, time.perf_counter() - t0, interrupted, trainer.elapsed_s())


def _progress(enabled: bool, start: int, total: int):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, initial=start, unit="step", dynamic_ncols=True, desc="train")


def _log(path: Path, record: dict[str, Any]) -> None:
    with path.open("a") as f:
        f.write(json.dumps(record, sort_keys=True) + "\n")


def _truncate_log(path: Path, step: int) -> None:
    """Drop log lines after ``step`` (a resumed run rewrites them)."""
    if not path.exists():
        return
    keep = [line for line in path.read_text().splitlines() if line and json.loads(line).get("step", 0) <= step]
    path.write_text("".join(line + "\n" for line in keep))


def read_log(path: str | Path) -> list[dict[str, Any]]:
    p = Path(path)
    return [json.loads(line) for line in p.read_text().splitlines() if line] if p.exists() else []


def plot_losses(log_path: str | Path, png_path: str | Path) -> None:
    """Loss curves (total, heatmap MSE, force MSE, KL; train and held-out) from ``metrics.jsonl`` to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = read_log(log_path)
    if not records:
        return
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.6))
    for ax, key in zip(axes, ("loss", "heat_mse", "force_mse", "kl")):
        for split, style in (("train", "-"), ("val", "o-")):
            pts = [(r["step"], r[key]) for r in records if r.get("split") == split and key in r]
            if pts:
                xs, ys = zip(*pts)
                ax.plot(xs, ys, style, label=split, markersize=3)
        ax.set_title(key)
        ax.set_xlabel("step")
        if key != "kl":
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(png_path, dpi=90)
    plt.close(fig)


# ---------------------------------------------------------------------------------------------------------------
# model card
# ---------------------------------------------------------------------------------------------------------------

QUALITY_BEGIN, QUALITY_END = "<!-- quality:begin -->", "<!-- quality:end -->"


def generate_command(manifest: dict[str, Any], out: str = "DATA_DIR") -> str:
    """The ``contact_net generate`` command that recreates a dataset, from its manifest's request."""
    c = manifest.get("config", {})
    parts = ["contact_net generate", out]
    for kind in ("rigid", "cloth", "plasticine", "rope"):
        if c.get(kind):
            parts += [f"--{kind}", str(c[kind])]
    per_object = {"examples_per_object": "rigid", "cloth_per_object": "cloth",
                  "plasticine_per_object": "plasticine", "rope_per_object": "rope"}
    for key in (*per_object, "shard_size", "seed"):
        if key in c and (key not in per_object or c.get(per_object[key])):
            parts += [f"--{key.replace('_', '-')}", str(c[key])]
    if c.get("hands"):
        parts += ["--hands", ",".join(c["hands"])]
    return " ".join(parts)


def write_model_card(run_dir: str | Path, data_dir: str | Path | None = None) -> Path:
    """``MODEL_CARD.md`` of a run: what the checkpoint is, how to rebuild it, what it scores on held-out objects.

    Rewritten after every run from the run's checkpoint; a quality block written by ``bench/contact_net.py
    --quality --card`` (between the quality markers) is kept.
    """
    from contact_net.core.checkpoint import load_checkpoint
    from contact_net.core.model import ContactNet, parameter_count

    run = Path(run_dir)
    ckpt = load_checkpoint(run / "model.safetensors")
    net, cfg, state = ckpt.net_config, ckpt.train_config, ckpt.trainer_state
    val = ckpt.metrics.get("val", {})
    manifest = {}
    if data_dir is not None and (Path(data_dir) / "manifest.json").is_file():
        manifest = json.loads((Path(data_dir) / "manifest.json").read_text())
    size_mb = (run / "model.safetensors").stat().st_size / 1e6
    hours = float(state.get("train_time_s", 0.0)) / 3600.0
    lines = [
        f"# contact_net `{net.name}` checkpoint",
        "",
        f"The contact/force heatmap network (docs/REFERENCE.md §1) in its `{net.name}` configuration: "
        f"{parameter_count(ContactNet(net)):,} parameters, `model.safetensors` {size_mb:.1f} MB (weights + "
        "config; `contact_net.core.checkpoint`). Trained on the data-synthesis shards only; the evaluation "
        "objects (pybullet_data `random_urdfs`) and the Allegro hand are never trained on.",
        "",
        "## Training",
        "",
        f"- steps: {ckpt.step} × batch {cfg.batch_size if cfg else '?'} "
        f"(Adam, lr {cfg.lr if cfg else '?'}, seed {cfg.seed if cfg else '?'})",
        f"- training time: {hours:.2f} h wall clock over {len(state.get('commands', [])) or 1} run(s)"
        f" ({cfg.device if cfg else '?'}, {cfg.num_threads if cfg else '?'} threads; 0 = torch default)",
        f"- held-out split: {100 * (cfg.val_fraction if cfg else 0):.0f} % of the *objects*",
        "",
        "Reproduce (from the repository alone):",
        "",
        "```bash",
    ]
    if manifest:
        lines.append(generate_command(manifest))
    lines += [*state.get("commands", ["contact_net train ..."]), "```", "", "## Held-out metrics (last evaluation)", ""]
    if val:
        lines += ["| metric | value |", "|---|---|"]
        lines += [f"| {k} | {v:.4g} |" if isinstance(v, float) else f"| {k} | {v} |" for k, v in sorted(val.items())]
    else:
        lines.append("(no evaluation yet)")
    if manifest:
        kept = {k: v.get("kept") for k, v in manifest.get("stats", {}).items()}
        lines += ["", f"Data: {kept} examples kept (generator {manifest.get('generator', {}).get('package')}, "
                  f"derive versions {manifest.get('generator', {}).get('derive_versions')})."]
    card = run / "MODEL_CARD.md"
    quality = ""
    if card.exists():
        old = card.read_text()
        if QUALITY_BEGIN in old and QUALITY_END in old:
            quality = old[old.index(QUALITY_BEGIN):old.index(QUALITY_END) + len(QUALITY_END)]
    lines += ["", "## Unseen objects, unseen hand (`bench/contact_net.py --quality`)", "",
              quality or f"{QUALITY_BEGIN}\n(not measured yet)\n{QUALITY_END}", ""]
    card.write_text("\n".join(lines))
    return card


# ---------------------------------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------------------------------


def open_shards(data_dir: str | Path, seed: int, val_fraction: float) -> tuple[Iterable[Example], Iterable[Example]]:
    """(training, held-out) re-iterables over the generated shards under ``data_dir``, split by object."""
    from contact_net.core.loader import ExampleStream

    data = ExampleStream(data_dir, seed=seed)
    return ObjectSplit(data, False, val_fraction, seed), ObjectSplit(ExampleStream(data_dir, seed=seed, shuffle=False),
                                                                     True, val_fraction, seed)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="contact_net train", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", help="folder of generated shards (contact_net generate)")
    p.add_argument("--config", default="compact", help="preset (paper, compact) or YAML file [compact]")
    p.add_argument("--out", help="run folder (checkpoints, metrics.jsonl, loss.png, MODEL_CARD.md)")
    p.add_argument("--resume", help="resumable checkpoint (last.safetensors) to continue from")
    p.add_argument("--steps", type=int, help="total optimiser steps (overrides the config)")
    p.add_argument("--stop-after", type=int, help="stop (and save) after this many steps of this invocation")
    p.add_argument("--batch-size", type=int)
    p.add_argument("--lr", type=float)
    p.add_argument("--seed", type=int)
    p.add_argument("--device", help="cpu, cuda, cuda:1 or auto [config: auto]")
    p.add_argument("--threads", type=int, help="torch CPU threads")
    p.add_argument("--eval-every", type=int)
    p.add_argument("--save-every", type=int)
    p.add_argument("--val-fraction", type=float, help="share of objects held out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar (logs only)")
    p.add_argument("--export", metavar="RUN_DIR", help="instead of training: make RUN_DIR's model the shipped "
                   "checkpoint (contact_net/checkpoints/compact.safetensors + MODEL_CARD.md)")
    p.add_argument("--half", action="store_true", help="--export: store the weights as float16")
    return p


def export_checkpoint(run_dir: str | Path, dest: str | Path | None = None, half: bool = False) -> Path:
    """Copy a run's inference checkpoint and model card to where the predictor looks by default (or ``dest``)."""
    import shutil

    from contact_net.core.checkpoint import load_checkpoint, save_checkpoint
    from contact_net.core.predictor import shipped_checkpoint

    run = Path(run_dir)
    target = Path(dest) if dest else shipped_checkpoint()
    ckpt = load_checkpoint(run / "model.safetensors")
    save_checkpoint(target, ckpt.build_model(), ckpt.net_config, weights_dtype="float16" if half else "float32",
                    step=ckpt.step, train_config=ckpt.train_config, trainer_state=ckpt.trainer_state,
                    metrics=ckpt.metrics)
    if (run / "MODEL_CARD.md").exists():
        shutil.copyfile(run / "MODEL_CARD.md", target.with_name("MODEL_CARD.md"))
    return target


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads OpenMP (see bench/contact_net.py)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.export:
        target = export_checkpoint(args.export, half=args.half)
        print(f"{target}: {target.stat().st_size / 1e6:.1f} MB")
        return 0
    if not args.data or not args.out:
        parser.error("--data and --out are required to train")
    if args.resume:
        from contact_net.core.checkpoint import load_checkpoint

        ckpt = load_checkpoint(args.resume)
        net, cfg = ckpt.net_config, ckpt.train_config or TrainConfig()
    else:
        exp = load_config(args.config)
        net, cfg = exp.net, exp.train
    overrides = {k: v for k, v in {
        "steps": args.steps, "batch_size": args.batch_size, "lr": args.lr, "seed": args.seed,
        "device": args.device, "num_threads": args.threads, "eval_every": args.eval_every,
        "save_every": args.save_every, "val_fraction": args.val_fraction}.items() if v is not None}
    cfg = cfg.replace(**overrides)
    train_data, val_data = open_shards(args.data, cfg.seed, cfg.val_fraction)
    command = "contact_net train " + " ".join(shlex.quote(a) for a in (sys.argv[2:] if argv is None else argv))
    result = train(train_data, net, cfg, args.out, val_data=val_data, resume=args.resume,
                   stop_after=args.stop_after, progress=not args.no_progress, command=command)
    card = write_model_card(result.out_dir, args.data)
    summary = {"step": result.step, "out": str(result.out_dir), "wall_time_s": round(result.wall_time_s, 1),
               "total_train_time_s": round(result.total_train_time_s, 1), "interrupted": result.interrupted,
               "train": result.last_metrics, "val": result.val_metrics, "model_card": str(card)}
    print(json.dumps(summary, sort_keys=True, default=lambda x: None if isinstance(x, float) and math.isnan(x) else x))
    return 130 if result.interrupted else 0


if __name__ == "__main__":
    sys.exit(main())
