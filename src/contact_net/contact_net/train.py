"""``contact_net train``: train the heatmap network on generated shards, seeded and resumable.

    contact_net train --data DATA_DIR --config compact --out runs/compact --steps 20000
    contact_net train --data DATA_DIR --out runs/compact --resume runs/compact/last.safetensors
    contact_net train ... --stop-after 2000     # train in chunks: saves, exits, resume later (any machine)
    contact_net train --data DATA_DIR --config CFG --out runs/ft --init runs/compact/last.safetensors  # fine-tune

The library entry point is :func:`train`, which takes any re-iterable of
:class:`~contact_net.core.example.Example` (a list, the shard loader's dataset) and a hand-cloud lookup, so the
CLI is one line of wiring. What it writes under ``--out``:

- ``config.yaml``: the experiment config (network + training);
- ``last.safetensors``: the resumable checkpoint (weights, Adam, step, data position), rewritten every
  ``save_every`` steps, at the end and when SIGINT (Ctrl-C) or SIGTERM stops the run (after the step in
  progress; the command then exits 130 or 143);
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
import json
import math
import os
import shlex
import sys
from collections.abc import Iterable
from pathlib import Path

from contact_net.core.example import Example
from contact_net.core.network.config import TrainConfig, load_config
from contact_net.training.data import ObjectSplit


def open_shards(data_dir: str | Path, seed: int, val_fraction: float) -> tuple[Iterable[Example], Iterable[Example]]:
    """(training, held-out) re-iterables over the generated shards under ``data_dir``, split by object."""
    from contact_net.core.synthesis.loader import ExampleStream  # loads torch: not at import time (see main)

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
    p.add_argument("--init", help="checkpoint of the same network whose weights start a new training "
                   "(fine-tuning: fresh optimiser and schedule)")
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


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads OpenMP (see bench/contact_net.py)
    # The torch side is imported here, after the environment is set, not when the CLI module is.
    from contact_net.core.network.checkpoint import load_checkpoint
    from contact_net.training.model_card import export_checkpoint, write_model_card
    from contact_net.training.trainer import train

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.export:
        target = export_checkpoint(args.export, half=args.half)
        print(f"{target}: {target.stat().st_size / 1e6:.1f} MB")
        return 0
    if not args.data or not args.out:
        parser.error("--data and --out are required to train")
    if args.resume:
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
                   stop_after=args.stop_after, progress=not args.no_progress, command=command, init=args.init)
    card = write_model_card(result.out_dir, args.data)
    summary = {"step": result.step, "out": str(result.out_dir), "wall_time_s": round(result.wall_time_s, 1),
               "total_train_time_s": round(result.total_train_time_s, 1), "interrupted": result.interrupted,
               "train": result.last_metrics, "val": result.val_metrics, "model_card": str(card)}
    print(json.dumps(summary, sort_keys=True, default=lambda x: None if isinstance(x, float) and math.isnan(x) else x))
    # Stopped by a signal: the shell's convention, 128 + the signal number (SIGINT 130, SIGTERM 143).
    return 128 + int(result.signal) if result.signal is not None else 0


if __name__ == "__main__":
    sys.exit(main())
